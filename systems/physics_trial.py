"""Physics grasp trials in MultibodyPlant: does a grasp hold the object through a shake?

The protocol (docs/DESIGN.md "Physics grasp trials", after the paper's PyBullet section): a floating
Robotiq 2F-85 (our SDF, its coupler and force-limited finger drive) in a top-down pose; the
object placed at the inverse of the grasp pose, so that the grasp frame G of the hand is the
grasp's; gravity off for the object (its weight cancelled by an applied force) while the
fingers close; gravity on; a shaking motion of the hand; a rest; success when the object is
still in the hand. Starting in collision (the open hand inside the object) is a failure. The
object has a uniform mass (0.5 kg) and constant friction.

"Floating" here: the hand's base hangs from the world through a vertical slide and a horizontal
hinge (about x_W), both PD-driven along the shake's trajectory, so the hand moves as commanded
while contact acts on it. The shake (:class:`TrialConfig`): ``shake_cycles_z`` cycles of a
vertical oscillation, then ``shake_cycles_rot`` cycles of a rocking about x_W, at
``shake_frequency``; the default, 4 + 4 cycles at 1 Hz, is the paper's "approximately 8 s".

One trial is :func:`run_trial`; a robust label (:func:`robust_label`) is the majority over the
pose and ``perturbations`` perturbed copies of it
(:func:`stack.evaluation.physics.perturbations`: rotation up to 5 deg about a random axis,
translation up to 3 mm), each a trial; :func:`robust_label_task` is one robust label as a task
of the executor (what ``python -m stack.physics_eval`` runs).
"""
from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import AddMultibodyPlant, ExternallyAppliedSpatialForce, MultibodyPlantConfig
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from stack.evaluation.physics import perturbations
from stack.geometry.hand import HandGeometry, default_hand
from stack.objects import write_sdf
from systems.scene import GRIPPER_URL, make_parser

# Outcomes of a trial.
HELD = "held"
DROPPED = "dropped"
IN_COLLISION = "starts_in_collision"
DIVERGED = "diverged"
OUTCOMES = (HELD, DROPPED, IN_COLLISION, DIVERGED)


@dataclasses.dataclass
class TrialConfig:
    """The trial's numbers. Seconds, metres, radians (degrees where named), kilograms."""

    # 4 ms (2 ms until 2026-12-17: the same outcome in 99.5 % of a physics_eval run's trials at
    # 1.8x the speed; docs/RESULTS.md, "A faster simulation")
    time_step: float = 0.004
    object_mass: float = 0.5
    object_friction: float = 0.8
    # Fingers close with the object's weight cancelled, then gravity comes on for settle_time.
    # 1.6 s: the finger drive closes a fully open hand as 85 mm exp(-t / 0.4 s), so 1.6 s leaves
    # 1.6 mm, less than any part a finger closes on. (0.6 s until 2026-12-24 left 19 mm: a
    # bowl's wall, 6-9 mm, was not yet touched when gravity came on, and fell; docs/RESULTS.md,
    # "Physics trials that let go before the fingers had closed".)
    close_time: float = 1.6
    settle_time: float = 0.3
    # The shake: cycles of a vertical oscillation, then of a rocking about x_W.
    shake_frequency: float = 1.0
    shake_cycles_z: int = 4
    shake_cycles_rot: int = 4
    shake_amplitude_z: float = 0.05
    shake_amplitude_deg: float = 30.0
    rest_time: float = 0.5
    # Held at the end: the object's centre no farther from G than it was when the fingers had
    # closed, plus this (the loop's rule, systems/task_planner.py). An object that slips out falls
    # away (there is no floor); one that turns in the fingers about the pads stays as near, and
    # is held, as the paper's "falls below a certain distance from the gripper" has it.
    held_distance: float = 0.03
    # Finger drive (as the station's): force limit N, PD gains.
    force_limit: float = 100.0
    finger_kp: float = 4.0e4
    finger_kd: float = 1.6e4
    # Open hand at the start: finger slide 0 = fully open (the labels' hand).
    initial_finger_q: float = 0.0

    @property
    def shake_time(self) -> float:
        return (self.shake_cycles_z + self.shake_cycles_rot) / self.shake_frequency

    @property
    def duration(self) -> float:
        return self.close_time + self.settle_time + self.shake_time + self.rest_time


