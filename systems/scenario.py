"""The typed scenario: everything a station, a clutter round and the motion stack are built from.

A scenario is a tree of dataclasses, made of Drake's own config structs and our small ones,
loaded from yaml with :func:`pydrake.common.yaml.yaml_load_typed`, so a misspelt key is an
error that names it. Named scenarios live in ``scenarios/*.yaml`` (a file may hold several,
keyed by name); ``load_scenario`` picks one and applies overrides.

World frame W: origin on the table top, z up; the UR5's base stands on a pedestal at the
origin, beside the table. The table, the pedestal, the floor and the clutter box are model
files (``models/scene/``) that the scenario names by URL (``scene.directives``,
``clutter.box_model``); their sizes and poses are in those files only, and the table top's
extent is read back from the loaded table model (:func:`systems.scene.table_top`).
"""
# (no "from __future__ import annotations": yaml_load_typed reads the field types at run time)

import dataclasses as dc
import hashlib
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import SceneGraphConfig
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

from models import MODELS_DIR
from stack.detection.factory import PRECISIONS
from stack.detection.interface import DETECTORS
from stack.detection.qd import MAX_PAD_CLEARANCE, MAX_STANDOFF, QDParams
from stack.geometry.depth_noise import NAMED as NAMED_NOISE
from stack.selection.hierarchy import LIFT_ORDERS, HierarchyConfig
from systems.scene import resolve_url, table_top

SCENARIOS_DIR = Path(__file__).resolve().parent.parent / "scenarios"
DEFAULT_SCENARIO_FILE = SCENARIOS_DIR / "clutter.yaml"


def _default_plant_config() -> MultibodyPlantConfig:
    # SAP with hydroelastic contact: point contact lets boxes rock and fingers sink (docs/DESIGN.md),
    # and the PD-controlled actuators of the arm and gripper need SAP.
    # 4 ms: at 5 ms the oracle's grasps slipped more often (docs/RESULTS.md, "A faster simulation").
    # SAP's near-rigid threshold 0.1 (Drake's default 1.0): SAP regularises contacts stiffer than
    # the step can resolve, and at 1.0 that let light objects held off their centre of mass turn
    # in the fingers by several degrees a second until they fell out (docs/RESULTS.md, "Why
    # objects slipped"); at 0.1 the oracle held all 92 of its grasps over seeds 0-9.
    return MultibodyPlantConfig(
        time_step=0.004,
        discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
        penetration_allowance=0.001,
        sap_near_rigid_threshold=0.1,
    )


@dc.dataclass
class SceneConfig:
    """The fixed scene around the robot, as model files (see models/scene/README.md)."""

    # Drake model directives (a .dmd.yaml, by package:// or file:// URL) that add and weld the
    # table, the robot's pedestal and the floor. They must add a model instance named `table`
    # whose one collision Box is the table top, with its top face in the plane z = 0 of W
    # (systems.scene.table_top reads the top's extent from it), and refer only to the world
    # and their own models. The table's size, friction and pose live in those files.
    directives: str = "package://qd_models/scene/table_scene.dmd.yaml"


@dc.dataclass
class ObjectsConfig:
    """Which objects a clutter round uses and how they are modelled for contact."""

    # A named object set (see stack.objects.object_set_names()) or a directory of meshes.
    object_set: str = "household"
    # Objects per round.
    count: int = 10
    # Coulomb friction of the objects.
    friction: float = 0.8
    # Contact model of the objects' convex pieces: "rigid", "compliant" or "none" (point).
    hydroelastic: str = "rigid"
    # Modulus for compliant objects, Pa.
    hydroelastic_modulus: float = 5.0e6
    # Most vertices of a convex piece in the simulation: pieces with more are thinned to this
    # many (stack.objects.convex.reduced_hull) when the station loads them. The detectors, the
    # labels and the pictures keep the object's mesh. Fewer vertices: fewer contact polygons
    # against the table and the pads, and a smaller SAP problem.
    contact_vertices: int = 64
    # Freeze objects nothing can move (systems.freeze): "fallen" (off the table, landed on the
    # floor: for good), "resting" (also those at rest on the table farther than 0.3 m from the
    # hand and the wrist, until the hand comes near or something moves above the table; never
    # during the close and the lift) or "none". A frozen object's joint is locked and its
    # contacts with the fixed scene and other frozen objects are filtered: it costs little.
    freeze: str = "resting"


