"""Scenario files: TOML, validated against a typed schema; unknown keys are errors.

A scenario is a tree of frozen dataclasses (``Scenario``); every key, its type, default and range is
declared once here, and ``docs/scenarios.md`` documents them. Every problem raises
``ScenarioError`` with a one-line message naming the file, the dotted key and the problem.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import tomli_w

from epivs_mj.config.gains import PROFILE_DEFAULTS, Gains
from epivs_mj.config.schema import (
    AUTO,
    MAX_DISTANCE_M,
    MAX_DURATION_S,
    MAX_LATENCY_S,
    MAX_START_M,
    ScenarioError,
    shown,
)
from epivs_mj.config.schema import setting as _f
from epivs_mj.geometry import Camera, Pose


@dataclass(frozen=True)
class StartSpec:
    """Initial pose C1 in the target frame of eq. (2)."""

    x: float = _f(-1.0, "lateral position x1 (m)", ge=-MAX_START_M, le=MAX_START_M)
    z: float = _f(-3.0, "forward position z1 (m); the start must be behind the target, by at "
                  "least 0.1 m", ge=-MAX_START_M, le=-0.1)
    phi_deg: float = _f(0.0, "heading phi1 (deg)", gt=-90.0, lt=90.0)

    @property
    def pose(self) -> Pose:
        return Pose(self.x, self.z, math.radians(self.phi_deg))


@dataclass(frozen=True)
class CameraSpec:
    """The true camera: what renders or projects, and when."""

    width: int = _f(640, "image width (px)", ge=16, le=4096)
    height: int = _f(480, "image height (px)", ge=16, le=4096)
    focal_mm: float = _f(6.0, "true focal length f (mm)", ge=0.1, le=1000.0)
    pixel_um: float = _f(10.0, "pixel size (um); alpha_x = f / pixel size", ge=0.1, le=100.0)
    principal_px: tuple = _f((0.0, 0.0), "offset of the true principal point from the image centre "
                             "(px); it stays inside the image", length=2, ge=-2048.0, le=2048.0)
    noise_px: float = _f(0.0, "std of Gaussian noise on every image point (px)", ge=0.0, le=20.0)
    rate_hz: float = _f(10.0, "control (and frame) rate (Hz); at most 1 / sim.timestep_s", ge=0.1,
                        le=1000.0)
    latency_s: float = _f(0.0, "a command acts this long after the image it came from (s)", ge=0.0,
                          le=MAX_LATENCY_S)

    @property
    def camera(self) -> Camera:
        return Camera(self.width, self.height, self.focal_mm, self.pixel_um,
                      (float(self.principal_px[0]), float(self.principal_px[1])))


# --- the baseline laws' gains (``controller.law``; one sub-table of [controller] each) ---------


#: Longest taught path (m): a teach drives it, so its time stays bounded.
MAX_ROUTE_M = 500.0

#: The worlds ``scene`` picks from (``world.scene_path``).
SCENES = ("lab", "route")

#: The laws ``controller.law`` picks from (``epivs_mj.laws``, one module each).
LAWS = ("becerra2011", "becerra2008", "mariottini2007", "pbvs")


@dataclass(frozen=True)
class Becerra2008Spec:
    """The two-view SMC of ref. [20] (``laws.becerra2008``): eqs. (12)-(18) with the [controller]
    gains, then zero references past T_s; no depth step."""

    stop_px: float = _f(0.5, "stop once t >= T_s and |e23|, |e32| are both below this (px): aligned; "
                        "the depth error left is the result", gt=0.0)
    settle_s: float = _f(2.0, "... or this long after T_s at the latest (near the target the epipoles "
                         "are 0/0 and the sign() law chatters around them; 0 = stop at T_s, the "
                         "termination of sec. 3.1.3)", ge=0.0)


@dataclass(frozen=True)
class Mariottini2007Spec:
    """Ref. [7] (``laws.mariottini2007``): rotation, epipole zeroing by input-output linearization,
    feature-based depth step without rotation. Uses [controller] focal_mm, pixel_um, d23_m, v_max,
    w_max_deg."""

    rho: float = _f(16.0, "step 1 rotates until e23 = rho e32 (same sign: step 2 then backs away "
                    "while it corrects the lateral error, as ref. [7] does)", gt=1.0)
    k_rot: float = _f(2.0, "step 1 rotation gain (1/s): w = -k_rot (atan(e23/a) - atan(rho e32/a))",
                      gt=0.0)
    rot_tol_deg: float = _f(0.05, "step 1 ends when that angle error is below this (deg)", gt=0.0)
    k_e: float = _f(0.5, "step 2: both epipoles track references e(t2) exp(-k_e (t - t2)) through "
                    "the inverse of the epipole Jacobian (10) (1/s)", gt=0.0)
    k_track: float = _f(2.0, "step 2 feedback gain on the reference errors (1/s)", gt=0.0)
    align_px: float = _f(0.05, "step 2 ends when |e23| and |e32| are both below this (px)", gt=0.0)
    k_t: float = _f(5.0, "step 3 translation gain (m/s): v = -k_t s23, s23 the I2-I3 scale error "
                    "(measures.scale_error); w = 0", gt=0.0)
    stop_scale: float = _f(0.0003, "step 3 ends when |s23| falls below this", gt=0.0)


@dataclass(frozen=True)
class PbvsSpec:
    """Position-based baseline (``laws.pbvs``): the measured pose into the polar-coordinate posture
    regulator of Aicardi, Casalino, Bicchi and Balestrino (1995). Uses [controller] focal_mm,
    pixel_um (the PnP camera), v_max, w_max_deg."""

    gamma: float = _f(1.0, "gain of the distance: v = gamma e cos(alpha) (1/s); the paper asks only "
                      "gamma, k, h > 0 (gamma = 3, k = 6 overshot the target and lost the patterns "
                      "at 10 Hz with 0.1 s latency in scenarios/rendered/lab_direct.toml)", gt=0.0)
    k: float = _f(2.0, "gain of the heading-to-goal angle alpha in w (1/s)", gt=0.0)
    h: float = _f(1.0, "weight of the goal-heading angle theta in w", gt=0.0)
    stop_m: float = _f(0.005, "stop when the measured distance to the target is below this (m) ...",
                       gt=0.0)
    stop_deg: float = _f(0.2, "... and the measured heading is within this (deg)", gt=0.0)


@dataclass(frozen=True)
class ControllerSpec(Gains):
    """``[controller]``: the paper's law's settings, declared once in ``controller.Gains``, and which
    law runs (``controller.law``) with the baseline laws' own gains in sub-tables."""

    law: str = _f("becerra2011", "the control law: becerra2011 (this paper), becerra2008 (two-view "
                  "SMC, ref. [20]), mariottini2007 (ref. [7]) or pbvs (position-based)", choices=LAWS)
    becerra2008: Becerra2008Spec = field(default_factory=Becerra2008Spec)
    mariottini2007: Mariottini2007Spec = field(default_factory=Mariottini2007Spec)
    pbvs: PbvsSpec = field(default_factory=PbvsSpec)