def parse_trial_config(text: str) -> dict:
    """The trial settings of a yaml mapping of :class:`TrialConfig` fields (``physics_eval
    --trial``), checked, with the time step and the close time always in it (a run records what
    its trials used).

    Raises:
      ValueError: not a mapping, an unknown field (the message lists the known ones), a shake
        cycle (``--shake-cycles`` sets those), or a value TrialConfig refuses.
    """
    try:
        tree = yaml.safe_load(text) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"--trial {text!r} is not yaml: {e}") from None
    if not isinstance(tree, dict):
        raise ValueError(f"--trial {text!r}: give a mapping, e.g. '{{time_step: 0.002}}'")
    fields = {f.name for f in dataclasses.fields(TrialConfig)}
    unknown = sorted(set(tree) - fields)
    if unknown:
        raise ValueError(f"--trial: unknown field(s) {unknown}; TrialConfig has {sorted(fields)}")
    if {"shake_cycles_z", "shake_cycles_rot"} & set(tree):
        raise ValueError("--trial: set the shake's cycles with --shake-cycles")
    cfg = TrialConfig(**tree)
    if not cfg.time_step > 0:
        raise ValueError(f"--trial: time_step must be positive, got {cfg.time_step}")
    if not cfg.close_time > 0:
        raise ValueError(f"--trial: close_time must be positive, got {cfg.close_time}")
    return dict(sorted({**tree, "time_step": cfg.time_step, "close_time": cfg.close_time}.items()))


@dataclasses.dataclass
class TrialResult:
    """One trial: ``outcome`` one of OUTCOMES; ``success`` = (outcome == "held")."""

    outcome: str
    success: bool
    drift: float          # |object centre in G now - at close|, metres (nan when not simulated)
    penetration: float    # deepest initial penetration hand/object, metres (0 when free)
    sim_time: float
    wall_s: float
    message: str = ""
    # For "starts_in_collision": the hand's collision geometry that is deepest in the object.
    colliding_part: str = ""
    # |object centre - G| at the end minus at close, metres (held: <= held_distance); nan when
    # not simulated. ``drift`` > held_distance with a held outcome: it turned in the fingers.
    distance_gain: float = float("nan")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# The hand hangs at this height; the world is empty otherwise (no table, no floor).
_Z_HAND = 1.0


def _shake_trajectory(cfg: TrialConfig) -> PiecewisePolynomial:
    """[z, theta] over time: still while closing and settling, then the shake, then still."""
    t0 = cfg.close_time + cfg.settle_time
    w = 2.0 * np.pi * cfg.shake_frequency
    tz = cfg.shake_cycles_z / cfg.shake_frequency
    tr = cfg.shake_cycles_rot / cfg.shake_frequency
    ts = np.concatenate([[0.0, t0], t0 + np.linspace(0.0, tz + tr, int(40 * (tz + tr)) + 1)[1:],
                         [t0 + tz + tr + cfg.rest_time + 1.0]])
    z = np.zeros_like(ts)
    th = np.zeros_like(ts)
    s = ts - t0
    in_z = (s > 0) & (s <= tz)
    in_r = (s > tz) & (s <= tz + tr)
    z[in_z] = cfg.shake_amplitude_z * np.sin(w * s[in_z])
    th[in_r] = np.radians(cfg.shake_amplitude_deg) * np.sin(w * (s[in_r] - tz))
    return PiecewisePolynomial.CubicShapePreserving(ts, np.vstack([z, th]), zero_end_point_derivatives=True)


@dataclasses.dataclass
class _Trial:
    """A trial's diagram, set to its initial state (the hand open, the object at X_WO)."""

    simulator: Simulator
    plant: object
    scene_graph: object
    body: object
    gripper: object
    mount: object
    X_Wc: RigidTransform
    X_WG: np.ndarray
    tmp: object  # the TemporaryDirectory holding the object's SDF, kept alive with the trial