@dc.dataclass
class ClutterConfig:
    """How the dense clutter is made: objects dropped into a box, the box turned over, lifted."""

    # The box rig's model (SDFormat, by package:// or file:// URL): the open box, its slide and
    # hinge, their PD drives. Its inner size is read from its walls (systems.scene.box_inner_size).
    box_model: str = "package://qd_models/scene/clutter_box.sdf"
    # Height of the box centre above the table while it is turned over, metres.
    box_center_height: float = 0.17
    # Objects are dropped from this height above the box's bottom, spaced by drop_spacing.
    drop_height: float = 0.10
    drop_spacing: float = 0.09
    # Seconds of simulated time: objects falling into the box, the turn, the lift, the settle.
    fill_time: float = 1.2
    turn_time: float = 1.0
    lift_time: float = 0.8
    settle_time: float = 1.5
    # Time step for the scene-making simulation (coarser than the station's is fine).
    time_step: float = 0.004


@dc.dataclass
class ArmConfig:
    """The UR5's joint-level drive: MultibodyPlant PD actuators plus gravity compensation."""

    # Proportional and derivative gains per joint (N m / rad, N m s / rad).
    kp: list[float] = dc.field(default_factory=lambda: [2000.0, 2000.0, 1500.0, 400.0, 400.0, 200.0])
    kd: list[float] = dc.field(default_factory=lambda: [200.0, 200.0, 150.0, 40.0, 40.0, 20.0])
    # Joint configuration at the start of a round, radians.
    q_home: list[float] = dc.field(default_factory=lambda: [3.14, -1.4, 1.2, -1.37, -1.57, 0.0])
    # Fraction of the UR5's joint speed (3.15 rad/s) and acceleration limit used for moves.
    speed_fraction: float = 0.5
    # Fraction used on the approach to and the lift from a grasp (slow, straight-line moves).
    approach_speed_fraction: float = 0.15


@dc.dataclass
class GripperConfig:
    """The 2F-85's drive: a position command with a force limit."""

    # Actuator force limit on the finger slide, newtons. The right finger follows the left
    # through a coupler, so each pad squeezes with half of it (100 N -> 50 N per pad, inside
    # the 2F-85's 20-235 N).
    force_limit: float = 100.0
    # PD gains of the finger slide (N/m, N s/m); stiff enough that the force limit, not the
    # gain, sets the grip once the pads touch (see models/robotiq_2f85/README.md).
    kp: float = 4.0e4
    kd: float = 1.6e4


def _wrist_camera_defaults() -> dict:
    with open(MODELS_DIR / "robotiq_2f85" / "wrist_camera.yaml") as f:
        return yaml.safe_load(f)


_CAMERA = _wrist_camera_defaults()


@dc.dataclass
class CameraConfig:
    """The wrist depth camera (Structure-sensor-like) on the gripper's bracket; defaults
    come from models/robotiq_2f85/wrist_camera.yaml, beside the model that mounts it."""

    width: int = int(_CAMERA["width"])
    height: int = int(_CAMERA["height"])
    fov_x_deg: float = float(_CAMERA["fov_x_deg"])
    # Depth range, metres; readings outside are dropped from the cloud.
    depth_min: float = float(_CAMERA["depth_min"])
    depth_max: float = float(_CAMERA["depth_max"])
    # Standard deviation of additive depth noise, metres (0: none).
    depth_noise: float = 0.0
    # The camera's noise model (stack.geometry.depth_noise.NAMED: none, structured_light),
    # applied to the depth image before depth_noise.
    noise_model: str = "none"