#: Keys that were replaced: the one line a file that still uses them gets.
REPLACED = {
    "controller.step2_early_frac": "controller.step2_entry = \"parallax\" (step 2 once I2-I3 has no "
                                   "parallax; a pair without epipoles counts from T_s/2 on)",
    "controller.step2_no_parallax": "controller.step2_entry = \"parallax\"",
}


@dataclass(frozen=True)
class SimSpec:
    """Simulation clock."""

    timestep_s: float = _f(0.002, "plant timestep (s); control period and latency are whole "
                           "multiples of it", ge=1e-4, le=0.1)


@dataclass(frozen=True)
class PointsSpec:
    """The 3D points of ``sensing = "points"``."""

    cloud: str = _f("auto", "point cloud: paper (two large planes), patterns (the MuJoCo scene's "
                    "corners) or auto (patterns on the mujoco plant, paper otherwise)",
                    choices=("auto", "paper", "patterns"))


@dataclass(frozen=True)
class VisionSpec:
    """The image pipeline of ``sensing = "rendered"`` (corners, Lucas-Kanade, F, epipoles)."""

    estimator: str = _f("auto", "epipole estimator: magsac (MAGSAC++), ransac or lmeds (robust, "
                        "the inliers refitted by the 8-point algorithm and refined to the least "
                        "Sampson error), 8point (the paper's plain algorithm on every "
                        "correspondence), planar (the 2-parameter essential matrix of a level camera "
                        "moving in the plane, epivs_mj.vision.planar, with the controller's alpha) or auto "
                        "(planar on a [route], magsac otherwise; points sensing: planar on a "
                        "[route], the paper's 8point otherwise)",
                        choices=("auto", "magsac", "ransac", "lmeds", "8point", "planar"))
    ransac_px: float = _f(1.0, "inlier threshold of magsac / ransac (px)", gt=0.0, le=100.0)
    min_corners: int = _f(30, "fewest correspondences a pair may have before it is invalid; the run "
                          "stops when the current image tracks fewer", ge=8, le=100_000)
    lk_window_px: int = _f(11, "Lucas-Kanade window size (px)", ge=5, le=101)
    lk_levels: int = _f(3, "Lucas-Kanade pyramid levels", ge=0, le=8)
    lk_iterations: int = _f(30, "forward Lucas-Kanade: most iterations per pyramid level (10 at "
                            "lk_eps_px = 0.05: a call is a third cheaper, but with lk_predict a lab "
                            "drive's tracking is no faster and the lab grid's e23, e32 are 3% "
                            "worse; the forward-backward check keeps 30)", ge=1, le=1000)
    lk_eps_px: float = _f(0.01, "forward Lucas-Kanade: a pyramid level ends at a step below this (px "
                          "at that level; each track is re-refined to its corner after it; the "
                          "forward-backward check keeps 0.01)", gt=0.0, le=10.0)
    lk_predict: bool = _f(True, "forward Lucas-Kanade starts each track at its position plus its "
                          "displacement into the last frame (a new track: the median one); false: "
                          "at its position (at 0.4 rad/s on the spot, 25 px a frame, that slips "
                          "about 8x as many tracks a square off)")
    redetect_every: int = _f(3, "frames between re-detections and re-identifications of the corners "
                             "(lost ones come back, slipped tracks go); the frames between are "
                             "tracked only, but one whose tracking drops more than 4 tracks or "
                             "keeps more than 20 unverified ones is re-detected at once (1: every "
                             "frame)", ge=1, le=100_000)
    fb_max_px: float = _f(0.5, "forward-backward tracking error above which a track is dropped "
                          "(px; checked on the tracks whose colour code does not verify at their "
                          "new position)", gt=0.0, le=1000.0)
    max_jump_px: float = _f(200.0, "an epipole that moves more than this in one period (far from the "
                            "target) is flagged implausible and held (px)", gt=0.0, le=1e6)
    no_parallax_px: float = _f(AUTO, "a pair whose corners a homography explains to within this RMS "
                               "(px) has no parallax (a planar scene, a turn on the spot, views too "
                               "close): no epipoles, and Reading.no_parallax23 for I2-I3; auto: "
                               "max(0.5, 2.5 camera.noise_px) (the floor was 0.25 px: a robot 2.3 cm "
                               "from a route key's position found 0.65 px and took the epipoles of "
                               "so short a baseline)", gt=0.0, le=100.0, auto=True)


