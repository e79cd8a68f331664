"""The tables of a scenario file: one frozen dataclass per TOML table, and ``Scenario``, the tree.

Every key, its type, default, doc and range is declared once here (``schema.setting``; the
``[controller]`` table is ``laws.ControllerSpec``); ``docs/scenarios.md`` documents them
(``key_table``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from epivs_mj.config.laws import ControllerSpec
from epivs_mj.config.schema import AUTO, MAX_DISTANCE_M, MAX_DURATION_S, MAX_LATENCY_S, MAX_START_M
from epivs_mj.config.schema import setting as _f
from epivs_mj.geometry import Camera, Pose

#: Longest taught path (m): a teach drives it, so its time stays bounded.
MAX_ROUTE_M = 500.0

#: The worlds ``scene`` names (``world.physics.scene_path``); a path to an MJCF room (.xml) is a
#: user's own (``world.room``).
SCENES = ("lab", "route", "gallery")
#: The worlds whose boards carry the project's colour codes (``world.layouts``).
CODED_SCENES = ("lab", "route")
#: The generic detectors of ``vision.features`` (``vision.keypoints``).
GENERIC_FEATURES = ("orb", "akaze", "sift")


def is_room_file(scene: str) -> bool:
    """Whether ``scene`` names a user's MJCF room rather than a shipped world."""
    return scene.lower().endswith(".xml")


@dataclass(frozen=True)
class StartSpec:
    """Initial pose C1 in the target frame of eq. (2)."""

    x: float = _f(-1.0, "lateral position x1 (m)", ge=-MAX_START_M, le=MAX_START_M)
    z: float = _f(-3.0, "forward position z1 (m); the start must be behind the target, by at "
                  "least 0.1 m", ge=-MAX_START_M, le=-0.1)
    phi_deg: float = _f(0.0, "heading phi1 (deg), any heading; a start whose view shares too few "
                        "features with the target's turns on the spot to find it first "
                        "(controller.search)", gt=-180.0, le=180.0)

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
    # A real camera (world.real_camera): every effect is off by default (an ideal pinhole).
    distortion: tuple = _f((0.0, 0.0, 0.0, 0.0, 0.0), "lens distortion [k1, k2, p1, p2, k3] of "
                           "the true camera, OpenCV's model and order (rendered frames: a wider "
                           "pinhole render remapped; a webcam has k1 about -0.25)", length=5,
                           ge=-2.0, le=2.0)
    exposure_s: float = _f(0.0, "exposure time (s): the frame integrates the camera's motion over "
                           "it (motion blur; 0 = an instant)", ge=0.0, le=0.5)
    readout_s: float = _f(0.0, "rolling-shutter readout time (s): row r is exposed r / height * "
                          "readout later than row 0 (0 = a global shutter)", ge=0.0, le=0.5)
    auto_exposure: bool = _f(False, "the camera's gain follows the scene's brightness toward a mean "
                             "grey of 118 (of 255) with a first-order settling time "
                             "auto_exposure_s; false: a fixed gain of 1")
    auto_exposure_s: float = _f(0.5, "settling time (time constant) of the auto exposure (s)",
                                gt=0.0, le=60.0)
    full_well_e: float = _f(0.0, "full-well capacity (electrons at 255): shot noise on the pixels, "
                            "Poisson in the electrons (0 = no pixel noise)", ge=0.0, le=1e7)
    read_noise_e: float = _f(0.0, "read noise (electrons, Gaussian) on the pixels; needs "
                             "full_well_e", ge=0.0, le=1e5)

    @property
    def camera(self) -> Camera:
        return Camera(self.width, self.height, self.focal_mm, self.pixel_um,
                      (float(self.principal_px[0]), float(self.principal_px[1])))


@dataclass(frozen=True)
class LightSpec:
    """The scene's light over the run (rendered frames): a fixed change, a drift, a flicker."""

    scale: float = _f(1.0, "intensity of every light of the scene (headlight, sun) as a factor of "
                      "the model's", gt=0.0, le=10.0)
    dir_deg: float = _f(0.0, "the directional lights turned about the vertical by this (deg)",
                        ge=-180.0, le=180.0)
    drift_per_s: float = _f(0.0, "the intensity drifts by this fraction of it per second over the "
                            "run (linear, at least 0)", ge=-1.0, le=1.0)
    flicker_hz: float = _f(0.0, "the intensity flickers at this frequency (Hz; mains lighting: 100)",
                           ge=0.0, le=1000.0)
    flicker_amp: float = _f(0.0, "... by this fraction of it (a sine; 0 = no flicker)", ge=0.0,
                            le=1.0)