@dc.dataclass
class PlannerConfig:
    """The task planner's motions and the round's stopping rule."""

    # Where the wrist camera looks from: the camera's position in W, metres, looking straight
    # down at the table centre.
    view_position: list[float] = dc.field(default_factory=lambda: [0.5, 0.0, 0.55])
    # Distance of the pre-grasp pose behind the grasp along the approach, metres.
    pregrasp_distance: float = 0.10
    # Height of the lift above the grasp, metres.
    lift_height: float = 0.20
    # Where the gripper opens to drop an object (tool0 position in W), off the table.
    drop_position: list[float] = dc.field(default_factory=lambda: [0.05, -0.55, 0.30])
    # Time given to the gripper to close and to open, seconds.
    close_time: float = 0.8
    open_time: float = 0.4
    # Time the arm rests at the viewpoint before the picture, seconds.
    settle_time: float = 0.3
    # When the best executable grasp reaches out of the camera's view (the cloud is blind beyond
    # the image's border), look again from above it first (stack.pick.cycle, "A closer look").
    # Chosen on validation rounds (docs/RESULTS.md, "A closer look"); false: execute it at once.
    look_closer: bool = True
    # When a closer look finds nothing executable, go back to the viewpoint and look again,
    # executing the best executable grasp found there, in view or not (the grasps out of view
    # tried last; stack.pick.cycle, "A closer look"); false: the closer look ends the
    # observation as empty. Adopted by a rule written before its validation rounds
    # (docs/RESULTS.md, "After a closer look that finds nothing").
    closer_fallback: bool = True
    # When a look from the viewpoint finds no executable grasp, look from above the parts of the
    # table top its image does not cover (stack.pick.views.search_looks) before the observation
    # counts as empty (stack.pick.cycle, "Search looks"); false: the viewpoint's look alone.
    # A detector given every object on the table (the oracle) takes none: they find nothing new.
    # Chosen on validation rounds (docs/RESULTS.md, "Search looks").
    search_table: bool = True
    # Planner update period, seconds.
    period: float = 0.02
    # A round ends after this many failed attempts in a row.
    max_consecutive_failures: int = 3
    # ... or after this many observations in a row without an executable grasp (none found,
    # or none reachable; an observation is the viewpoint's look with its search looks, and a
    # closer look with closer_fallback off); between them the arm re-observes from the
    # viewpoint, so a stochastic detector samples the cloud afresh (1: the round ends at the
    # first).
    max_empty_observations: int = 3
    # ... or after max_attempts_factor * objects attempts.
    max_attempts_factor: float = 2.0
    # An object counts as held when it rose with the hand and its centre is no farther from
    # the grasp frame than when the fingers closed, plus this (it may swing), metres.
    held_distance: float = 0.03
    # Without a referee (a hardware station), the hand holds an object when the fingers stopped
    # this far apart or more after closing (the 2F-85 closes to 0 on nothing), metres.
    holding_width: float = 0.002
    # Grasp selection for the detectors that see only the cloud (all but the oracle): centre
    # each grasp on the visible points, push it forward, cluster aligned grasps and choose by
    # groups (stack.selection.hierarchy, parameters in the scenario's `selection` block); false:
    # rank all grasps at once.
    grasp_hierarchy: bool = True