def _build_trial(obj, X_OG: np.ndarray, hand: HandGeometry, cfg: TrialConfig,
                 sdf_dir: str | Path | None) -> _Trial:
    X_OG = np.asarray(X_OG, float)
    if X_OG.shape != (4, 4) or not np.all(np.isfinite(X_OG)):
        raise ValueError(f"run_trial: X_OG must be a finite 4x4 pose, got shape {X_OG.shape}")
    obj = obj.with_mass(cfg.object_mass)

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=cfg.time_step, discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback"), builder)
    parser = make_parser(plant)
    (gripper,) = parser.AddModels(url=GRIPPER_URL)
    # The floating mount: world -(slide z)- carriage -(hinge x)- mount =weld= robotiq_base.
    shaker = plant.AddModelInstance("shaker")
    inertia = SpatialInertia.SolidBoxWithMass(1.0, 0.05, 0.05, 0.05)
    carriage = plant.AddRigidBody("carriage", shaker, inertia)
    mount = plant.AddRigidBody("mount", shaker, inertia)
    X_Wc = RigidTransform([0.0, 0.0, _Z_HAND])
    origin = plant.AddFrame(FixedOffsetFrame("slide_origin", plant.world_frame(), X_Wc))
    slide = plant.AddJoint(PrismaticJoint("slide", origin, carriage.body_frame(), [0, 0, 1]))
    hinge = plant.AddJoint(RevoluteJoint("hinge", carriage.body_frame(), mount.body_frame(), [1, 0, 0]))
    for joint in (slide, hinge):
        a = plant.AddJointActuator(f"{joint.name()}_drive", joint)
        a.set_controller_gains(PdControllerGains(p=4.0e4 if joint is slide else 4.0e3,
                                                 d=2.0e3 if joint is slide else 2.0e2))
    # Top-down: approach z_G = -z_W; G at the hinge axis, so rocking turns the hand about G.
    X_WG = np.eye(4)
    X_WG[:3, :3] = RotationMatrix.MakeXRotation(np.pi).matrix()
    X_WG[:3, 3] = X_Wc.translation()
    X_G_base = np.linalg.inv(hand.X_tool0_G())  # robotiq_base coincides with tool0
    plant.WeldFrames(mount.body_frame(), plant.GetFrameByName("robotiq_base", gripper),
                     RigidTransform(np.linalg.inv(X_Wc.GetAsMatrix4()) @ X_WG @ X_G_base))
    for a_index in plant.GetJointActuatorIndices():
        a = plant.get_joint_actuator(a_index)
        if a.model_instance() == gripper:
            a.set_controller_gains(PdControllerGains(p=cfg.finger_kp, d=cfg.finger_kd))
            a.set_effort_limit(cfg.force_limit)
    tmp = None
    if sdf_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="qd_trial_")
        sdf_dir = tmp.name
    sdf = write_sdf(obj, Path(sdf_dir), friction=cfg.object_friction, hydroelastic="rigid")
    (obj_instance,) = parser.AddModels(str(sdf))
    body = plant.get_body(plant.GetBodyIndices(obj_instance)[0])
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -9.81])
    plant.Finalize()
    traj = _shake_trajectory(cfg)
    source = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(shaker))
    fingers = builder.AddSystem(ConstantVectorSource([hand.max_aperture / 2.0, 0.0]))
    builder.Connect(fingers.get_output_port(), plant.get_desired_state_input_port(gripper))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(context)
    plant.GetJointByName("left_finger_joint", gripper).set_translation(pc, cfg.initial_finger_q)
    plant.GetJointByName("right_finger_joint", gripper).set_translation(pc, cfg.initial_finger_q)
    X_WO = X_WG @ np.linalg.inv(X_OG)
    plant.SetFreeBodyPose(pc, body, RigidTransform(X_WO))
    return _Trial(simulator, plant, scene_graph, body, gripper, mount, X_Wc, X_WG, tmp)


def initial_contacts(obj, X_OG: np.ndarray, *, hand: HandGeometry | None = None,
                     config: TrialConfig | None = None) -> list[tuple[str, float]]:
    """Where the open hand of a trial of ``X_OG`` starts inside the object, without simulating:
    ``(hand geometry, depth in metres)`` for each penetrating pair, deepest first (empty when
    the hand is free). The geometry names are the gripper SDF's collision names, e.g.
    ``"body_collision"`` (the chassis), ``"palm_collision"``, ``"left_pad_collision"``.
    ``config`` None: the default :class:`TrialConfig`."""
    config = TrialConfig() if config is None else config
    trial = _build_trial(obj, X_OG, hand or default_hand(), config, None)
    return _penetrations(trial)