@dataclass(frozen=True)
class TargetSpec:
    """How the target image I3 was taken (rendered sensing): under another light than the run's."""

    light_scale: float = _f(1.0, "intensity of the light I3 is rendered under, as a factor of the "
                            "run's light.scale", gt=0.0, le=10.0)
    light_dir_deg: float = _f(0.0, "the directional lights of I3 turned about the vertical by this "
                              "(deg) from the run's light.dir_deg", ge=-180.0, le=180.0)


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

    features: str = _f("auto", "what the images are matched by: coded (the corners of the "
                       "project's colour-coded squares, identified by their code), orb, akaze or "
                       "sift (OpenCV's generic detectors, which ignore the codes: described on I1 "
                       "and I3, matched by descriptor, tracked by Lucas-Kanade; "
                       "epivs_mj.vision.generic) or auto (coded where the scene has coded boards, "
                       "lab and route; sift otherwise, the one that measured best)",
                       choices=("auto", "coded", *GENERIC_FEATURES))
    descriptors: str = _f("auto", "what generic features (orb, akaze, sift) are described on: grey "
                          "(the luma, as OpenCV's detectors are made), opponent (the luma and two "
                          "opponent colour channels, R - G and R + G - 2B, one descriptor each, "
                          "joined: van de Sande et al., TPAMI 2010; about 2.4 times the vision cost "
                          "of grey in the lab) or auto (opponent in a scene of coded boards, lab and "
                          "route, whose squares differ by colour where their grey pattern repeats: "
                          "there 14 of 14 lab starts within the goal on SIFT, against 11 on grey; "
                          "grey otherwise, the gallery and a user's room). They are detected on the "
                          "luma either way", choices=("auto", "grey", "opponent"))
    estimator: str = _f("auto", "epipole estimator: magsac (MAGSAC++), ransac or lmeds (robust, "
                        "the inliers refitted by the 8-point algorithm and refined to the least "
                        "Sampson error), 8point (the paper's plain algorithm on every "
                        "correspondence), planar (the 2-parameter essential matrix of a level camera "
                        "moving in the plane, epivs_mj.vision.planar, with the controller's alpha) or auto "
                        "(planar on a [route] and on generic features, whose I1-I3 matches gather on a "
                        "few planes where a general F puts the epipoles off: 14 of 14 lab starts "
                        "converged on SIFT, against 13 on magsac; magsac on the coded corners; "
                        "points sensing: planar on a [route], the paper's 8point otherwise)",
                        choices=("auto", "magsac", "ransac", "lmeds", "8point", "planar"))
    undistort: str = _f("none", "none (the paper's uncalibrated camera: the corners go to F as "
                        "they are seen) or believed (the corners are undistorted with "
                        "controller.distortion and the believed focal length, the principal point "
                        "at the centre)", choices=("none", "believed"))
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
    scene: str = _f("lab", "the MuJoCo world: lab (models/p3dx/scene.xml, the target at the origin), "
                    "route (models/p3dx/scene_route.xml, a room for taught routes), gallery "
                    "(models/p3dx/scene_gallery.xml, textured walls and boards without codes) or "
                    "the path of a user's MJCF room without a robot (.xml, relative to the "
                    "scenario file; the robot is attached at the origin, docs/scenarios.md)")
    start: StartSpec = field(default_factory=StartSpec)
    camera: CameraSpec = field(default_factory=CameraSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    sim: SimSpec = field(default_factory=SimSpec)
    points: PointsSpec = field(default_factory=PointsSpec)
    vision: VisionSpec = field(default_factory=VisionSpec)
    faults: FaultsSpec = field(default_factory=FaultsSpec)
    goal: GoalSpec = field(default_factory=GoalSpec)
    limits: LimitsSpec = field(default_factory=LimitsSpec)
    light: LightSpec = field(default_factory=LightSpec)
    target: TargetSpec = field(default_factory=TargetSpec)
    route: RouteSpec = field(default_factory=RouteSpec)