def estimator_of(scn) -> str:
    """The epipole estimator a scenario's ``vision.estimator`` names, "auto" resolved."""
    est = scn.vision.estimator
    if est != "auto":
        return est
    return "planar" if scn.route.active else ("magsac" if scn.sensing == "rendered" else "8point")


@dataclass(frozen=True)
class FaultsSpec:
    """Fault injection; every draw comes from the run's seed."""

    drop_prob: float = _f(0.0, "probability that a frame is lost (no image that period; the last "
                          "command holds)", ge=0.0, le=1.0)
    latency_jitter_s: float = _f(0.0, "extra latency per command, uniform in [0, this] (s); commands "
                                 "never overtake each other", ge=0.0, le=MAX_LATENCY_S)
    wheel_friction_scale: float = _f(1.0, "friction of the driven wheels times this (wheel slip; "
                                     "mujoco plant)", ge=0.001, le=100.0)
    occlusion_box: tuple = _f((0.0, 0.0, 0.0, 0.0), "hidden image region [u0, v0, u1, v1] in "
                              "fractions of width and height (top-left origin); empty = none",
                              length=4, ge=0.0, le=1.0)
    occlusion_window_s: tuple = _f((0.0, 0.0), "time window [t0, t1] of the occlusion (s)", length=2,
                                   ge=0.0, le=MAX_DURATION_S)
    hidden_key: int = _f(-1, "route runs: the key (index) whose view is hidden, as by a box in front "
                         "of the camera (the key image is blanked, so it shares no corner with the "
                         "current view; -1 = none)", ge=-1)