@dc.dataclass
class DetectorConfig:
    """Which grasp detector the planner asks, and its settings."""

    # "qd" (default): the learned QD detector with the shipped weights; "qd-rot", "qd-gc":
    # its ablations; "gpd": the GPD-style geometric candidates scored by the GC network;
    # "oracle": ground-truth antipodal grasps from the true meshes and poses; the peers
    # (optional packages, README "Peer detectors"): "contact-graspnet" (Contact-GraspNet's
    # PyTorch port and its checkpoint), "gpg" (GPD's original candidate generator, ranked by its
    # own antipodal test) and "gpg-gc" (GPG's candidates scored by the GC network).
    name: str = "qd"
    # QD / GPD: folder holding rot.pt and gc.pt ("": the shipped models/qd).
    weights: str = ""
    # QD / GPD: points lower than this above the table are left out of the networks' inputs
    # (ROT's height maps, GC's images), which were trained on objects without a table; the
    # push and the collision checks still see them (null: the networks see the whole cloud).
    network_min_height: float | None = None
    # QD / GPD: the networks' arithmetic: "auto" (default) chosen from this CPU's flags
    # (bfloat16 with AMX or AVX512-BF16, fp32 without bf16 hardware:
    # stack.detection.networks.choose_precision), "fp32" or "bf16". The scores of
    # the two differ in their last bits, so a round's attempts can differ between CPUs; "fp32"
    # gives the same grasps on every CPU that runs fp32 alike.
    precision: str = "auto"
    # QD (not GPD): each chosen hand backed off this far along its approach from the pushed
    # pose, metres (QDParams.standoff; 0: the pushed pose). 1 mm, the default, was chosen on
    # validation rounds and objects (docs/RESULTS.md, "QD's hands centred on their points, and a
    # 1 mm standoff"); 3 mm is more precise in physics trials and cost the loop's clutter rounds
    # 10 points ("The 3 mm standoff again").
    standoff: float = 0.001
    # QD: each hand moved along its closing axis onto the middle of its closing-region points
    # where the whole hand stays free (QDParams.center; false: the hand on its sampled point).
    center: bool = True
    # QD (not GPD): how much a hand's score falls when little of what it closes on faces its
    # fingers in the cloud (QDParams.contact_weight; 0: GC's score as it is), below which share
    # of its closing-region points (contact_fraction) and within which angle of the closing
    # axis, deg (contact_angle).
    contact_weight: float = QDParams.contact_weight
    contact_fraction: float = QDParams.contact_fraction
    contact_angle: float = QDParams.contact_angle
    # QD (not GPD): how much a hand's score falls when its fully open fingers come within
    # pad_clearance (m) of the cloud (QDParams.pad_weight; 0: off).
    pad_clearance: float = QDParams.pad_clearance
    pad_weight: float = QDParams.pad_weight
    # Oracle: grasps kept per object, and the cone about straight down for approaches (deg).
    max_grasps_per_object: int = 20
    approach_cone_deg: float = 60.0
    # Oracle: friction coefficient of its antipodal test. The simulation combines the pads'
    # 1.0 with the objects' 0.8 into 0.89, so 0.7 (cone 35 deg) keeps a margin.
    friction_coefficient: float = 0.7


@dc.dataclass
class Scenario:
    """A whole clutter-clearing scenario. Randomness comes only from ``random_seed``."""

    # Seed of the round: objects, their drop, the detector's sampling.
    random_seed: int = 0
    # The protocol's name in the results ("dense_clutter", "pile"); the rules themselves are
    # the fields below (objects.count, planner.max_consecutive_failures, ...).
    protocol: str = "dense_clutter"
    # Simulated seconds allowed per round before it is stopped (a safety net).
    max_sim_time: float = 240.0
    plant_config: MultibodyPlantConfig = dc.field(default_factory=_default_plant_config)
    scene_graph_config: SceneGraphConfig = dc.field(default_factory=SceneGraphConfig)
    simulator_config: SimulatorConfig = dc.field(
        default_factory=lambda: SimulatorConfig(target_realtime_rate=0.0, publish_every_time_step=False))
    scene: SceneConfig = dc.field(default_factory=SceneConfig)
    objects: ObjectsConfig = dc.field(default_factory=ObjectsConfig)
    clutter: ClutterConfig = dc.field(default_factory=ClutterConfig)
    arm: ArmConfig = dc.field(default_factory=ArmConfig)
    gripper: GripperConfig = dc.field(default_factory=GripperConfig)
    camera: CameraConfig = dc.field(default_factory=CameraConfig)
    planner: PlannerConfig = dc.field(default_factory=PlannerConfig)
    detector: DetectorConfig = dc.field(default_factory=DetectorConfig)
    # The grasp selection hierarchy's parameters, stage by stage (centre, push, cluster,
    # collision check, groups); documented in stack/selection/hierarchy.py.
    selection: HierarchyConfig = dc.field(default_factory=HierarchyConfig)
    # Add a fixed colour camera looking at the table (port overview.color_image) for pictures.
    overview_camera: bool = False
    # Rerun logging period for body and link poses, seconds (0: no pose stream).
    log_period: float = 0.1


