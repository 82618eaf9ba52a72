"""The UR5 URDF against an independent DH computation, and stack.motion.ur5 FK/IK."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from models import MODELS_DIR, add_to_package_map
from stack.motion import ur5 as kin

pydrake_all = pytest.importorskip("pydrake.all")

URL = "package://qd_models/ur5/ur5.urdf"
DH_D = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
DH_A = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
DH_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
LINK_MASSES = {"base_link": 4.0, "shoulder_link": 3.7, "upper_arm_link": 8.393,
               "forearm_link": 2.275, "wrist_1_link": 1.219, "wrist_2_link": 1.219,
               "wrist_3_link": 0.1879}
EFFORTS = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
LOOKING_DOWN = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


def dh_reference(q):
    """Standard DH product written out here, independent of stack/ (A_i = Rz Tz Tx Rx)."""
    X = np.eye(4)
    for theta, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        X = X @ np.array([[ct, -st * ca, st * sa, a * ct],
                          [st, ct * ca, -ct * sa, a * st],
                          [0.0, sa, ca, d],
                          [0.0, 0.0, 0.0, 1.0]])
    return X


@pytest.fixture(scope="module")
def station():
    builder = pydrake_all.DiagramBuilder()
    plant, scene_graph = pydrake_all.AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = pydrake_all.Parser(plant)
    parser.SetStrictParsing()               # any parser warning is an error
    add_to_package_map(parser.package_map())
    (model,) = parser.AddModels(url=URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", model))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return dict(plant=plant, scene_graph=scene_graph, model=model, diagram=diagram,
                context=context, plant_context=plant.GetMyContextFromRoot(context),
                sg_context=scene_graph.GetMyContextFromRoot(context))


def test_urdf_is_the_generator_output():
    spec = importlib.util.spec_from_file_location("make_ur5_urdf", MODELS_DIR / "ur5" / "make_ur5_urdf.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    text = (MODELS_DIR / "ur5" / "ur5.urdf").read_text()
    assert text == gen.build(), "ur5.urdf is stale: run python models/ur5/make_ur5_urdf.py"


def test_plant_fk_matches_dh(station):
    plant, ctx = station["plant"], station["plant_context"]
    base, tool0 = plant.GetFrameByName("base_link"), plant.GetFrameByName("tool0")
    rng = np.random.default_rng(0)
    for q in rng.uniform(-2 * np.pi, 2 * np.pi, size=(60, 6)):
        plant.SetPositions(ctx, q)
        X_plant = plant.CalcRelativeTransform(ctx, base, tool0).GetAsMatrix4()
        X_ref = dh_reference(q)
        np.testing.assert_allclose(X_plant, X_ref, atol=1e-9, err_msg=f"URDF FK != DH at q={q}")
        np.testing.assert_allclose(kin.fk(q), X_ref, atol=1e-9, err_msg=f"stack fk != DH at q={q}")


def test_zero_pose_is_the_known_ur5_home():
    # Arm stretched along -x of base_link (DH frame 0), wrist offsets along -y.
    np.testing.assert_allclose(kin.fk(np.zeros(6))[:3, 3], [-0.81725, -0.19145, 0.089159 - 0.09465],
                               atol=1e-12)


def test_joint_order_limits_masses_actuators(station):
    plant, model = station["plant"], station["model"]
    assert plant.num_positions() == 6 and plant.num_actuators() == 6
    for i, name in enumerate(kin.JOINT_NAMES):
        joint = plant.GetJointByName(name, model)
        assert joint.position_start() == i, f"{name} is not joint {i} in the plant"
        np.testing.assert_allclose(joint.position_lower_limits(), [-2 * np.pi], err_msg=name)
        np.testing.assert_allclose(joint.position_upper_limits(), [2 * np.pi], err_msg=name)
        np.testing.assert_allclose(joint.velocity_upper_limits(), [3.15], err_msg=name)
    efforts = {plant.get_joint_actuator(a).joint().name(): plant.get_joint_actuator(a).effort_limit()
               for a in plant.GetJointActuatorIndices(model)}
    assert efforts == dict(zip(kin.JOINT_NAMES, EFFORTS)), f"actuators/effort limits: {efforts}"
    np.testing.assert_allclose(kin.TORQUE_MAX, EFFORTS)
    np.testing.assert_allclose(kin.V_MAX, 3.15)
    np.testing.assert_allclose(kin.Q_LOWER, -2 * np.pi)
    np.testing.assert_allclose(kin.Q_UPPER, 2 * np.pi)
    assert np.all(kin.A_MAX > 0)
    for name, mass in LINK_MASSES.items():
        body = plant.GetBodyByName(name, model)
        assert body.default_mass() == pytest.approx(mass), name
        M = body.default_spatial_inertia()
        assert M.IsPhysicallyValid(), f"{name} inertia is not physically valid"


@pytest.mark.parametrize("q", [np.zeros(6), LOOKING_DOWN], ids=["zero", "looking_down"])
def test_no_self_collision(station, q):
    plant, sg = station["plant"], station["scene_graph"]
    plant.SetPositions(station["plant_context"], q)
    query = sg.get_query_output_port().Eval(station["sg_context"])
    inspector = query.inspector()
    pairs = query.ComputePointPairPenetration()
    assert not pairs, "self-collision: " + ", ".join(
        f"{inspector.GetName(p.id_A)}/{inspector.GetName(p.id_B)} {p.depth:.4f} m" for p in pairs)
    near = query.ComputeSignedDistancePairwiseClosestPoints(0.003)
    assert not near, "links closer than 3 mm: " + ", ".join(
        f"{inspector.GetName(p.id_A)}/{inspector.GetName(p.id_B)} {p.distance:.4f} m" for p in near)


def test_looking_down_points_the_flange_down():
    np.testing.assert_allclose(kin.fk(LOOKING_DOWN)[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)


def test_ik_round_trip():
    rng = np.random.default_rng(1)
    Q = rng.uniform(-np.pi, np.pi, size=(200, 6))
    X = np.array([dh_reference(q) for q in Q])
    for q, X_target in zip(Q, X):
        sols = kin.ik_all(X_target)
        assert len(sols) >= 1, f"no IK solution for the reachable pose from q={q}"
        for s in sols:
            np.testing.assert_allclose(dh_reference(s), X_target, atol=1e-9,
                                       err_msg=f"fk(ik) != X for solution {s}")
        assert np.all(sols >= kin.Q_LOWER) and np.all(sols <= kin.Q_UPPER)
        gap = np.abs((sols - q + np.pi) % (2 * np.pi) - np.pi).max(axis=1)
        assert gap.min() < 1e-7, f"the generating configuration {q} is not among {sols}"


def test_ik_batch_shape_nan_and_speed():
    rng = np.random.default_rng(2)
    X = kin.fk_batch(rng.uniform(-np.pi, np.pi, size=(300, 6)))
    X[0, :3, 3] = [2.0, 0.0, 0.0]                     # out of reach
    X[1, :3, 3] = [0.0, 0.0, 0.3]                     # wrist centre on the base axis
    X[1, :3, :3] = np.diag([1.0, -1.0, -1.0])
    Q = kin.ik_batch(X)
    assert Q.shape == (300, 8, 6)
    assert np.all(np.isnan(Q[:2])), "unreachable poses must give NaN rows"
    valid = np.all(np.isfinite(Q), axis=-1)
    assert np.all(valid[2:].any(axis=1))
    assert np.all(np.isnan(Q[~valid])), "a branch is either all finite or all NaN"
    np.testing.assert_allclose(kin.fk_batch(Q[valid]), np.repeat(X, 8, axis=0)[valid.ravel()],
                               atol=1e-9)
    assert kin.ik_all(X[0]).shape == (0, 6)
    assert kin.ik_closest(X[0], np.zeros(6)) is None


def test_ik_closest_prefers_the_seed_and_respects_limits():
    rng = np.random.default_rng(3)
    for q in rng.uniform(-np.pi, np.pi, size=(50, 6)):
        X = kin.fk(q)
        seed = q + rng.normal(scale=0.05, size=6)
        sol = kin.ik_closest(X, seed)
        np.testing.assert_allclose(kin.fk(sol), X, atol=1e-9)
        # q itself is a candidate, so the choice is at least as close (near a shoulder or
        # elbow singularity another branch can be closer still).
        assert np.sum((sol - seed) ** 2) <= np.sum((q - seed) ** 2) + 1e-12
        np.testing.assert_allclose(kin.ik_closest(X, q), q, atol=1e-7)
        # A seed one turn away on every joint gets the shifted copy of q (inside +-2 pi).
        shift = np.where(q < 0, 2 * np.pi, -2 * np.pi)
        np.testing.assert_allclose(kin.ik_closest(X, q + shift), q + shift, atol=1e-7)
        # Limits that exclude q's branch still give a solution inside them, or None.
        lo, hi = np.full(6, -np.pi), np.full(6, np.pi)
        lo[1], hi[1] = q[1] + 0.01, q[1] + 1.0
        sol = kin.ik_closest(X, q, lo, hi)
        if sol is not None:
            assert np.all(sol >= lo) and np.all(sol <= hi)
            np.testing.assert_allclose(kin.fk(sol), X, atol=1e-9)


def test_wrist_singularity_keeps_seed_q6():
    q = np.array([0.4, -1.2, 1.5, -1.9, 0.0, 0.3])    # q5 = 0: wrist 1 and 3 axes aligned
    X = kin.fk(q)
    seed = np.array([0.4, -1.2, 1.5, -1.9, 0.0, 1.1])
    sol = kin.ik_closest(X, seed)
    assert sol is not None and np.all(np.isfinite(sol))
    assert sol[5] == pytest.approx(1.1)
    np.testing.assert_allclose(kin.fk(sol), X, atol=1e-9)
    for q5 in [1e-9, 1e-6, np.pi - 1e-9]:
        q[4] = q5
        sols = kin.ik_all(kin.fk(q))
        assert len(sols) >= 1 and np.all(np.isfinite(sols)), f"q5={q5}"
