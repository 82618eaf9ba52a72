"""Single systems with fixed named inputs, and every named scenario stepped briefly."""
import numpy as np
import pytest
import trimesh
import yaml
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.systems.analysis import Simulator

from stack.detection.factory import make_detector
from stack.detection.interface import Detection
from stack.geometry.cloud import Intrinsics
from stack.geometry.grasp import Grasps, make_pose
from stack.geometry.hand import default_hand
from stack.objects import make_object_set
from systems.drivers import GripperCommandToDesiredState
from systems.grasp_detector import GraspDetectorSystem
from systems.grasp_selector import GraspSelector
from systems.scenario import DEFAULT_SCENARIO_FILE, load_scenario
from systems.scene import table_top

HAND = default_hand()
Q_VIEW = np.array([3.11, -1.47, 1.06, -1.16, -1.66, -0.03])
# the grasp of a missed attempt in a QD pile round (seed 0), radians
Q_TILTED_GRASP = [3.153628, -0.832968, 1.452947, -0.849552, -1.750652, 1.726693]


def test_gripper_command_maps_width_to_finger_slide():
    system = GripperCommandToDesiredState(HAND.max_aperture)
    context = system.CreateDefaultContext()
    for width, q in [(0.085, 0.0), (0.0, 0.0425), (0.04, 0.0225), (0.2, 0.0), (-1.0, 0.0425)]:
        system.GetInputPort("width").FixValue(context, [width])
        out = system.GetOutputPort("desired_state").Eval(context)
        np.testing.assert_allclose(out, [q, 0.0], atol=1e-12, err_msg=f"width {width}")


def test_grasp_selector_eval():
    selector = GraspSelector(HAND, pregrasp_distance=0.1)
    context = selector.CreateDefaultContext()
    grasps = Grasps(make_pose([0, 0, -1], [0, 1, 0], [0.5, 0.0, 0.05])[None], [0.04], [0.8])
    detection = Detection(grasps_W=grasps, points_W=np.zeros((0, 3)), X_WC=np.eye(4),
                          visible_objects=[], detect_s=0.0)
    selector.GetInputPort("detection").FixValue(context, AbstractValue.Make(detection))
    selector.GetInputPort("ur5.state").FixValue(context, np.concatenate([Q_VIEW, np.zeros(6)]))
    selection = selector.GetOutputPort("selection").Eval(context)
    assert selection.reason == "" and len(selection.plans) == 1
    np.testing.assert_allclose(selection.detection.grasps_W.poses, grasps.poses)
    # a detector error comes through as the reason, with no plan
    failed = Detection(grasps_W=Grasps.empty(), points_W=np.zeros((0, 3)), X_WC=np.eye(4),
                       visible_objects=[], detect_s=0.0, error="DetectorError: bad cloud")
    selector.GetInputPort("detection").FixValue(context, AbstractValue.Make(failed))
    selection = selector.GetOutputPort("selection").Eval(context)
    assert selection.plans == [] and selection.reason == "detector_error"


def _select_on_cube_top(x0: float, p_grasp) -> object:
    """The hierarchy selector's output for one top-down grasp at ``p_grasp`` over the top face
    (seen from above) of a 4 cm cube centred at x = ``x0`` on the table, seen from 0.55 m above
    it with the table around it (so that the grasp lies well inside the camera's view)."""
    from stack.motion.ik import look_down_camera_pose
    from stack.selection.hierarchy import HierarchyConfig

    selector = GraspSelector(HAND, pregrasp_distance=0.1, hierarchy=HierarchyConfig())
    context = selector.CreateDefaultContext()
    u = np.arange(-0.02, 0.0201, 0.002)
    x, y = np.meshgrid(u, u)
    cloud = np.c_[x0 + x.ravel(), y.ravel(), np.full(x.size, 0.04)]
    v = np.arange(-0.2, 0.2001, 0.01)
    tx, ty = np.meshgrid(v, v)
    away = (np.abs(tx) > 0.03) | (np.abs(ty) > 0.03)                       # the table around the cube
    cloud = np.concatenate([cloud, np.c_[x0 + tx[away], ty[away], np.zeros(away.sum())]])
    grasps = Grasps(make_pose([0, 0, -1], [0, 1, 0], p_grasp)[None], [0.085], [0.8])
    X_WC = look_down_camera_pose(np.array([x0, 0.0, 0.55]))
    detection = Detection(grasps_W=grasps, points_W=cloud, X_WC=X_WC, visible_objects=[], detect_s=0.0)
    selector.GetInputPort("detection").FixValue(context, AbstractValue.Make(detection))
    selector.GetInputPort("ur5.state").FixValue(context, np.concatenate([Q_VIEW, np.zeros(6)]))
    return selector.GetOutputPort("selection").Eval(context)