class ScenarioError(ValueError):
    """A scenario file or override that cannot be loaded; the message says what to fix."""


# Scenario keys that became model files, and where their numbers are now.
_MOVED_TO_MODELS = {
    ("table",): "the table is a model file now: its size, thickness and friction are in "
                "models/scene/table.sdf, its pose (and the pedestal's and the floor's, the old "
                "table.height) in models/scene/table_scene.dmd.yaml; edit those, or write your "
                "own and name the directives with scene.directives",
    ("clutter", "box_inner_size"): "the clutter box is a model file now: its walls are in "
                                   "models/scene/clutter_box.sdf; edit it, or write your own "
                                   "and name it with clutter.box_model",
}


def _check_moved_keys(tree, where: str) -> None:
    """Raises ScenarioError when a yaml mapping uses a key that moved into a model file."""
    for path, advice in _MOVED_TO_MODELS.items():
        node = tree
        for key in path:
            if not isinstance(node, dict) or key not in node:
                break
            node = node[key]
        else:
            base = ".".join(path)
            keys = ", ".join(f"{base}.{k}" for k in node) if isinstance(node, dict) and node else base
            raise ScenarioError(f"{where}: scenario key {keys}: {advice}")


def load_scenario(*, filename: str | Path | None = None, scenario_name: str | None = None,
                  scenario_text: str = "{}") -> Scenario:
    """Loads a scenario.

    Args:
      filename: a yaml file holding a mapping from scenario names to scenarios (default:
        ``scenarios/clutter.yaml``).
      scenario_name: which scenario of the file (default: "default", or the only one).
      scenario_text: yaml overrides applied on top, e.g. ``"{random_seed: 3}"``.

    Raises:
      ScenarioError: missing file or name, or an unknown key (the message names it).
    """
    filename = Path(filename) if filename is not None else DEFAULT_SCENARIO_FILE
    if not filename.is_file():
        raise ScenarioError(f"scenario file not found: {filename}")
    with open(filename) as f:
        tree = yaml.safe_load(f) or {}
    names = list(tree.keys())
    if scenario_name is None:
        scenario_name = "default" if "default" in names or len(names) != 1 else names[0]
    if scenario_name not in names:
        raise ScenarioError(f"scenario {scenario_name!r} is not in {filename}; it has {names}")
    _check_moved_keys(tree[scenario_name], f"{filename} [{scenario_name}]")
    try:
        _check_moved_keys(yaml.safe_load(scenario_text), f"scenario override {scenario_text!r}")
    except yaml.YAMLError:
        pass  # Drake's typed load below reports it
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(filename), child_name=scenario_name,
                                   defaults=Scenario())
    except RuntimeError as e:
        raise ScenarioError(f"{filename} [{scenario_name}]: {e}. Check the spelling against "
                            f"systems/scenario.py, where every field is documented.") from None
    try:
        scenario = yaml_load_typed(schema=Scenario, data=scenario_text, defaults=scenario)
    except RuntimeError as e:
        raise ScenarioError(f"scenario override {scenario_text!r}: {e}") from None
    validate_scenario(scenario)
    return scenario