@dataclass(frozen=True)
class RouteSpec:
    """``[route]``: repeat a taught route of key images (visual-memory navigation, ``epivs_mj.route.teach``).

    Empty (no waypoints, no keys_dir): an ordinary run to the target at the origin."""

    waypoints: tuple = _f((), "the taught path: [[x, z], ...] (m, the scene frame); the run teaches "
                          "it first (``epivs-mj teach``), then repeats it", pairs=True,
                          ge=-MAX_START_M, le=MAX_START_M)
    keys_dir: str = _f("", "a folder written by ``epivs-mj teach`` (keys.json and the key images) to "
                       "repeat instead of teaching; relative paths are from the working folder")
    key_spacing_m: float = _f(1.0, "teach: a key image every this much path (m); also the law's "
                              "belief of the distance to a key (d23_m, d12_m) with final = law",
                              ge=0.1, le=100.0)
    key_turn_deg: float = _f(20.0, "teach: and a key wherever the heading has turned this much since "
                             "the last key (deg)", gt=0.0, le=180.0)
    teach_speed_mps: float = _f(0.3, "teach: the speed the robot drives the path at (m/s)", gt=0.0,
                                le=1.2)
    segment_T_s: float = _f(4.0, "duration T of step 1 (eq. 18) on the way to a key (s; with "
                            "final = law the last key takes controller.T_s)", ge=0.1)
    axis_deg: float = _f(5.0, "a segment skips step 1 when the robot already lies within this of "
                         "the key's optical axis, |atan(e32 / alpha)| (deg; a heading offset is the "
                         "turn's)", ge=0.0, le=45.0)
    step1_min_m: float = _f(0.5, "a segment skips step 1 when the teach drove less than this to "
                            "its key (m; the keys of a turn on the spot)", ge=0.0, le=100.0)
    turn_deg: float = _f(10.0, "a segment first turns on the spot while the key's view is turned "
                         "more than this from the current one, |atan(shift23 / alpha)| (deg), "
                         "down to half of it", gt=0.0, le=90.0)
    k_heading: float = _f(1.0, "w = -k_heading atan(shift23 / alpha) (1/s): the robot turned toward "
                          "the key's view (shift23: the horizontal shift of the current image "
                          "against the key's with the scale removed, measures.zoom_shift)", gt=0.0,
                          le=100.0)
    steer: str = _f("epipole", "the approach's w: epipole, -k_heading atan(e23 / alpha) toward the "
                    "key's position while the key is far (zoom23 < -0.04), then toward its view "
                    "as image does; image, -k_heading atan(shift23 / alpha) toward the key's view "
                    "all along (a lateral offset stays)", choices=("epipole", "image"))
    approach_mps: float = _f(0.3, "the approach: the speed toward the key (m/s), slowing within "
                             "approach_scale of it", gt=0.0, le=1.2)
    approach_scale: float = _f(0.05, "the approach: v = approach_mps sat(-zoom23 / this) "
                               "(zoom23: how much larger the current image looks than the "
                               "key's, negative behind it, measures.zoom_shift)", gt=0.0, le=1.0)
    switch_scale: float = _f(0.03, "the robot moves on to the next key without stopping once "
                             "zoom23 > -this (about this fraction of the scene's depth before the "
                             "key, or past it) or the two views have no parallax", gt=0.0, le=1.0)
    stop_scale: float = _f(0.001, "the last key is reached once |zoom23| is below this ...",
                           gt=0.0, le=1.0)
    stop_deg: float = _f(0.2, "... and |atan(shift23 / alpha)| below this (deg), for "
                         "controller.stop_periods periods", gt=0.0, le=45.0)
    final: str = _f("approach", "the last key: approach (as every key, then the stop above) or law "
                    "(the paper's whole law, steps 1 and 2 with its stop, from the segment's first "
                    "image; it needs that image off the key's axis, e.g. after a turn)",
                    choices=("approach", "law"))
    start_offset_m: tuple = _f((0.0, 0.0), "the repeat starts at the taught start plus [dx, dz] (m, "
                               "the scene frame)", length=2, ge=-MAX_START_M, le=MAX_START_M)
    start_offset_deg: float = _f(0.0, "and with its heading turned by this (deg)", ge=-180.0,
                                 le=180.0)

    @property
    def active(self) -> bool:
        return bool(self.waypoints) or bool(self.keys_dir)


