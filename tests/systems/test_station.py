"""The station diagram: named ports, the arm held by PD + gravity compensation, the gripper's
width command, the wrist camera's view of the table."""
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from systems.station import MakeStation

INPUTS = {"ur5.desired_state", "gripper.command"}
OUTPUTS = {"ur5.state", "ur5.position", "gripper.state", "gripper.width", "camera.depth_image",
           "camera.X_WC", "camera.point_cloud_W", "body_poses", "contact_results", "query_object",
           "plant_state"}


def _hold(station, q, width):
    builder = DiagramBuilder()
    s = builder.AddSystem(station.diagram)
    src = builder.AddSystem(ConstantVectorSource(np.concatenate([q, np.zeros(6)])))
    builder.Connect(src.get_output_port(), s.GetInputPort("ur5.desired_state"))
    w = builder.AddSystem(ConstantVectorSource([width]))
    builder.Connect(w.get_output_port(), s.GetInputPort("gripper.command"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.Initialize()
    return sim, s


def test_ports_are_named(scenario):
    d = MakeStation(scenario).diagram
    assert {d.get_input_port(i).get_name() for i in range(d.num_input_ports())} == INPUTS
    assert OUTPUTS <= {d.get_output_port(i).get_name() for i in range(d.num_output_ports())}


def test_arm_holds_its_pose_and_gripper_follows_command(scenario, q_view):
    q = q_view
    station = MakeStation(scenario, q_ur5=q)
    sim, s = _hold(station, q, 0.04)
    sim.AdvanceTo(1.5)
    ctx = s.GetMyContextFromRoot(sim.get_context())
    q_now = s.GetOutputPort("ur5.position").Eval(ctx)
    np.testing.assert_allclose(q_now, q, atol=2e-3, err_msg="the arm sags: gravity compensation or PD is off")
    width = s.GetOutputPort("gripper.width").Eval(ctx)[0]
    assert abs(width - 0.04) < 2e-3, f"gripper width {width}, commanded 0.04"


def test_without_gravity_compensation_the_arm_would_sag(scenario, q_view):
    """The check above can fail: with the PD alone (gains 100x lower) the arm visibly sags."""
    scenario.arm.kp = [k / 100 for k in scenario.arm.kp]
    q = q_view
    station = MakeStation(scenario, q_ur5=q)
    # Disconnect gravity compensation by zeroing the control plant's gravity.
    gc = station.diagram.GetSubsystemByName("gravity_compensation")
    gc._plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    sim, s = _hold(station, q, 0.085)
    sim.AdvanceTo(1.0)
    q_now = s.GetOutputPort("ur5.position").Eval(s.GetMyContextFromRoot(sim.get_context()))
    assert np.max(np.abs(q_now - q)) > 5e-3


def test_camera_sees_the_table_from_the_viewpoint(scenario, q_view):
    q = q_view
    station = MakeStation(scenario, q_ur5=q)
    sim, s = _hold(station, q, 0.085)
    ctx = s.GetMyContextFromRoot(sim.get_context())
    X_WC = s.GetOutputPort("camera.X_WC").Eval(ctx).GetAsMatrix4()
    np.testing.assert_allclose(X_WC[:3, 3], scenario.planner.view_position, atol=1e-6)
    np.testing.assert_allclose(X_WC[:3, 2], [0, 0, -1], atol=1e-6)
    cloud = s.GetOutputPort("camera.point_cloud_W").Eval(ctx).xyzs().T
    cx, cy = station.table.center_xy
    on_table = np.abs(cloud[:, 2] - station.table.z) < 1e-3
    assert on_table.mean() > 0.5, "most of the view should be the table top"
    p = cloud[on_table]
    np.testing.assert_allclose(np.median(p[:, :2], axis=0), [cx, cy], atol=0.05)
    depth = np.asarray(s.GetOutputPort("camera.depth_image").Eval(ctx).data)
    assert depth.shape[:2] == (scenario.camera.height, scenario.camera.width)


def test_station_table_is_the_loaded_table_models_top(scenario):
    """Station.table is read from the station's own plant, the same as table_top(scenario);
    objects without poses start stacked above its centre."""
    from stack.objects import make_object_set
    from systems.scene import table_top

    station = MakeStation(scenario, make_object_set("household", 2, 0))
    assert station.table == table_top(scenario)
    context = station.diagram.CreateDefaultContext()
    for X in station.object_poses(context):
        np.testing.assert_array_equal(X[:2, 3], station.table.center_xy)
        assert X[2, 3] > station.table.z