def run_trial(obj, X_OG: np.ndarray, *, hand: HandGeometry | None = None,
              config: TrialConfig | None = None, sdf_dir: str | Path | None = None) -> TrialResult:
    """One physics trial of the grasp ``X_OG`` (4x4, the grasp frame in the object's frame O)
    on ``obj`` (a :class:`stack.objects.ObjectModel`; its mass is set to ``object_mass``);
    ``config`` None: the default :class:`TrialConfig`.

    Never raises for a bad simulation: a contact solve that fails, or a state that is no longer
    finite, is the outcome "diverged" with the error in ``message``.
    """
    wall0 = time.perf_counter()
    hand = hand or default_hand()
    cfg = TrialConfig() if config is None else config
    trial = _build_trial(obj, X_OG, hand, cfg, sdf_dir)
    simulator, plant, body, mount = trial.simulator, trial.plant, trial.body, trial.mount
    X_Wc, X_WG = trial.X_Wc, trial.X_WG
    context = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(context)

    contacts = _penetrations(trial)
    if contacts:
        part, penetration = contacts[0]
        return TrialResult(IN_COLLISION, False, float("nan"), penetration, 0.0, time.perf_counter() - wall0,
                           f"the open hand starts {penetration * 1e3:.1f} mm inside the object "
                           f"(deepest at {part})", part)

    force, port = _cancel_weight(trial, cfg)

    def hand_pose():
        X_Wm = plant.EvalBodyPoseInWorld(pc, mount).GetAsMatrix4()
        return X_Wm @ np.linalg.inv(X_Wc.GetAsMatrix4()) @ X_WG

    def p_GO():
        X = np.linalg.inv(hand_pose()) @ plant.EvalBodyPoseInWorld(pc, body).GetAsMatrix4()
        return X[:3, 3]

    try:
        simulator.AdvanceTo(cfg.close_time)
        p_close = p_GO()
        force.F_Bq_W = SpatialForce(np.zeros(3), np.zeros(3))  # gravity on
        port.FixValue(pc, AbstractValue.Make([force]))
        t_end = cfg.duration
        t = cfg.close_time
        while t < t_end - 1e-9:  # in steps, to stop early once the object has fallen away
            t = min(t + 0.5, t_end)
            simulator.AdvanceTo(t)
            p = p_GO()
            if not np.all(np.isfinite(p)):
                raise RuntimeError("the state is no longer finite")
            # fallen away: no need to simulate the rest
            if np.linalg.norm(p) - np.linalg.norm(p_close) > 0.25:
                break
    except RuntimeError as e:
        return TrialResult(DIVERGED, False, float("nan"), 0.0, context.get_time(),
                           time.perf_counter() - wall0, f"{type(e).__name__}: {e}")
    p_end = p_GO()
    drift = float(np.linalg.norm(p_end - p_close))
    gain = float(np.linalg.norm(p_end) - np.linalg.norm(p_close))
    held = gain <= cfg.held_distance
    return TrialResult(HELD if held else DROPPED, held, drift, 0.0, context.get_time(),
                       time.perf_counter() - wall0, distance_gain=gain)


@dataclasses.dataclass
class ClosedGrip:
    """The hand of a trial when gravity comes on (:func:`closed_grip`): the fingers' opening
    (metres) and, per contact between the hand and the object, the hand geometry, the object's
    piece, the contact area (m^2; 0 for a point contact) and the force's magnitude (N)."""

    opening: float
    contacts: list[tuple[str, str, float, float]]
    in_collision: str = ""     # the deepest hand part when the open hand starts inside the object
    message: str = ""          # the error, when the close's simulation failed (nothing listed)


def closed_grip(obj, X_OG: np.ndarray, *, hand: HandGeometry | None = None,
                config: TrialConfig | None = None) -> ClosedGrip:
    """What a trial of ``X_OG`` holds at the end of ``config.close_time`` (the object weightless
    until then): simulates the close only. An open hand that starts inside the object is not
    simulated (``in_collision`` names the part; the opening is the open hand's); a close whose
    simulation fails lists nothing and says why in ``message``."""
    hand = hand or default_hand()
    cfg = TrialConfig() if config is None else config
    trial = _build_trial(obj, X_OG, hand, cfg, None)
    plant, simulator = trial.plant, trial.simulator
    pc = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())

    def opening():
        q = [plant.GetJointByName(n, trial.gripper).get_translation(pc)
             for n in ("left_finger_joint", "right_finger_joint")]
        return float(hand.max_aperture - sum(q))

    contacts = _penetrations(trial)
    if contacts:
        return ClosedGrip(opening(), [], contacts[0][0])
    _cancel_weight(trial, cfg)
    try:
        simulator.AdvanceTo(cfg.close_time)
    except RuntimeError as e:
        return ClosedGrip(float("nan"), [], "", f"{type(e).__name__}: {e}")
    inspector = trial.scene_graph.model_inspector()
    obj_ids = set(plant.GetCollisionGeometriesForBody(trial.body))
    results = plant.get_contact_results_output_port().Eval(pc)
    out = []

    def add(a, b, area, force):      # a pair of geometries, the object's second when it is one
        if a in obj_ids:
            a, b = b, a
        if b in obj_ids:
            out.append((inspector.GetName(a).split("::")[-1], inspector.GetName(b).split("::")[-1],
                        float(area), float(np.linalg.norm(force))))

    for k in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(k)
        surface = info.contact_surface()
        add(surface.id_M(), surface.id_N(), surface.total_area(), info.F_Ac_W().translational())
    for k in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(k)
        add(info.point_pair().id_A, info.point_pair().id_B, 0.0, info.contact_force())
    return ClosedGrip(opening(), sorted(out, key=lambda c: -c[3]))