@dataclass(frozen=True)
class GoalSpec:
    """Tolerances for ``goal_reached`` in metrics.json (reporting only; the law stops on its own)."""

    position_m: float = _f(0.05, "final position error tolerance (m)", gt=0.0, le=MAX_DISTANCE_M)
    heading_deg: float = _f(1.0, "final heading error tolerance (deg)", gt=0.0, le=180.0)


@dataclass(frozen=True)
class LimitsSpec:
    """Run guards."""

    max_distance_m: float = _f(30.0, "stop with 'left_workspace' beyond this distance from the "
                               "target (m)", gt=0.0)
    diverge_ratio: float = _f(1.5, "stop with 'diverged' once the distance to the target exceeds "
                              "this times the start distance (0 = off; always off for a law "
                              "that backs away by design, mariottini2007)", ge=0.0)
    diverge_rise_m: float = _f(0.5, "stop with 'diverged' once the distance to the target has grown "
                               "this much above the least it has been (m; 0 = off)", ge=0.0)


@dataclass(frozen=True)
class Scenario:
    """A whole run: what the world is, what the robot believes, how long it runs."""

    name: str = _f("scenario", "a short name")
    description: str = _f("", "what the run shows")
    seed: int = _f(0, "seed of every random draw (noise, faults)", ge=0)
    duration_s: float = _f(20.0, "simulated time limit (s)", gt=0.0, le=MAX_DURATION_S)
    sensing: str = _f("exact", "exact (eqs 3-5), points (projected points + 8-point) or rendered",
                      choices=("exact", "points", "rendered"))
    plant: str = _f("kinematic", "kinematic (unicycle, eq. 2) or mujoco",
                    choices=("kinematic", "mujoco"))
    scene: str = _f("lab", "the MuJoCo world: lab (models/p3dx/scene.xml, the target at the origin) "
                    "or route (models/p3dx/scene_route.xml, a room for taught routes)",
                    choices=SCENES)
    start: StartSpec = field(default_factory=StartSpec)
    camera: CameraSpec = field(default_factory=CameraSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    sim: SimSpec = field(default_factory=SimSpec)
    points: PointsSpec = field(default_factory=PointsSpec)
    vision: VisionSpec = field(default_factory=VisionSpec)
    faults: FaultsSpec = field(default_factory=FaultsSpec)
    goal: GoalSpec = field(default_factory=GoalSpec)
    limits: LimitsSpec = field(default_factory=LimitsSpec)
    route: RouteSpec = field(default_factory=RouteSpec)


# --- loading ------------------------------------------------------------------------------------


def gains_of(scn: Scenario) -> Gains:
    """The law's settings of ``[controller]``, with every ``"auto"`` resolved for the scenario's
    control rate and latency (``Gains.resolved``)."""
    return scn.controller.resolved(scn.camera.rate_hz, scn.camera.latency_s)


def load(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override (``KEY=VALUE`` with dotted keys) and validate a scenario file."""
    path = Path(path)
    where = shown(path.name)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{shown(str(path))}: no such file") from None
    except OSError as exc:
        raise ScenarioError(f"{shown(str(path))}: cannot read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: TOML syntax error: {exc}") from None
    for item in overrides or []:
        apply_override(data, item, where)
    return from_dict(data, where)


def apply_override(data: dict, item: str, where: str = "--set") -> None:
    """Apply one ``dotted.key=value`` override in place; the value is parsed as TOML when it can be."""
    if "=" not in item:
        raise ScenarioError(f"--set {shown(item)}: expected KEY=VALUE")
    key, raw = item.split("=", 1)
    key = key.strip()
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"--set {shown(key)}: {shown(p)} is not a table")
    node[parts[-1]] = value


def from_dict(data: dict, where: str = "scenario") -> Scenario:
    """Validate a parsed TOML tree into a ``Scenario``."""
    if isinstance(data, dict) and "start" in data and isinstance(data.get("route"), dict) and (
            data["route"].get("waypoints") or data["route"].get("keys_dir")):
        raise ScenarioError(f"{where}: start: a route run starts at the route's start; move it with "
                            "route.start_offset_m and route.start_offset_deg")
    return _build(Scenario, data, where, "")


def _build(cls: type, data: Any, where: str, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: {prefix.rstrip('.')}: must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if issubclass(cls, Gains):  # the profile sets the defaults of the keys the file does not give
        profile = _check(data.get("profile", "robust"), "robust", fields["profile"].metadata, where,
                         prefix + "profile")
        data = {**PROFILE_DEFAULTS[profile], **data}
    kwargs = {}
    for key, value in data.items():
        dotted = prefix + key
        if dotted in REPLACED:
            raise ScenarioError(f"{where}: {dotted}: this key was replaced by {REPLACED[dotted]}")
        if key not in fields:
            near = difflib.get_close_matches(key, fields, n=1)
            hint = f" (did you mean '{prefix}{near[0]}'?)" if near else ""
            raise ScenarioError(f"{where}: {shown(dotted)}: unknown key{hint}")
        f = fields[key]
        sub = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            kwargs[key] = _build(type(sub), value, where, dotted + ".")
        else:
            default = f.default if f.default is not dataclasses.MISSING else sub
            kwargs[key] = _check(value, default, f.metadata, where, dotted)
    return cls(**kwargs)


def _type_name(v: Any, meta: dict | None = None) -> str:
    if (meta or {}).get("auto"):
        return 'number or "auto"'
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            tuple: "a list"}.get(type(v), type(v).__name__)


def _check(value: Any, default: Any, meta: dict, where: str, key: str) -> Any:
    def fail(problem: str) -> None:
        raise ScenarioError(f"{where}: {key}: {problem}")

    if meta.get("auto"):  # a number, or "auto": derived by the law's documented rule
        if value == AUTO:
            return value
        default = 0.0

    if isinstance(default, bool):
        if not isinstance(value, bool):
            fail(f"must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            fail(f"must be an integer, got {value!r}")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = 'a number or "auto"' if meta.get("auto") else "a number"
            fail(f"must be {kind}, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            fail(f"must be finite, got {value}")
    elif isinstance(default, str):
        if not isinstance(value, str):
            fail(f"must be a string, got {value!r}")
        choices = meta.get("choices")
        if choices and value not in choices:
            near = difflib.get_close_matches(value, choices, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            fail(f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}{hint}")
        return value
    elif isinstance(default, tuple) and meta.get("pairs"):
        if not isinstance(value, list) or not all(
                isinstance(p, list) and len(p) == 2 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in p) for p in value):
            fail(f"must be a list of [x, z] pairs of finite numbers, got {value!r}")
        for p in value:
            for v in p:
                problem = _out_of_bounds(v, meta)
                if problem:
                    fail(f"every coordinate {problem}, got {value!r}")
        return tuple((float(p[0]), float(p[1])) for p in value)
    elif isinstance(default, tuple):
        n = meta.get("length")
        if not isinstance(value, list) or (n is not None and len(value) != n):
            fail(f"must be a list of {n} numbers, got {value!r}")
        items = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(f"must be a list of {n} finite numbers, got {value!r}")
            items.append(float(v))
        for v in items:
            problem = _out_of_bounds(v, meta)
            if problem:
                fail(f"every item {problem}, got {value!r}")
        return tuple(items)
    problem = _out_of_bounds(value, meta)
    if problem:
        fail(f"{problem}, got {value}")
    return value


_BOUNDS = (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))


def _out_of_bounds(value: float, meta: dict) -> str:
    """'must be >= 0.1' for the first bound of ``meta`` that ``value`` breaks, else ''."""
    for op, word in _BOUNDS:
        if op in meta:
            b = meta[op]
            if not {"gt": value > b, "ge": value >= b, "lt": value < b, "le": value <= b}[op]:
                return f"must be {word} {b}"
    return ""


def _num(b: float) -> str:
    return str(int(b)) if float(b).is_integer() and abs(b) < 1e15 else f"{b:.6g}"


def bounds_text(meta: dict) -> str:
    """The range of a key for the docs: '[0.1, 1000]', '> 0', '>= 8' or ''."""
    lo = next(((op, meta[op]) for op in ("gt", "ge") if op in meta), None)
    hi = next(((op, meta[op]) for op in ("lt", "le") if op in meta), None)
    if lo and hi:
        return f"{'(' if lo[0] == 'gt' else '['}{_num(lo[1])}, {_num(hi[1])}{')' if hi[0] == 'lt' else ']'}"
    if lo or hi:
        op, b = lo or hi
        return f"{dict(_BOUNDS)[op]} {_num(b)}"
    return ""


def check_runnable(scn: Scenario, where: str = "scenario") -> None:
    """Cross-key checks that a single key cannot express (one-line ``ScenarioError``)."""
    s = scn.start
    if scn.faults.hidden_key >= 0 and not scn.route.active:
        raise ScenarioError(f"{where}: faults.hidden_key: only a route run has keys ([route])")
    if scn.route.active:
        _check_route(scn, where)
    elif math.hypot(s.x, s.z) < 1e-9:
        raise ScenarioError(f"{where}: start: the start is at the target; nothing to do")
    elif math.hypot(s.x, s.z) > scn.limits.max_distance_m:
        raise ScenarioError(f"{where}: start: {math.hypot(s.x, s.z):g} m from the target, beyond "
                            f"limits.max_distance_m = {scn.limits.max_distance_m:g}")
    if s.x == 0.0 and not scn.route.active:
        raise ScenarioError(
            f"{where}: start.x: a start on the target's optical axis (x = 0) leaves depth "
            "unobservable from the epipoles (e12 = e13 all the way); move it off the axis")
    if scn.sensing == "rendered" and scn.plant != "mujoco":
        raise ScenarioError(f"{where}: sensing: 'rendered' needs plant = 'mujoco'")
    cam = scn.camera
    if abs(cam.principal_px[0]) > cam.width / 2 or abs(cam.principal_px[1]) > cam.height / 2:
        raise ScenarioError(f"{where}: camera.principal_px: {list(cam.principal_px)} lies outside the "
                            f"{cam.width}x{cam.height} image (at most half its width and height off "
                            "the centre)")
    if scn.faults.wheel_friction_scale != 1.0 and scn.plant != "mujoco":
        raise ScenarioError(f"{where}: faults.wheel_friction_scale: wheel slip needs plant = 'mujoco'")
    dt = scn.sim.timestep_s
    for key, span in (("camera.rate_hz", 1.0 / scn.camera.rate_hz),
                      ("camera.latency_s", scn.camera.latency_s)):
        n = span / dt
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or (key == "camera.rate_hz" and round(n) < 1):
            raise ScenarioError(
                f"{where}: {key}: {span:g} s is not a whole number of sim.timestep_s ({dt:g} s)")


def _check_route(scn: Scenario, where: str) -> None:
    """A route run: a path to teach or keys to repeat (not both), and the paper's law."""
    r = scn.route
    if r.waypoints and r.keys_dir:
        raise ScenarioError(f"{where}: route: give route.waypoints (teach, then repeat) or "
                            "route.keys_dir (repeat taught keys), not both")
    if r.waypoints:
        if len(r.waypoints) < 2:
            raise ScenarioError(f"{where}: route.waypoints: a path needs at least 2 points")
        legs = [math.dist(a, b) for a, b in zip(r.waypoints, r.waypoints[1:], strict=False)]
        if min(legs) < 1e-6:
            raise ScenarioError(f"{where}: route.waypoints: two consecutive points coincide")
        if sum(legs) < r.key_spacing_m:
            raise ScenarioError(f"{where}: route.waypoints: the path ({sum(legs):.2f} m) is shorter "
                                f"than route.key_spacing_m = {r.key_spacing_m:g}")
        if sum(legs) > MAX_ROUTE_M:
            raise ScenarioError(f"{where}: route.waypoints: the path ({sum(legs):.6g} m) is longer "
                                f"than {MAX_ROUTE_M:g} m")
    if r.keys_dir:
        if not (Path(r.keys_dir) / "keys.json").is_file():
            raise ScenarioError(f"{where}: route.keys_dir: {shown(r.keys_dir)} holds no keys.json "
                                "(write one with `epivs-mj teach`)")
        from epivs_mj.config.keys import RouteError, load

        try:
            load(r.keys_dir, images=scn.sensing == "rendered")
        except RouteError as exc:
            raise ScenarioError(f"{where}: route.keys_dir: {exc}") from None
    if scn.faults.hidden_key >= 0 and scn.sensing != "rendered":
        raise ScenarioError(f"{where}: faults.hidden_key: hiding a key's view needs sensing = "
                            "'rendered' (the ideal sensings take no key image)")
    if scn.controller.law != "becerra2011":
        raise ScenarioError(f"{where}: route: a route runs the paper's law (controller.law = "
                            f"'becerra2011'), not {scn.controller.law!r}")


# --- writing ------------------------------------------------------------------------------------


def to_dict(scn: Scenario) -> dict:
    """The resolved scenario as a TOML-ready tree (tuples become lists)."""

    def conv(v: Any) -> Any:
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v

    tree = conv(dataclasses.asdict(scn))
    if scn.route.active:  # a route starts at the route's start: [start] does not apply
        del tree["start"]
    return tree


def dumps(scn: Scenario) -> str:
    """TOML text of the resolved scenario (loads back to the same ``Scenario``)."""
    return tomli_w.dumps(to_dict(scn))


def schema_rows() -> list[tuple[str, str, Any, str, str]]:
    """(dotted key, type, default, doc, range) for every key, for docs/scenarios.md."""
    rows = []

    def walk(cls: type, prefix: str) -> None:
        for f in dataclasses.fields(cls):
            sub = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
            if dataclasses.is_dataclass(sub):
                walk(type(sub), prefix + f.name + ".")
                continue
            default = f.default if f.default is not dataclasses.MISSING else sub
            rows.append((prefix + f.name, _type_name(default, f.metadata), default,
                         f.metadata.get("doc", ""), bounds_text(f.metadata)))

    walk(Scenario, "")
    return rows


def keys_markdown() -> str:
    """The table of every scenario key for docs/scenarios.md (``epivs-mj keys`` prints it)."""
    lines = ["| key | type | default | range | meaning |", "|---|---|---|---|---|"]
    for key, typ, default, doc, rng in schema_rows():
        if isinstance(default, str):
            default = f'"{default}"'
        elif isinstance(default, tuple):
            default = list(default)
            rng = f"each in {rng}" if rng else ""
        lines.append(f"| `{key}` | {typ} | `{default}` | {rng} | {doc.replace('|', '&#124;')} |")
    return "\n".join(lines) + "\n"