def test_grasp_selector_with_the_hierarchy_centres_and_names_the_group():
    # one grasp 1 cm off the face's middle and 1 cm above it (the palm 3.25 cm from the
    # nearest point: pushed forward)
    selection = _select_on_cube_top(0.5, [0.5, 0.01, 0.05])
    assert selection.reason == "" and selection.plans[0].group == "score_above" and selection.plans[0].seen
    plan = selection.plans[0]
    from stack.selection.hierarchy import HierarchyConfig

    assert abs(plan.X_WG[1, 3]) < 1e-6                     # centred on the visible points
    margin = HierarchyConfig().width_margin
    assert plan.width == pytest.approx(0.04 + 2 * margin, abs=1e-6)   # the points' extent + a margin a side
    assert selection.refined is not None and selection.refined.pushed[0] > 0   # pushed down


def test_detector_system_runs_the_oracle_on_objects_over_the_table():
    scenario = load_scenario(scenario_text="{detector: {name: oracle}}")
    box = trimesh.creation.box([0.04, 0.05, 0.06])
    system = GraspDetectorSystem(make_detector(scenario.detector, HAND), object_meshes=[box, box],
                                 object_body_indices=[0, 1], object_names=["on", "off"],
                                 table=table_top(scenario))
    context = system.CreateDefaultContext()
    cloud = PointCloud(3, Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = np.array([[0.5, 0, 0], [0.5, 0.01, 0], [0.5, 0.02, 0]]).T
    system.GetInputPort("point_cloud_W").FixValue(context, AbstractValue.Make(cloud))
    X_WC = RigidTransform(RigidTransform(p=[0.5, 0, 0.55]).rotation(), [0.5, 0, 0.55])
    system.GetInputPort("X_WC").FixValue(context, AbstractValue.Make(X_WC))
    poses = [RigidTransform([0.5, 0.0, 0.03]), RigidTransform([0.5, 2.0, -0.7])]  # one on the floor
    system.GetInputPort("body_poses").FixValue(context, AbstractValue.Make(poses))
    detection = system.GetOutputPort("detection").Eval(context)
    assert detection.error == ""
    assert detection.visible_objects == ["on"]
    assert len(detection.grasps_W) > 0 and detection.grasps_W.frame == "W"
    assert set(detection.grasps_W.info["object_name"]) == {"on"}
    np.testing.assert_allclose(detection.points_W, cloud.xyzs().T)


@pytest.mark.parametrize("name", list(yaml.safe_load(DEFAULT_SCENARIO_FILE.read_text())))
def test_every_named_scenario_steps(name):
    from stack.pick.cycle import Mode
    from systems.pick_loop import build_round

    scenario = load_scenario(scenario_name=name)
    objects = make_object_set(scenario.objects.object_set, 2, scenario.random_seed)
    X_WO = [RigidTransform([0.45 + 0.12 * i, 0.0, 0.1]).GetAsMatrix4() for i in range(2)]
    diagram, station, loop = build_round(scenario, objects, X_WO, make_detector(scenario.detector, HAND))
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.3)
    memory = loop.planner.memory(loop.planner.GetMyContextFromRoot(simulator.get_context()))
    assert memory.mode == Mode.MOVE_TO_VIEW


def test_grasp_selector_says_why_when_nothing_is_reachable():
    # a grasp 3 m from the arm's base: the hierarchy keeps it, IK cannot reach it
    selection = _select_on_cube_top(3.0, [3.0, 0.0, 0.04])
    assert selection.plans == [] and selection.reason == "unreachable"
    assert "none reachable" in selection.detail and "1 detected" in selection.detail