def validate_scenario(s: Scenario) -> None:
    """Checks values that yaml types cannot; raises ScenarioError naming the field."""
    def need(cond, field, msg):
        if not cond:
            raise ScenarioError(f"scenario field {field}: {msg}")

    need(s.objects.count >= 1, "objects.count", f"must be >= 1, got {s.objects.count}")
    need(s.objects.hydroelastic in ("rigid", "compliant", "none"), "objects.hydroelastic",
         f"must be rigid, compliant or none, got {s.objects.hydroelastic!r}")
    need(s.objects.freeze in ("none", "fallen", "resting"), "objects.freeze",
         f"must be none, fallen or resting, got {s.objects.freeze!r}")
    need(s.objects.contact_vertices >= 4, "objects.contact_vertices",
         f"must be >= 4 (a tetrahedron), got {s.objects.contact_vertices}")
    need(len(s.arm.kp) == 6 and len(s.arm.kd) == 6 and len(s.arm.q_home) == 6, "arm",
         "kp, kd and q_home need 6 values each")
    need(0 < s.arm.speed_fraction <= 1 and 0 < s.arm.approach_speed_fraction <= 1, "arm",
         "speed fractions must be in (0, 1]")
    need(20.0 <= s.gripper.force_limit <= 235.0, "gripper.force_limit",
         f"the 2F-85 grips with 20-235 N, got {s.gripper.force_limit}")
    need(s.plant_config.time_step > 0, "plant_config.time_step", "must be > 0 (a discrete plant)")
    need(s.plant_config.discrete_contact_approximation == "sap",
         "plant_config.discrete_contact_approximation",
         "must be 'sap': the PD-controlled actuators of the arm and gripper need it")
    need(len(s.planner.view_position) == 3 and len(s.planner.drop_position) == 3, "planner",
         "view_position and drop_position need 3 values")
    need(s.planner.max_empty_observations >= 1, "planner.max_empty_observations",
         f"must be >= 1, got {s.planner.max_empty_observations}")
    h = s.selection
    need(h.cluster_min_inliers >= 1, "selection.cluster_min_inliers", "must be >= 1")
    need(h.cluster_distance >= 0 and 0 <= h.cluster_angle_deg <= 180, "selection",
         "cluster_distance must be >= 0 and cluster_angle_deg in [0, 180]")
    need(h.push_step > 0, "selection.push_step", f"must be > 0, got {h.push_step}")
    for name in ("push_threshold", "push_max"):
        v = getattr(h, name)
        need(v is None or v >= 0, f"selection.{name}", f"must be >= 0 or null, got {v}")
    need(h.width_margin >= 0 and h.table_clearance >= 0, "selection",
         "width_margin and table_clearance must be >= 0")
    need(h.lift_max >= 0, "selection.lift_max", f"must be >= 0 (0: off), got {h.lift_max}")
    need(h.lift_order in LIFT_ORDERS, "selection.lift_order",
         f"must be one of {', '.join(LIFT_ORDERS)}, got {h.lift_order!r}")
    need(h.retry_distance >= 0 and 0 <= h.retry_angle_deg <= 180, "selection",
         "retry_distance must be >= 0 (0: off) and retry_angle_deg in [0, 180]")
    need(s.camera.depth_noise >= 0, "camera.depth_noise", f"must be >= 0, got {s.camera.depth_noise}")
    need(s.camera.noise_model in NAMED_NOISE, "camera.noise_model",
         f"unknown model {s.camera.noise_model!r}; available: {', '.join(NAMED_NOISE)}")
    need(s.detector.name in DETECTORS, "detector.name",
         f"unknown detector {s.detector.name!r}; available: {', '.join(DETECTORS)}")
    need(0.0 <= s.detector.standoff <= MAX_STANDOFF, "detector.standoff",
         f"must be in [0, {MAX_STANDOFF}] m, got {s.detector.standoff}")
    need(0.0 <= s.detector.contact_weight <= 1.0, "detector.contact_weight",
         f"must be in [0, 1] (0: off), got {s.detector.contact_weight}")
    need(s.detector.contact_fraction > 0.0, "detector.contact_fraction",
         f"must be > 0, got {s.detector.contact_fraction}")
    need(0.0 < s.detector.contact_angle < 90.0, "detector.contact_angle",
         f"must be in (0, 90) deg, got {s.detector.contact_angle}")
    need(0.0 <= s.detector.pad_weight <= 1.0, "detector.pad_weight",
         f"must be in [0, 1] (0: off), got {s.detector.pad_weight}")
    need(0.0 <= s.detector.pad_clearance <= MAX_PAD_CLEARANCE, "detector.pad_clearance",
         f"must be in [0, {MAX_PAD_CLEARANCE}] m, got {s.detector.pad_clearance}")
    need(s.detector.precision in PRECISIONS, "detector.precision",
         f"must be one of {', '.join(PRECISIONS)}, got {s.detector.precision!r}")
    _validate_scene(s)