def _cancel_weight(trial: _Trial, cfg: TrialConfig):
    """Applies a force that cancels the object's weight (it floats while the fingers close);
    returns it and the plant's applied-force port, for turning gravity on later."""
    plant = trial.plant
    force = ExternallyAppliedSpatialForce()
    force.body_index = trial.body.index()
    force.p_BoBq_B = np.zeros(3)
    force.F_Bq_W = SpatialForce(np.zeros(3), [0.0, 0.0, cfg.object_mass * 9.81])
    port = plant.get_applied_spatial_force_input_port()
    port.FixValue(plant.GetMyMutableContextFromRoot(trial.simulator.get_mutable_context()),
                  AbstractValue.Make([force]))
    return force, port


def _penetrations(trial: _Trial) -> list[tuple[str, float]]:
    """(hand geometry name, depth m) of each hand/object penetration, deepest first."""
    plant = trial.plant
    query = plant.get_geometry_query_input_port().Eval(
        plant.GetMyContextFromRoot(trial.simulator.get_context()))
    inspector = query.inspector()
    obj_ids = set(plant.GetCollisionGeometriesForBody(trial.body))
    hand_ids = set()
    for b in plant.GetBodyIndices(trial.gripper):
        hand_ids.update(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
    out = []
    for pair in query.ComputePointPairPenetration():
        if {pair.id_A, pair.id_B} & obj_ids and {pair.id_A, pair.id_B} & hand_ids:
            hand_id = pair.id_A if pair.id_A in hand_ids else pair.id_B
            out.append((inspector.GetName(hand_id).split("::")[-1], float(pair.depth)))
    return sorted(out, key=lambda c: -c[1])


@dataclasses.dataclass
class RobustLabel:
    """The majority of the trials on a pose and its perturbations."""

    label: bool
    successes: int
    trials: list[TrialResult]

    def to_dict(self) -> dict:
        return {"label": self.label, "successes": self.successes,
                "trials": [t.to_dict() for t in self.trials]}


def robust_label(obj, X_OG: np.ndarray, rng: np.random.Generator, *, count: int = 4,
                 hand: HandGeometry | None = None, config: TrialConfig | None = None) -> RobustLabel:
    """The grasp's robust physics label: a trial on ``X_OG`` and on ``count`` perturbations of
    it (:func:`stack.evaluation.physics.perturbations`); positive when more than half of them
    hold the object. ``config`` None: the default :class:`TrialConfig` (made once, shared by the
    trials)."""
    config = TrialConfig() if config is None else config
    poses = [np.asarray(X_OG, float)] + perturbations(X_OG, rng, count)
    with tempfile.TemporaryDirectory(prefix="qd_trial_") as d:
        trials = [run_trial(obj, X, hand=hand, config=config, sdf_dir=d) for X in poses]
    n = sum(t.success for t in trials)
    return RobustLabel(2 * n > len(trials), n, trials)


def robust_label_task(obj, X_OG, seed: int, config: dict, count: int) -> dict:
    """One grasp's robust physics label (:func:`robust_label` on the pose and ``count``
    perturbations drawn from ``default_rng(seed)``, trials of ``TrialConfig(**config)``) as a
    task for the executor: a JSON-able result."""
    lab = robust_label(obj, np.asarray(X_OG, float), np.random.default_rng(seed), count=count,
                       config=TrialConfig(**config))
    return {"label": bool(lab.label), "successes": lab.successes,
            "outcomes": [t.outcome for t in lab.trials],
            "trial_wall_s": [t.wall_s for t in lab.trials],
            "messages": [t.message for t in lab.trials if t.message],
            "colliding_parts": [t.colliding_part for t in lab.trials],
            # the end state, so other rules of "held" can be applied to the same trials
            "drifts": [t.drift for t in lab.trials], "distance_gains": [t.distance_gain for t in lab.trials],
            "held_rule": "distance_gain <= held_distance"}