def test_detector_system_forwards_why_qd_found_nothing():
    # a cloud of only the table: QD samples nothing above it and says so
    system = GraspDetectorSystem(make_detector(load_scenario().detector, HAND))
    context = system.CreateDefaultContext()
    u = np.arange(-0.1, 0.1, 0.004)
    x, y = np.meshgrid(u, u)
    table = np.c_[0.5 + x.ravel(), y.ravel(), np.zeros(x.size)]
    cloud = PointCloud(len(table), Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = table.T
    system.GetInputPort("point_cloud_W").FixValue(context, AbstractValue.Make(cloud))
    from stack.motion.ik import look_down_camera_pose

    X_WC = RigidTransform(look_down_camera_pose(np.array([0.5, 0.0, 0.55])))
    system.GetInputPort("X_WC").FixValue(context, AbstractValue.Make(X_WC))
    system.GetInputPort("body_poses").FixValue(context, AbstractValue.Make([RigidTransform()]))
    detection = system.GetOutputPort("detection").Eval(context)
    assert detection.error == "" and len(detection.grasps_W) == 0
    assert "above the table" in detection.reason, detection.reason
    assert detection.view_bounds is None            # no intrinsics given: the cloud's extent serves


def test_detector_system_keeps_its_camera_image_bounds_with_each_detection():
    K = Intrinsics.from_fov(640, 480, 58.0)
    system = GraspDetectorSystem(make_detector(load_scenario().detector, HAND), intrinsics=K)
    context = system.CreateDefaultContext()
    cloud = PointCloud(1, Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = np.array([[0.5], [0.0], [0.0]])
    system.GetInputPort("point_cloud_W").FixValue(context, AbstractValue.Make(cloud))
    system.GetInputPort("X_WC").FixValue(context, AbstractValue.Make(RigidTransform()))
    system.GetInputPort("body_poses").FixValue(context, AbstractValue.Make([RigidTransform()]))
    detection = system.GetOutputPort("detection").Eval(context)
    np.testing.assert_allclose(detection.view_bounds, K.view_bounds())
    assert detection.view_bounds[1] == pytest.approx(np.tan(np.deg2rad(29.0)) * 639 / 640)


def test_a_plan_whose_lift_swings_the_arm_into_collision_is_not_executed(arm_checker, q_view):
    """A tilted grasp low over the table (from a GPD clutter round): IK reaches the grasp and
    the pre-grasp, but the straight-line lift turns the wrist into the arm; the pick's paths
    refuse the plan (MotionError, so the next plan is tried) instead of lifting into a pose from
    which no move is possible."""
    from stack.motion import ik as motion
    from stack.motion import moves
    from stack.motion import ur5 as kin
    from stack.selection.ranking import GraspPlan

    checker = arm_checker
    q_grasp = np.array([2.98, -1.02, 1.69, -0.95, -1.76, 1.57])
    X_WG = kin.fk(q_grasp) @ HAND.X_tool0_G()
    back = np.eye(4)
    back[2, 3] = -0.1
    q_pre = motion.solve_ik(X_WG @ back @ np.linalg.inv(HAND.X_tool0_G()), q_grasp, "pre-grasp")
    plan = GraspPlan(X_WG=X_WG, width=0.05, score=0.9, index=0, q_pregrasp=q_pre, q_grasp=q_grasp,
                     rank_key=0.0)
    assert checker.config_ok(q_grasp) and checker.config_ok(q_pre)
    q_drop = moves.drop_configuration([0.05, -0.55, 0.30], q_view)
    with pytest.raises(motion.MotionError, match="lift would put the arm in collision"):
        moves.pick_paths(q_view, plan, X_tool0_G=HAND.X_tool0_G(), lift_height=0.2, q_view=q_view,
                         q_drop=q_drop, path_ok=checker.path_ok, config_ok=checker.config_ok)
    paths, reason = moves.first_executable_pick(q_view, [plan], X_tool0_G=HAND.X_tool0_G(), lift_height=0.2,
                                                q_view=q_view, q_drop=q_drop, path_ok=checker.path_ok,
                                                config_ok=checker.config_ok)
    assert paths is None and reason.startswith("unreachable: the lift"), reason


def test_the_carry_keeps_the_last_wrist_joint_still(arm_checker, q_view):
    """The carry ends with tool0 pointing down at the drop point, turned about its axis as the lift
    left it: the held object is not spun by the last wrist joint (stack.motion.moves.drop_turned_as)."""
    from stack.motion import ik as motion
    from stack.motion import moves
    from stack.motion import ur5 as kin
    from stack.selection.ranking import GraspPlan

    drop = [0.05, -0.55, 0.30]
    q_drop = moves.drop_configuration(drop, q_view)
    for yaw in (-1.2, 0.4, 1.4):  # grasps turned about the vertical
        X_WG = np.eye(4)
        X_WG[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [-np.sin(yaw), -np.cos(yaw), 0], [0, 0, -1]]
        X_WG[:3, 3] = [0.5, 0.05, 0.05]
        X_tool0 = X_WG @ np.linalg.inv(HAND.X_tool0_G())
        q_grasp = motion.solve_ik(X_tool0, q_view, "grasp")
        back = np.eye(4)
        back[2, 3] = -0.1
        q_pre = motion.solve_ik(X_WG @ back @ np.linalg.inv(HAND.X_tool0_G()), q_grasp, "pre-grasp")
        plan = GraspPlan(X_WG=X_WG, width=0.05, score=0.9, index=0, q_pregrasp=q_pre, q_grasp=q_grasp,
                         rank_key=0.0)
        paths = moves.pick_paths(q_view, plan, X_tool0_G=HAND.X_tool0_G(), lift_height=0.2, q_view=q_view,
                                 q_drop=q_drop, path_ok=arm_checker.path_ok, config_ok=arm_checker.config_ok)
        carry = paths.carry.waypoints
        assert paths.carry.error == "", paths.carry.error
        assert abs(carry[-1][5] - carry[0][5]) < 1e-9, "the last wrist joint turned in the carry"
        X_end = kin.fk(carry[-1])
        np.testing.assert_allclose(X_end[:3, 3], drop, atol=1e-6)
        np.testing.assert_allclose(X_end[:3, 2], [0.0, 0.0, -1.0], atol=1e-6)


def test_a_move_that_cannot_go_direct_reorients_the_hand_first(arm_checker, q_view):
    """After a missed tilted grasp (a pile round), the straight joint move from the lift to the
    viewpoint swings the tilted wrist into the arm; the move turns the hand to look down in
    place first instead of ending the round."""
    from stack.motion import ik as motion
    from stack.motion import moves
    from stack.motion import ur5 as kin

    checker = arm_checker
    q = np.array(Q_TILTED_GRASP)
    X = kin.fk(q)
    X_lift = X.copy()
    X_lift[2, 3] += 0.2
    q_lift = motion.cartesian_line(q, X, X_lift, what="lift")[-1]
    assert checker.config_ok(q_lift)
    assert not checker.path_ok(np.array([q_lift, q_view]))           # the direct move fails
    waypoints = moves.joint_move(q_lift, q_view, q_view=q_view, path_ok=checker.path_ok, what="viewpoint")
    assert len(waypoints) >= 3 and checker.path_ok(waypoints)
    traj = motion.timed(waypoints, 0.5)
    np.testing.assert_allclose(traj.value(traj.duration), q_view, atol=1e-6)


def test_the_loop_has_no_algebraic_loop_and_steps_only_at_ticks():
    """The referee's verdict and the detection do not depend on the planner's events (which
    depend on them), and the planner's events are empty between its ticks."""
    from pydrake.systems.framework import DiagramBuilder

    from systems.pick_loop import add_pick_loop
    from systems.station import MakeStation

    scenario = load_scenario(scenario_text="{detector: {name: oracle}}")
    objects = make_object_set("household", 1, 0)
    station = MakeStation(scenario, objects, [RigidTransform([0.5, 0, 0.05]).GetAsMatrix4()])
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    loop = add_pick_loop(builder, st, station, scenario, make_detector(scenario.detector, HAND))
    diagram = builder.Build()   # would raise on an algebraic loop
    referee, planner, detector = loop.referee, loop.planner, loop.detector

    def feeds(system, into, out):
        return system.HasDirectFeedthrough(system.GetInputPort(into).get_index(),
                                           system.GetOutputPort(out).get_index())

    assert not feeds(referee, "cycle_events", "verdict") and feeds(referee, "body_poses", "verdict")
    assert not feeds(detector, "cycle_events", "detection") and feeds(planner, "verdict", "cycle_events")
    assert not feeds(planner, "ur5.state", "ur5.desired_state")
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.5)
    context = simulator.get_context()
    events = planner.GetOutputPort("cycle_events")
    between = context.Clone()
    between.SetTime(0.5 + 0.5 * planner.period)
    assert events.Eval(planner.GetMyContextFromRoot(between)) == [], "the cycle stepped between ticks"
    # the loop's detections carry the wrist camera's image bounds, for the selection's view check
    detection = detector.GetOutputPort("detection").Eval(detector.GetMyContextFromRoot(context))
    np.testing.assert_allclose(detection.view_bounds, station.intrinsics.view_bounds())
    # the oracle is given every object on the table: it takes no search looks, a camera's would
    from systems.pick_loop import cycle_config

    assert planner.cycle_config.search_looks == ()
    cfg = cycle_config(scenario, HAND, 1, table=station.table, intrinsics=station.intrinsics)
    assert len(cfg.search_looks) == 2
    assert cycle_config(scenario, HAND, 1, table=station.table, intrinsics=station.intrinsics,
                        search=False).search_looks == ()
    # the scenario's defaults reach the cycle: the closer look and its fallback
    assert cfg.look_closer and cfg.closer_fallback
    off = load_scenario(scenario_text="{planner: {closer_fallback: false}}")
    assert not cycle_config(off, HAND, 1).closer_fallback


def test_grasp_selector_tries_a_grasp_that_failed_last():
    """With the planner's memory on ``cycle_status``, a grasp near one that failed earlier in the
    round comes after the others (here without the hierarchy: the untried ranked, else the tried)."""
    from stack.pick.cycle import CycleMemory
    from stack.selection.hierarchy import HierarchyConfig

    selector = GraspSelector(HAND, pregrasp_distance=0.1, retry=HierarchyConfig(retry_distance=0.02))
    context = selector.CreateDefaultContext()
    poses = np.array([make_pose([0, 0, -1], [0, 1, 0], [0.5, 0.0, 0.05]),
                      make_pose([0, 0, -1], [1, 0, 0], [0.5, 0.1, 0.05])])
    grasps = Grasps(poses, [0.04, 0.04], [0.9, 0.5])
    detection = Detection(grasps_W=grasps, points_W=np.zeros((0, 3)), X_WC=np.eye(4),
                          visible_objects=[], detect_s=0.0)
    selector.GetInputPort("detection").FixValue(context, AbstractValue.Make(detection))
    selector.GetInputPort("ur5.state").FixValue(context, np.concatenate([Q_VIEW, np.zeros(6)]))
    assert selector.GetOutputPort("selection").Eval(context).plans[0].index == 0   # the best score
    missed = CycleMemory(attempts=[{"X_WG": poses[0].tolist(), "success": False},
                                   {"X_WG": poses[1].tolist(), "success": True}])
    selector.GetInputPort("cycle_status").FixValue(context, AbstractValue.Make(missed))
    plans = selector.GetOutputPort("selection").Eval(context).plans
    assert [p.index for p in plans] == [1]                 # the other grasp, as the hierarchy's groups
    both_missed = CycleMemory(attempts=[{"X_WG": p.tolist(), "success": False} for p in poses])
    selector.GetInputPort("cycle_status").FixValue(context, AbstractValue.Make(both_missed))
    plans = selector.GetOutputPort("selection").Eval(context).plans
    assert [p.index for p in plans] == [0, 1]              # all tried: ranked again, as before
    # the default moves on too (4 cm, any orientation); retry_distance 0 turns it off
    for retry, first in ((None, 1), (HierarchyConfig(retry_distance=0.0), 0)):
        other = GraspSelector(HAND, pregrasp_distance=0.1, retry=retry)
        context = other.CreateDefaultContext()
        other.GetInputPort("detection").FixValue(context, AbstractValue.Make(detection))
        other.GetInputPort("ur5.state").FixValue(context, np.concatenate([Q_VIEW, np.zeros(6)]))
        other.GetInputPort("cycle_status").FixValue(context, AbstractValue.Make(missed))
        assert other.GetOutputPort("selection").Eval(context).plans[0].index == first


def test_cloud_source_applies_the_cameras_noise_model():
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import ImageDepth32F

    from stack.geometry.cloud import Intrinsics
    from stack.geometry.depth_noise import NAMED
    from systems.cloud_source import DepthToPointCloud

    K = Intrinsics.from_fov(64, 48, 58.0)
    image = ImageDepth32F(K.width, K.height)
    image.mutable_data[:] = 0.55
    image.mutable_data[10:30, 10:30] = 0.50                  # a step: its edges may drop out

    def cloud(model):
        system = DepthToPointCloud(K, 0.1, 2.0, seed=3, noise_model=model)
        context = system.CreateDefaultContext()
        system.GetInputPort("depth_image").FixValue(context, image)
        system.GetInputPort("X_WC").FixValue(context, RigidTransform())
        return system.get_output_port().Eval(context).xyzs().T

    exact, noisy = cloud(None), cloud(NAMED["structured_light"])
    assert len(exact) == K.width * K.height
    np.testing.assert_allclose(np.unique(exact[:, 2]), [0.5, 0.55], rtol=1e-6)
    assert len(noisy) < len(exact) and np.abs(noisy[:, 2] - 0.525).max() < 0.04
    assert len(np.unique(noisy[:, 2])) > 2                   # no longer two flat planes
    np.testing.assert_array_equal(noisy, cloud(NAMED["structured_light"]))   # seeded


def test_a_released_diagram_is_freed():
    """pydrake keeps a diagram with Python systems alive for ever; release_diagram lets it go
    (systems/lifetime.py), with what its systems held."""
    import gc
    import weakref

    from pydrake.systems.framework import DiagramBuilder

    from systems.lifetime import release_diagram

    class Payload:
        pass

    def build():
        builder = DiagramBuilder()
        selector = builder.AddSystem(GraspSelector(HAND))
        selector.payload = Payload()
        sub = DiagramBuilder()
        sub.AddSystem(GripperCommandToDesiredState(HAND.max_aperture))
        builder.AddSystem(sub.Build())
        diagram = builder.Build()
        diagram.CreateDefaultContext()
        return diagram, weakref.ref(selector.payload)

    kept, kept_payload = build()
    ref = weakref.ref(kept)
    del kept
    gc.collect()
    assert ref() is not None and kept_payload() is not None      # the leak this guards against
    diagram, payload = build()
    ref = weakref.ref(diagram)
    assert release_diagram(diagram) == 2                          # the selector, and the driver inside
    del diagram
    gc.collect()
    assert ref() is None and payload() is None


def test_pick_ik_plans_the_closer_look_above_the_memorys_look_at(default_station, arm_checker, q_view):
    from stack.motion import ur5 as kin
    from stack.pick.cycle import CycleMemory
    from systems.pick_ik import PickIK

    s = load_scenario()
    ik = PickIK(default_hand(), X_tool0_C=default_station.X_tool0_C, view_position=s.planner.view_position,
                drop_position=s.planner.drop_position, q_home=s.arm.q_home, lift_height=s.planner.lift_height,
                checker=arm_checker)
    ctx = ik.CreateDefaultContext()
    ik.GetInputPort("ur5.state").FixValue(ctx, np.concatenate([q_view, np.zeros(6)]))

    def camera_at(look_at):
        ik.GetInputPort("cycle_status").FixValue(ctx, AbstractValue.Make(CycleMemory(look_at=look_at)))
        path = ik.GetOutputPort("view_path").Eval(ctx)
        if path.waypoints is None:
            return path.error
        X_WC = kin.fk(path.waypoints[-1]) @ default_station.X_tool0_C
        assert X_WC[:3, 2] @ [0, 0, -1.0] > 0.999                         # looking straight down
        return X_WC[:3, 3]

    # no look_at: the viewpoint itself
    np.testing.assert_allclose(camera_at(None), s.planner.view_position, atol=1e-6)
    # above a grasp near the table's edge, at the viewpoint's height
    np.testing.assert_allclose(camera_at(np.array([0.3, -0.2, 0.05])), [0.3, -0.2, 0.55], atol=1e-6)
    # out of reach at that height (0.75 m out in the base frame): lower, still above it
    far = camera_at(np.array([0.72, 0.28, 0.05]))
    assert not isinstance(far, str), far
    np.testing.assert_allclose(far[:2], [0.72, 0.28], atol=1e-6)
    assert far[2] < 0.55 - 0.05
    # nowhere to look from: the path's error says so
    assert "no viewpoint above [2.0, 0.0]" in camera_at(np.array([2.0, 0.0, 0.05]))