def _validate_scene(s: Scenario) -> None:
    """The scene's model files exist, and the directives give a table top in the plane z = 0."""
    for field, url in (("scene.directives", s.scene.directives), ("clutter.box_model", s.clutter.box_model)):
        try:
            path = resolve_url(url)
        except RuntimeError as e:
            raise ScenarioError(f"scenario field {field}: {e}") from None
        if not path.is_file():
            raise ScenarioError(f"scenario field {field}: {url} is {path}, which is not a file")
    try:
        top = table_top(s)
    except (RuntimeError, ValueError) as e:
        raise ScenarioError(f"scenario field scene.directives ({s.scene.directives}): {e}") from None
    if top.z != 0.0:
        raise ScenarioError(f"scenario field scene.directives: the table top must be the plane z = 0 "
                            f"of W (W's origin is on it); {s.scene.directives} puts it at z = {top.z}")


def scenario_to_text(scenario: Scenario) -> str:
    """The scenario as its typed yaml (every field; what a worker process gets)."""
    return yaml_dump_typed(scenario)


def scenario_from_text(text: str) -> Scenario:
    """The scenario of :func:`scenario_to_text`'s yaml."""
    return yaml_load_typed(schema=Scenario, data=text)


def scenario_sha256(scenario: Scenario) -> str:
    """A fingerprint of every scenario setting (its typed yaml dump)."""
    return hashlib.sha256(scenario_to_text(scenario).encode()).hexdigest()


def add_scenario_args(parser, *, default_name: str | None = None) -> None:
    """``--scenario``, ``--scenario-name``, ``--scenario-text``, ``--detector`` and
    ``--object-set``: how a command chooses and overrides its scenario (:func:`scenario_from_args`)."""
    parser.add_argument("--scenario", help="scenario yaml file (default: scenarios/clutter.yaml)")
    parser.add_argument("--scenario-name", default=default_name,
                        help=f"which scenario of the file (default: '{default_name or 'default'}')")
    parser.add_argument("--scenario-text", default="{}",
                        help="yaml overrides, e.g. '{planner: {lift_height: 0.25}}'")
    parser.add_argument("--detector", help="grasp detector: qd (the scenario default, shipped weights), "
                                           "qd-rot, qd-gc, gpd, oracle, or a peer (contact-graspnet, gpg, "
                                           "gpg-gc: installed with QD_PEERS=1 ./venv-run)")
    parser.add_argument("--object-set", help="a named object set or a directory of meshes")


def scenario_from_args(args, **fields) -> Scenario:
    """The scenario that :func:`add_scenario_args`' options name, with ``--detector`` and
    ``--object-set`` applied and ``fields`` (``"objects.count": 1``...) set, validated.

    Raises:
      ScenarioError: a missing file or name, an unknown key, a bad value (the message names it).
    """
    scenario = load_scenario(filename=args.scenario, scenario_name=args.scenario_name,
                             scenario_text=args.scenario_text)
    if args.detector:
        scenario.detector.name = args.detector
    if args.object_set:
        scenario.objects.object_set = args.object_set
    for path, value in fields.items():
        if value is None:
            continue
        block, _, name = path.rpartition(".")
        setattr(getattr(scenario, block) if block else scenario, name, value)
    validate_scenario(scenario)
    return scenario
