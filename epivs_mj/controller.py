"""The sliding-mode control law of Becerra, López-Nicolás and Sagüés (T-RO 2011), eqs. (8)-(22).

Pure and stateful: ``reset`` with the epipoles of the initial image, then one call per control
period with the time and the measured epipoles. Knows nothing of MuJoCo or images.

Two steps:

1. Alignment (0 <= t < T): track the references (18) of e23 and e32 with the decoupling-based law
   (13)-(15) through the estimated inverse decoupling matrix (11), or with the bounded law (16)-(17)
   when |phi2 - psi2| < T_h.
2. Depth correction (t >= T): translational velocity from the integral sliding surface (19)-(21)
   on xi12 = e12 - e13; rotational velocity from the bounded law on e23, then on e22ar (the image
   I2ar stored at the end of step 1) once |e23| exceeds a threshold (22). The run stops when
   |e12 - e13| is small; with ``depth_cue = "zoom"`` (robust) the depth is then trimmed on the
   zoom of I2 against I3 (``zoom_depth``, ``scene_depth``) and the stop waits for it.

Signs (checked against finite differences of eqs. 3-5 in tests/test_controller.py): with the polar
form (6) a robot behind the target has a *negative* d23, and C1 behind C2 a negative d12. The
controller's beliefs ``d23_m``, ``d12_m`` are magnitudes; the law uses -d23_m and -d12_m. With the
signed d23 the first row of (11) changes sign, so b of (17) becomes +sin(phi2 - psi2).

Profiles (``Gains.profile``): ``printed`` is the law as the paper prints it (with the signed
distances); ``paper`` adds the two departures the paper's own simulations need (the escape of the
e23 reference off the singularity, the e21 heading of step 2); ``robust`` (the default) adds what
a MuJoCo robot at 5-50 Hz with latency and image noise needs, each a named setting: a singular band
and a boundary layer derived from the delay (``Gains.resolved``), the triangle distances (their
scale raised by the commanded path where the start is farther than believed), a
sliding surface held at s = 0 (no parking equilibrium of (21)), a stop that
scales with the geometry and the noise, an early step 2 when I2-I3 loses its parallax, a
decaying hold, and a depth trimmed on the zoom of I2 against I3 at the end of step 2.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import NamedTuple

from .schema import AUTO, MAX_DISTANCE_M, MAX_DURATION_S, MAX_GAIN, setting


class AlignedStartError(ValueError):
    """The start is on the target's optical axis (e31 ~ 0): depth is not observable."""


PROFILES = ("robust", "paper", "printed")
#: boundary_px = auto spans what e23 moves under the bounded rotation in this many delays.
BOUNDARY_DELAYS = 2.0


@dataclass(frozen=True)
class Gains:
    """The law's beliefs, gains and options: the one list of its settings (``[controller]`` keys).

    Units are the scenario's (mm, m, s, deg); the law reads the derived properties (``alpha_e``,
    ``T``, ``T_h``, ``w_max``, ...). The dataclass defaults are the ``robust`` profile; ``paper`` and
    ``printed`` change the defaults in ``PROFILE_DEFAULTS``. Settings that are ``"auto"`` are derived
    from the control period and latency by ``resolved`` (rules in its docstring).
    """

    profile: str = setting("robust", "which defaults the keys not given take: robust (this project's, "
                           "for any rate, latency and start), paper (the paper's simulation settings, "
                           "with the escape and the e21 heading) or printed (the law exactly as printed)",
                           choices=PROFILES)
    focal_mm: float = setting(6.0, "believed focal length f_e (mm)", ge=0.1, le=1000.0)
    pixel_um: float = setting(10.0, "believed pixel size (um)", ge=0.1, le=100.0)
    d23_m: float = setting(5.0, "|d23_e|, believed distance C2-C3 (m; with distances = triangle the "
                           "believed start distance |C1 C3|); the sign comes from the geometry",
                           ge=0.01, le=MAX_DISTANCE_M)
    d12_m: float = setting(5.0, "|d12_e|, believed distance C1-C2 (m)", ge=0.01, le=MAX_DISTANCE_M)
    T_s: float = setting(16.0, "duration T of the first step (s), eq. (18)", ge=0.1,
                          le=MAX_DURATION_S)
    threshold_rad: float = setting(AUTO, "T_h: bounded law (16) when |phi2 - psi2| < T_h (rad); auto: "
                                   "max(0.03, 0.4 tau), tau = period + latency", gt=0.0,
                                   lt=math.pi / 2, auto=True)
    kappa_c: float = setting(1.0, "switched gain of s_c in eq. (13) (px/s)", ge=0.0, le=MAX_GAIN)
    kappa_t: float = setting(1.0, "switched gain of s_t in eq. (13) (px/s)", ge=0.0, le=MAX_GAIN)
    lambda_c: float = setting(1.0, "pole-placement gain of s_c in eq. (14) (1/s)", ge=0.0,
                             le=MAX_GAIN)
    lambda_t: float = setting(1.0, "pole-placement gain of s_t in eq. (14) (1/s)", ge=0.0,
                             le=MAX_GAIN)
    k_v: float = setting(0.1, "translational gain of the bounded law (16) (m/s)", gt=0.0,
                        le=MAX_GAIN)
    k_w: float = setting(0.1, "rotational gain of the bounded laws (16) and (22) (rad/s)",
                        gt=0.0, le=MAX_GAIN)
    k0: float = setting(1.0, "integral weight of the sliding surface (20) (1/s)", ge=0.001,
                       le=MAX_GAIN)
    k1: float = setting(1.0, "switched gain of eq. (21) (px/s)", ge=0.0, le=MAX_GAIN)
    e23_switch_px: float = setting(20.0, "step 2: switch w from e23 to e22ar once |e23| exceeds this "
                                   "(px), eq. (22)", gt=0.0)
    e23_switch_periods: int = setting(3, "eq. (22)'s switch from e23 needs |e23| beyond e23_switch_px, "
                                      "or e23 unmeasurable, this many periods in a row (1 = the "
                                      "paper: one noisy or dropped frame latches it while the "
                                      "robot is still far from C3 and e23 would steer it there)",
                                      ge=1, le=1000)
    v_max: float = setting(1.2, "saturation of |v| (m/s)", ge=0.001, le=100.0)
    w_max_deg: float = setting(300.0, "saturation of |w| (deg/s)", ge=0.1, le=36000.0)
    rotate_first: bool = setting(True, "step 1: while e23 is on the side opposite to its reference "
                                 "(outside the singular band; Fig. 4b) the robot turns on the spot "
                                 "instead of backing away under (15) (false = the paper)")
    saturation: str = setting("wheels", "how (v, w) meet v_max, w_max: curvature (scaled together, the "
                              "path kept; the paper's simulations) or wheels (w first, v within what "
                              "the wheels have left, |v| / v_max + |w| / w_max <= 1: a large v near "
                              "the singularity of (11) no longer takes the rotation that leads out of "
                              "it; step 1's w is then decoupled for the v the wheels give)",
                              choices=("curvature", "wheels"))
    escape_band: float = setting(1.5, "start the e23 reference at least this many T_h off the "
                                 "singularity, on the side opposite to e32 (0 = the paper's (18) as "
                                 "printed)", ge=0.0, le=100.0)
    escape_ratio: float = setting(0.15, "start the e23 reference at least this fraction of |e32(0)| "
                                  "off the singularity (keeps depth for step 2: under (18) the depth "
                                  "shrinks as c(t)^(psi2 / (phi2 - psi2)), and a steep start that "
                                  "looks at the target reached C3 by T/2, where noisy I2-I3 "
                                  "epipoles could not finish its alignment; beyond about 0.3 the "
                                  "turn away from the target loses its corners; 0 = off, the paper)",
                                  ge=0.0, le=10.0)
    governor: bool = setting(True, "step 1 runs the references (18) on a clock that slows by the "
                             "factor the command was saturated by (at most to governor_min): "
                             "references a saturated robot cannot follow wait for it, and step 2 "
                             "starts when that clock reaches T_s (false = the paper: wall time)")
    governor_min: float = setting(0.25, "the slowest the governed clock runs (fraction of real time)",
                                  gt=0.0, le=1.0)
    distances: str = setting("triangle", "d23_e, d12_e in the law: constant (the paper) or triangle "
                             "(d23_m is the believed start distance |C1 C3|, scaled along the way by "
                             "the ratios of the triangle C1 C2 C3 that the epipoles give, law of sines)",
                             choices=("constant", "triangle"))
    anti_windup: bool = setting(True, "keep the integral surface (20) at s = 0 while v saturates")
    surface_hold: bool = setting(True, "keep the state on the sliding surface s = 0 of (20) in every "
                                 "period (the reduced dynamics xi12' = -k0 xi12): sign(s) cannot stick, "
                                 "so (21) has no equilibrium but xi12 = 0 (false = the paper)")
    boundary_px: float = setting(AUTO, "boundary layer of every sign() (px; 0 = the paper's pure "
                                 "sign); auto: 2 alpha_e k_w tau, what e23 moves under the bounded "
                                 "rotation during two delays tau = period + latency", ge=0.0,
                                 le=10000.0, auto=True)
    final_heading: str = setting("e21", "step 2 rotational feedback after e23: e22ar (the paper's I2ar, "
                                 "eq. 22) or e21 (e21 - e31 from the long-baseline I1-I2 pair)",
                                 choices=("e22ar", "e21"))
    stop_px: float = setting(AUTO, "stop when |e12 - e13| falls below this in step 2 (px); auto: "
                             "stop_depth_m times how many px e12 moves per metre at the current "
                             "geometry (eq. 19), at the noise floor of the mean of the last "
                             "periods under image noise", gt=0.0, le=10000.0, auto=True)
    stop_depth_m: float = setting(0.001, "with stop_px = auto: the depth tolerance of the stop (m)",
                                  gt=0.0, le=10.0)
    stop_heading_px: float = setting(AUTO, "with final_heading = e21, the stop also needs |e21 - e31| "
                                     "below this (px); auto: stop_heading_deg in px at the current "
                                     "geometry, at the noise floor of the mean under image noise", gt=0.0,
                                     le=10000.0, auto=True)
    stop_heading_deg: float = setting(0.1, "with stop_heading_px = auto: the heading tolerance (deg)",
                                      gt=0.0, le=90.0)
    stop_noise_m: float = setting(0.02, "with stop_px = auto: the most the noise floor may widen the "
                                  "depth tolerance (m)", gt=0.0, le=10.0)
    stop_noise_deg: float = setting(1.0, "with stop_heading_px = auto: the most the noise floor may "
                                    "widen the heading tolerance (deg)", gt=0.0, le=90.0)
    stop_periods: int = setting(3, "the stop condition must hold this many periods in a row", ge=1,
                                le=1000)
    stop_image_px: float = setting(0.0, "arrival check: when the law's stop condition holds but the "
                                   "current image's points lie more than this RMS from the same points "
                                   "in the target image (px; exact sensing: the scene's points through "
                                   "the true camera), the run ends stopped_short instead of converged "
                                   "(0 = off, the paper)", ge=0.0)
    step2_entry: str = setting("parallax", "when step 2 starts: time (at T_s, the paper) or parallax "
                               "(at T_s, or earlier once the I2-I3 pair has had no parallax for "
                               "step2_early_periods periods in a row while e12, e21 are measurable: "
                               "the robot is near C3 before T; from T_s/2 on a pair without epipoles "
                               "counts as one without parallax)",
                               choices=("time", "parallax"))
    step2_passed: float = setting(0.05, "step2_entry = parallax: a period of step 1 also counts as one "
                                  "without parallax once the triangle's |C2 C3| / |C1 C3| (law of "
                                  "sines) has come below this and grown again by half (and 0.002): "
                                  "the robot has passed C3, which the epipoles cannot tell from "
                                  "approaching it (the bounded law's drive along the line to C3 goes "
                                  "on through it; exact epipoles never lose their parallax) "
                                  "(0 = off, the paper)", ge=0.0, le=1.0)
    step2_early_periods: int = setting(3, "step2_entry = parallax: periods in a row (a one-frame "
                                       "dropout is a glitch, not the end of the parallax)", ge=1,
                                       le=1000)
    accel_max: float = setting(1.5, "step 1: the most |v| may grow per second, braking free (m/s^2; "
                               "0 = unlimited, the paper): near the singularity of (11) the "
                               "decoupled v of (15) is 1 / sin(phi2 - psi2) times the noise of e32 "
                               "and flipped between +-v_max from one period to the next, and the "
                               "MuJoCo robot, brought to 1.2 m/s in 0.4 s, yawed several degrees; "
                               "step 1's w of (10) is decoupled for the limited v", ge=0.0,
                               le=MAX_GAIN)
    turn_first_deg: float = setting(10.0, "step 2 with final_heading = e21: v of (21) is scaled by "
                                    "1 - |heading error| / this, 0 beyond it (the heading error from "
                                    "xi21 = e21 - e31): the stop's xi12 = 0, xi21 = 0 hold on the whole "
                                    "line C1 C3 with phi2 = 0, so the robot must reach that line along "
                                    "the target's axis, where step 1 left it (0 = off, the paper)",
                                    ge=0.0, le=90.0)
    hold_decay: float = setting(0.5, "a period without usable epipoles repeats the last command "
                                "times this (1 = hold it, 0 = stop)", ge=0.0, le=1.0)
    distance_scale: str = setting("path", "with distances = triangle: belief (the triangle scaled by "
                                  "d23_m as given) or path (d23_m raised to the commanded path over "
                                  "the triangle's |C1 C2| / |C1 C3| once that ratio reaches "
                                  "PATH_RATIO, when that is over PATH_MARGIN d23_m: every gain of the "
                                  "law scales with the believed distance, so a start farther than "
                                  "believed converges d23_m / d times slower)",
                                  choices=("belief", "path"))
    band_rate: float = setting(0.3, "in the singular band while e32 is off its reference, after "
                               "distance_scale = path raised the distance: the bounded law's v of "
                               "(16) is max(k_v, band_rate d23_e) up to v_max (1/s): there the robot "
                               "can only drive along the line to C3 (0 = k_v, the paper)",
                               ge=0.0, le=MAX_GAIN)
    depth_cue: str = setting("zoom", "step 2's depth: e12 (xi12 = e12 - e13 of (19) to the stop, the "
                             "paper) or zoom (once xi12's stop holds, the depth is trimmed on the zoom "
                             "of I2 against I3, measures.zoom_shift, in metres through the scene depth "
                             "step 2's own motion shows, ZOOM_MOTION_M; the stop then needs that depth "
                             "within stop_depth_m: xi12 = 0 holds on the whole line C1 C3, and near "
                             "the target's axis e12 moves a few px per metre, so 0.35 px of noise in "
                             "e13 was 7 cm of depth, where the zoom of some hundred corners is "
                             "millimetres, whatever the lateral offset; no zoom measured: the paper's "
                             "stop)", choices=("e12", "zoom"))
    zoom_depth_m: float = setting(3.0, "depth_cue = zoom: the believed depth of the scene in the "
                                  "target's view (m), when step 2 moved too little to measure it",
                                  gt=0.0, le=MAX_DISTANCE_M)
    aligned_tol_px: float = setting(1.0, "a start with |e31| below this is aligned with the target's "
                                    "optical axis (depth unobservable) (px)", ge=0.0)

    # -- what the law reads -----------------------------------------------------------------------

    @property
    def alpha_e(self) -> float:
        """alpha_x = f_e / pixel size (px), eq. (1)."""
        return self.focal_mm * 1e-3 / (self.pixel_um * 1e-6)  # as geometry.alpha_x, to the bit

    @property
    def T(self) -> float:
        return self.T_s

    @property
    def T_h(self) -> float:
        return float(self.threshold_rad)

    @property
    def w_max(self) -> float:
        return math.radians(self.w_max_deg)

    @classmethod
    def of_profile(cls, profile: str = "robust", **kw: object) -> Gains:
        """The settings of ``profile`` with ``kw`` on top."""
        return cls(**{"profile": profile, **PROFILE_DEFAULTS.get(profile, {}), **kw})

    def resolved(self, rate_hz: float, latency_s: float = 0.0) -> Gains:
        """The settings with every ``"auto"`` replaced by its rule, for a loop at ``rate_hz`` whose
        commands act ``latency_s`` after their image. With tau = 1 / rate_hz + latency_s:

        - threshold_rad = max(0.03, 0.4 tau): the decoupled v grows as 1 / sin(phi2 - psi2); with a
          delay it saturates and overshoots just outside the paper's band (0.03 rad at 50 Hz);
        - boundary_px = 2 alpha_e k_w tau: e23 moves alpha_e k_w tau under the bounded rotation
          within one delay; a layer of two delays keeps the loop gain k_w alpha_e / boundary at
          1 / (2 tau), which the delay (and the wheels' lag) leaves stable, where a thinner layer
          limit-cycles;
        - stop_px, stop_heading_px stay ``"auto"``: the law scales them every period
          (``EpipolarSMC._arrived``).
        """
        tau = 1.0 / rate_hz + latency_s
        kw: dict[str, float] = {}
        if self.threshold_rad == AUTO:
            kw["threshold_rad"] = max(0.03, 0.4 * tau)
        if self.boundary_px == AUTO:
            kw["boundary_px"] = BOUNDARY_DELAYS * self.alpha_e * self.k_w * tau
        return replace(self, **kw)


#: Defaults that differ from the robust ones (the dataclass defaults), by profile.
_PAPER = dict(d23_m=10.0, d12_m=10.0, threshold_rad=0.03, escape_band=3.0, distances="constant",
              surface_hold=False, governor=False, rotate_first=False, saturation="curvature",
              boundary_px=0.0, stop_px=0.05, stop_heading_px=1.5, stop_periods=1, step2_entry="time",
              step2_early_periods=1, hold_decay=1.0, accel_max=0.0,
              turn_first_deg=0.0, e23_switch_periods=1, distance_scale="belief", band_rate=0.0,
              step2_passed=0.0, depth_cue="e12", escape_ratio=0.0)
PROFILE_DEFAULTS: dict[str, dict] = {
    "robust": {},
    "paper": _PAPER,
    "printed": {**_PAPER, "escape_band": 0.0, "final_heading": "e22ar", "anti_windup": False},
}


class Measured(NamedTuple):
    """Epipoles measured in one control period (pixels, NaN where not available)."""

    e23: float
    e32: float
    e12: float
    e21: float
    e22ar: float = math.nan
    #: The I2-I3 pair has no parallax (a homography explains its points): the robot is near C3.
    no_parallax23: bool = False
    #: Zoom of I2 against I3 (``measures.zoom_shift``; NaN unless the law asked for it,
    #: ``EpipolarSMC.wants_zoom``).
    zoom23: float = math.nan


class Command(NamedTuple):
    """The law's output for one period, with what a log needs to explain it."""

    v: float
    w: float
    v_raw: float
    w_raw: float
    step: int
    mode: str
    e23_ref: float
    e32_ref: float
    stop: bool = False
    store_aligned: bool = False


def sat_sign(x: float, width: float) -> float:
    """sign(x), or the saturation x / width clipped to [-1, 1] when ``width`` > 0."""
    if width > 0.0:
        return max(-1.0, min(1.0, x / width))
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def references(t: float, e23_start: float, e32_0: float, T: float) -> tuple[float, float, float, float]:
    """Desired epipoles of eq. (18) and their time derivatives: (e23d, e32d, de23d, de32d).

    ``e23_start`` is sigma e23(0) of (18) (or the escape value, see ``e23_reference_start``).
    """
    if t >= T:
        return 0.0, 0.0, 0.0, 0.0
    c = 0.5 * (1.0 + math.cos(math.pi * t / T))
    dc = -0.5 * math.pi / T * math.sin(math.pi * t / T)
    return e23_start * c, e32_0 * c, e23_start * dc, e32_0 * dc


def e23_reference_start(e23_0: float, e32_0: float, alpha_e: float, T_h: float,
                        escape_band: float, escape_ratio: float = 0.0) -> float:
    """Initial value of the e23 reference.

    The paper's (18) starts at sigma e23(0) with sigma = -sign(e23(0) e32(0)), i.e. at
    -sign(e32(0)) |e23(0)|: on the side opposite to e32 (direct motion, Fig. 4a). Near the
    singularity (|e23(0)| small) that reference never leaves the |phi2 - psi2| < T_h band, where the
    robot can only move along the line to the target and the lateral error is never corrected; so
    the magnitude is raised to at least alpha_e tan(escape_band T_h), and to ``escape_ratio`` |e32(0)|:
    under (18) the depth shrinks as c(t)^(psi2 / (phi2 - psi2)), so a small initial phi2 - psi2
    against psi2 brings the robot to the target long before T, where the epipoles are 0/0.
    escape_band = escape_ratio = 0 gives (18) as printed.
    """
    side = -1.0 if e32_0 > 0.0 else 1.0
    floor = max(alpha_e * math.tan(min(escape_band * T_h, 1.2)), escape_ratio * abs(e32_0))
    return side * max(abs(e23_0), floor)


def triangle_ratios(e13: float, e31: float, e12: float, e32: float, alpha: float,
                    min_sin: float = 0.02) -> tuple[float, float] | None:
    """(d23 / d13, d12 / d13) from the triangle C1 C2 C3 seen in the epipoles (law of sines).

    Interior angles: at C3 between the rays to C1 and C2, A3 = |atan(e31/a) - atan(e32/a)|; at C1
    between C3 and C2, A1 = |atan(e13/a) - atan(e12/a)|; A2 = pi - A1 - A3. Then
    d23 = d13 sin(A1) / sin(A2) and d12 = d13 sin(A3) / sin(A2). None when the triangle is nearly
    collinear (sin A2 < ``min_sin``, e.g. at the start) or an epipole is missing.
    """
    if not all(math.isfinite(e) for e in (e13, e31, e12, e32)):
        return None
    a3 = abs(math.atan(e31 / alpha) - math.atan(e32 / alpha))
    a1 = abs(math.atan(e13 / alpha) - math.atan(e12 / alpha))
    s2 = math.sin(a1 + a3)  # sin(A2) = sin(pi - A1 - A3)
    if s2 < min_sin:
        return None
    return math.sin(a1) / s2, math.sin(a3) / s2


def saturate_wheels(v: float, w: float, v_max: float, w_max: float) -> tuple[float, float]:
    """w clipped to +-w_max, then v to what a differential drive's wheels have left:
    |v| / v_max + |w| / w_max <= 1 (each wheel turns at (v -+ w L / 2) / r, and v_max, w_max are
    what one wheel speed gives in translation and in rotation)."""
    w = max(-w_max, min(w_max, w))
    room = v_max * (1.0 - abs(w) / w_max)
    return max(-room, min(room, v)), w


def saturate(v: float, w: float, v_max: float, w_max: float) -> tuple[float, float]:
    """Scale (v, w) together so |v| <= v_max and |w| <= w_max, keeping the curvature w / v."""
    r = max(1.0, abs(v) / v_max, abs(w) / w_max)
    return v / r, w / r


#: distance_scale = path: the triangle's |C1 C2| / |C1 C3| at which the path is read (the robot
#: has covered a fifth of the way: the ratio's error is a small fraction of it), and how far above
#: d23_m the path's distance must be to replace it.
PATH_RATIO = 0.2
PATH_MARGIN = 1.25


def path_scale(path_m: float, r12: float, d13_m: float) -> float:
    """The believed |C1 C3| (m) after ``distance_scale = "path"``: the commanded path over the
    triangle's ratio r12 = |C1 C2| / |C1 C3| (the path is at least the chord |C1 C2|, so this errs
    long), when that exceeds ``PATH_MARGIN`` times the belief ``d13_m``; else the belief.

    Only raised, never lowered: a believed distance longer than the true one (up to the 4x of a
    1.2 m start under the 5 m default) is what the lab's studies measured converging; a shorter
    one slows each gain of the law by d13_m / d, and lets the references of (18) run ahead of the
    robot (far starts of the paper's region took up to 61 s with T = 16 s)."""
    est = path_m / r12 if r12 > 0.0 else 0.0
    return est if est > PATH_MARGIN * d13_m else d13_m


#: depth_cue = zoom: the least step-2 motion (m) over which the zoom measures the scene's depth.
ZOOM_MOTION_M = 0.1
#: ... and the range (m) that depth is taken in (beyond it the belief ``zoom_depth_m``).
ZOOM_DEPTH_RANGE = (0.2, 100.0)


def zoom_depth(zoom: float, scene_m: float) -> float:
    """How far in front of the target's depth the camera is (m, along the target's axis) for a
    zoom of I2 against I3 (``measures.zoom_shift``) over a scene ``scene_m`` deep: a plane at depth
    Z seen from delta in front scales by Z / (Z - delta), so zoom = delta / (Z - delta) and
    delta = Z zoom / (1 + zoom)."""
    return scene_m * zoom / (1.0 + zoom)


def scene_depth(zoom0: float, zoom1: float, moved_m: float, belief_m: float) -> float:
    """The scene's depth Z (m) in the target's view from two zooms and the motion between them
    (``zoom_depth`` inverted: moved = Z (q1 - q0), q = zoom / (1 + zoom)); ``belief_m`` when the
    motion is below ``ZOOM_MOTION_M`` or the result is outside ``ZOOM_DEPTH_RANGE``."""
    dq = zoom1 / (1.0 + zoom1) - zoom0 / (1.0 + zoom0)
    if abs(moved_m) < ZOOM_MOTION_M or dq == 0.0 or not math.isfinite(dq):
        return belief_m
    z = moved_m / dq
    return z if ZOOM_DEPTH_RANGE[0] <= z <= ZOOM_DEPTH_RANGE[1] else belief_m


#: Smallest believed distance of the triangle scaling (m).
D_MIN = 0.05
#: Periods of step 2 over which the noise of xi12, xi21 is estimated for the auto stop.
NOISE_WINDOW = 8


def reached(x: float, xs: deque, tol: float, cap: float) -> bool:
    """A stop condition under noise: the mean of the window ``xs`` within
    min(max(tol, 2 sigma / sqrt(n)), cap) and the current ``x`` within min(max(tol, 3 sigma), cap),
    sigma the ``noise_floor`` of the window."""
    sigma = noise_floor(xs)
    mean = sum(xs) / len(xs)
    return (abs(mean) < min(max(tol, 2.0 * sigma / math.sqrt(len(xs))), cap)
            and abs(x) < min(max(tol, 3.0 * sigma), cap))


def noise_floor(xs: deque) -> float:
    """Robust std of the noise on a slowly varying signal (px): 1.4826 MAD of its second
    differences / sqrt(6) (a second difference of white noise has variance 6 sigma^2); 0 for fewer
    than four samples."""
    if len(xs) < 4:
        return 0.0
    v = list(xs)
    d2 = sorted(abs(v[i + 1] - 2.0 * v[i] + v[i - 1]) for i in range(1, len(v) - 1))
    n = len(d2)
    med = d2[n // 2] if n % 2 else 0.5 * (d2[n // 2 - 1] + d2[n // 2])
    return 1.4826 * med / math.sqrt(6.0)


class EpipolarSMC:
    """The two-step sliding-mode controller of the paper (eqs. 12-22)."""

    def __init__(self, gains: Gains):
        for name in ("threshold_rad", "boundary_px"):
            if getattr(gains, name) == AUTO:
                raise ValueError(f"controller.{name} is 'auto': resolve the gains for the loop's "
                                 "rate and latency first (Gains.resolved)")
        self.g = gains
        self.reset(0.0, math.inf, 0.0, 0.0, check=False)

    # -- set-up ----------------------------------------------------------------------------------

    def reset(self, e13: float, e31: float, e23_0: float, e32_0: float, *, check: bool = True) -> None:
        """Start a run with the constant epipoles e13, e31 (I1-I3) and e23(0), e32(0).

        Raises ``AlignedStartError`` when |e31| is below ``aligned_tol_px``: C1 on the target's
        optical axis, where e12 = e13 along the whole approach and depth cannot be corrected.
        """
        g = self.g
        if check:
            for name, val in (("e13", e13), ("e31", e31), ("e23", e23_0), ("e32", e32_0)):
                if not math.isfinite(val):
                    raise ValueError(f"initial epipole {name} is not finite ({val})")
            if abs(e31) < g.aligned_tol_px:
                raise AlignedStartError(
                    f"|e31| = {abs(e31):.3g} px < {g.aligned_tol_px:g} px: the start is on the "
                    "target's optical axis, depth is not observable from the epipoles")
        self._e13, self._e31 = e13, e31
        self._e32_0 = e32_0
        self._e23_start = e23_reference_start(e23_0, e32_0, g.alpha_e, g.T_h, g.escape_band,
                                              g.escape_ratio)
        self.step = 1
        self._xi0 = 0.0
        self._t_prev = 0.0
        self._clock = self._t_clock = 0.0  # the governed time of step 1 and the time it was read
        self._rate = 1.0
        self._use_ar = False
        self._flat = 0  # consecutive periods of step 1 with I2-I3 unmeasurable or without parallax
        self._r23_min = math.inf  # the least |C2 C3| / |C1 C3| of step 1 so far (step2_passed)
        self._e23_off = 0  # consecutive periods of step 2 with e23 lost or beyond e23_switch_px
        self._at_goal = 0  # consecutive periods of step 2 with the stop condition met
        self._xi12s: deque[float] = deque(maxlen=NOISE_WINDOW)
        self._xi21s: deque[float] = deque(maxlen=NOISE_WINDOW)
        self._last = Command(0.0, 0.0, 0.0, 0.0, 1, "hold", 0.0, 0.0)
        self._t_now = self._t_cmd = 0.0  # the time of this period and of the last command
        self._d_last = (g.d23_m, g.d12_m)
        self._path = 0.0  # the commanded path so far (m): the integral of |v| over the periods
        self._d13 = g.d23_m  # the believed |C1 C3| (m), raised once by distance_scale = path
        self._scale_done = g.distance_scale != "path"
        self._moved = 0.0  # the signed commanded displacement so far (m): the integral of v
        self._zoom0: tuple[float, float] | None = None  # step 2's first zoom, and _moved then
        self._scene = math.nan  # depth_cue = zoom: the scene's depth (m) once the trim began
        self._deltas: deque[float] = deque(maxlen=NOISE_WINDOW)
        self._asked = False  # xi12's stop held in a period measured without the zoom: asked for it

    # -- one period ------------------------------------------------------------------------------

    def __call__(self, t: float, m: Measured) -> Command:
        """The command for the period starting at time ``t`` (s) from the measured epipoles."""
        g = self.g
        dt = max(0.0, t - self._t_cmd)
        self._path += abs(self._last.v) * dt
        self._moved += self._last.v * dt
        self._t_now = t
        t1 = self._tick(t)
        needed = (m.e23, m.e32) if self.step == 1 and t1 < g.T else (m.e12, m.e21)
        usable = all(map(math.isfinite, needed))
        if self.step == 1 and self._near_target(t1, m):
            return self._enter_step2(t, m)  # I2-I3 has lost its parallax near C3: step 2 now
        if not usable:
            return self.hold()
        if self.step == 1 and t1 >= g.T:
            return self._enter_step2(t, m)
        if self.step == 1:
            v, w, mode, e23d, e32d = self._step1(t1, m)
        else:
            v, w, mode = self._step2(t, m)
            e23d = e32d = 0.0
            if mode == "stop":
                return Command(0.0, 0.0, 0.0, 0.0, 2, "stop", 0.0, 0.0, stop=True)
        return self._saturated(v, w, mode, e23d, e32d)

    def align(self, t: float, m: Measured) -> Command:
        """Step 1's law alone at time ``t`` (eqs. 12-18; zero references past T), whatever the
        step: the two-view law of ref. [20]. The caller checks that e23, e32 are finite."""
        self._t_now = t
        v, w, mode, e23d, e32d = self._step1(self._tick(t), m)
        return self._saturated(v, w, mode, e23d, e32d)

    def hold(self) -> Command:
        """No usable measurement: the last command again, times ``hold_decay`` (the loop stops
        after a while)."""
        g = self.g
        self._last = self._last._replace(v=self._last.v * g.hold_decay, w=self._last.w * g.hold_decay,
                                         mode="hold", store_aligned=False)
        self._t_cmd = self._t_now
        return self._last

    def _tick(self, t: float) -> float:
        """The time of step 1's references: ``t``, or the governed clock (``Gains.governor``)."""
        if not self.g.governor:
            return t
        if self.step == 1:
            self._clock += self._rate * (t - self._t_clock)
            self._t_clock = t
        return self._clock

    def _saturated(self, v: float, w: float, mode: str, e23d: float, e32d: float) -> Command:
        g = self.g
        if g.saturation == "wheels":
            vs, ws = saturate_wheels(v, w, g.v_max, g.w_max)
        else:
            vs, ws = saturate(v, w, g.v_max, g.w_max)
        vs = self._slew(vs) if self.step == 1 else vs  # step 2's v of (21) is smooth
        self._t_cmd = self._t_now
        self._last = Command(vs, ws, v, w, self.step, mode, e23d, e32d)
        return self._last

    def _slew(self, v: float) -> float:
        """Step 1: ``|v|`` grows by at most ``accel_max`` times the time since the last command;
        braking (toward rest, or through it to rest) is not limited (``Gains.accel_max``; 0 =
        unlimited)."""
        a = self.g.accel_max
        if a <= 0.0:
            return v
        dv = a * max(0.0, self._t_now - self._t_cmd)
        base = self._last.v if v * self._last.v > 0.0 else 0.0  # a reversal brakes to rest first
        # Braking (|v| below the last, or to rest on a reversal) is not limited: near C3 the law
        # slows down as it asks; only the growth of |v| is.
        return math.copysign(min(abs(v), abs(base) + dv), v)

    def _near_target(self, t: float, m: Measured) -> bool:
        """``step2_entry = "parallax"``: I2-I3 without parallax for ``step2_early_periods`` periods
        in a row while e12 and e21 are measurable; from T/2 on, a pair without epipoles counts as
        one without parallax (near C3 the estimate of F fails before the homography test fires),
        and so does one after the robot passed C3 (``_passed``)."""
        lost = not (math.isfinite(m.e23) and math.isfinite(m.e32))
        flat = m.no_parallax23 or (lost and t >= 0.5 * self.g.T) or self._passed(m)
        self._flat = self._flat + 1 if flat else 0
        return (self.g.step2_entry == "parallax" and self._flat >= self.g.step2_early_periods
                and math.isfinite(m.e12) and math.isfinite(m.e21))

    def _passed(self, m: Measured) -> bool:
        """``Gains.step2_passed``: the triangle's r = |C2 C3| / |C1 C3| has come below
        ``step2_passed`` and is now above 1.5 times its least value plus 0.002: C2 went through C3.
        Along the line to C3 the epipoles of C2 behind C3 and past it are the same (x / z keeps its
        value), so neither e23 nor e32 shows it; r, from the long I1-I2 baseline, does."""
        g = self.g
        if g.step2_passed <= 0.0:
            return False
        r = triangle_ratios(self._e13, self._e31, m.e12, m.e32, g.alpha_e)
        if r is None:
            return False
        self._r23_min = min(self._r23_min, r[0])
        return self._r23_min < g.step2_passed and r[0] > 1.5 * self._r23_min + 0.002

    def _step1(self, t: float, m: Measured) -> tuple[float, float, str, float, float]:
        """Eqs. (12)-(18) at reference time ``t``: decoupling-based SMC, or the bounded law near
        the singularity."""
        g = self.g
        e23d, e32d, de23d, de32d = references(t, self._e23_start, self._e32_0, g.T)
        if g.governor:  # d/dt of a reference on the governed clock
            de23d, de32d = de23d * self._rate, de32d * self._rate
        s_t = m.e32 - e32d
        s_c = m.e23 - e23d
        a, psi2 = math.atan(m.e23 / g.alpha_e), -math.atan(m.e32 / g.alpha_e)  # phi2-psi2, psi2
        d23 = -self._distances(m)[0]  # signed: the robot is behind the target
        c1sq, c2sq = math.cos(a) ** 2, math.cos(psi2) ** 2
        # Decoupling-based law (15) = (13) + (14) through M_e^-1 of (11).
        u_c = de23d - g.kappa_c * sat_sign(s_c, g.boundary_px) - g.lambda_c * s_c
        u_t = de32d - g.kappa_t * sat_sign(s_t, g.boundary_px) - g.lambda_t * s_t
        sin_a = math.sin(a)
        v = -d23 * c2sq / (g.alpha_e * sin_a) * u_t if sin_a != 0.0 else math.copysign(math.inf, u_t)
        if g.governor:
            # The governed clock runs as fast as the robot can follow the references: at full speed
            # while e32 is within the boundary layer of its reference, else v_max over the v that
            # (15) asks for (inside the band too, where (16) cannot track e32 at all).
            lagging = abs(s_t) > g.boundary_px and abs(v) > g.v_max
            self._rate = max(g.governor_min, g.v_max / abs(v)) if lagging else 1.0
        if g.rotate_first and m.e23 * e23d < 0.0 and abs(math.atan(e23d / g.alpha_e)) >= g.T_h:
            # e23 on the side opposite to its reference (Fig. 4b): turn on the spot, v = 0, so that
            # (10) reduces to e23' = alpha / cos^2 w and the decoupled w tracks e23 exactly.
            return 0.0, c1sq * u_c / g.alpha_e, "rotate", e23d, e32d
        if abs(a) < g.T_h:
            # Bounded law (16); b from the first row of (11) with the signed d23: -sign(d23) sin(a).
            b = sin_a if d23 < 0.0 else -sin_a
            k_v = g.k_v
            if self._d13 > g.d23_m and g.band_rate > 0.0 and abs(s_t) > g.boundary_px:
                # Inside the band e32 cannot move: the robot drives along the line to C3, at a
                # speed that scales with the believed distance (Gains.band_rate).
                k_v = min(g.v_max, max(g.k_v, g.band_rate * abs(d23)))
            v = -k_v * sat_sign(s_t, g.boundary_px) * sat_sign(b, 0.0)
            w = -g.k_w * sat_sign(s_c, g.boundary_px)
            return v, w, "bounded", e23d, e32d
        if g.saturation == "wheels":
            # w for the v the robot can give: from e23' = M11 v + M12 w = u_c of (10), which is
            # (15)'s w when v is not clipped, and still tracks e23 when it is.
            # A v far beyond reach (over twice v_max: the singularity of (11) is near) is applied
            # scaled by 2 v_max / |v|: the farther from feasible, the slower the robot drives
            # along the line to C3 while w turns it out of the band.
            v_ok = max(-g.v_max, min(g.v_max, v)) * min(1.0, 2.0 * g.v_max / abs(v)) if v else 0.0
            v_ok = self._slew(v_ok)  # accel_max: the w below decouples the v the robot will get
            return v_ok, c1sq * u_c / g.alpha_e + sin_a * v_ok / d23, "decoupling", e23d, e32d
        w = (c1sq * u_c - c2sq * u_t) / g.alpha_e
        return v, w, "decoupling", e23d, e32d

    def _distances(self, m: Measured) -> tuple[float, float]:
        """|d23_e|, |d12_e|: the constant beliefs, or with ``distances = "triangle"`` the belief
        ``d23_m`` of the initial distance |C1 C3| scaled by the triangle's ratios (law of sines);
        with ``distance_scale = "path"`` that belief is raised once to what the commanded path
        shows (``path_scale``)."""
        g = self.g
        if g.distances == "triangle":
            r = triangle_ratios(self._e13, self._e31, m.e12, m.e32, g.alpha_e)
            if r is not None and not self._scale_done and r[1] >= PATH_RATIO:
                self._scale_done = True
                self._d13 = path_scale(self._path, r[1], g.d23_m)
            if r is not None:
                self._d_last = (max(self._d13 * r[0], D_MIN), max(self._d13 * r[1], D_MIN))
            return self._d_last  # the initial belief until the triangle opens
        return g.d23_m, g.d12_m

    def _enter_step2(self, t: float, m: Measured) -> Command:
        """End of step 1: ask for the aligned image I2ar, start the integral surface (20) at s = 0."""
        self.step = 2
        self._t_prev = t
        xi12 = m.e12 - self._e13
        # Initialise the integral so that s(T) = k0 xi0 + xi12 = 0: no reaching phase, the reduced
        # dynamics xi0' = -k0 xi0 of (20) from the first period.
        self._xi0 = -xi12 / self.g.k0 if math.isfinite(xi12) else 0.0
        cmd = self(t, m)
        return cmd._replace(store_aligned=True)

    def _arrived(self, xi12: float, xi21: float, a1: float, a2: float,
                 d12: float) -> tuple[bool, bool]:
        """Whether the depth and the heading are reached (step 2's stop, with ``stop_periods``).

        Fixed ``stop_px``, ``stop_heading_px``: |xi12|, |xi21| below them. With ``"auto"``, each
        tolerance in px at the current geometry: ``stop_depth_m`` times
        d xi12 / d(depth) = alpha_e sin(a2) / (d12 cos^2(a1)) of eq. (19) (a far start moves e12
        a few px per metre, a near one tens), ``stop_heading_deg`` times
        d e21 / d phi2 = alpha_e / cos^2(a2). Under image noise sigma (``noise_floor`` of the last
        ``NOISE_WINDOW`` values) the mean of those values must be within max(tolerance,
        2 sigma / sqrt(n)) and the current value within max(tolerance, 3 sigma): the stop comes at
        the noise floor of the mean, not of one sample, and never beyond ``stop_noise_m``,
        ``stop_noise_deg`` (epipoles noisier than that, or jumping between two solutions, keep
        the robot regulating instead of stopping it far away).
        """
        g = self.g
        if g.stop_px == AUTO:
            per_m = g.alpha_e * abs(math.sin(a2)) / (abs(d12) * math.cos(a1) ** 2)
            depth = reached(xi12, self._xi12s, g.stop_depth_m * per_m, g.stop_noise_m * per_m)
        else:
            depth = abs(xi12) < g.stop_px
        if g.stop_heading_px == AUTO:
            per_rad = g.alpha_e / math.cos(a2) ** 2
            heading = reached(xi21, self._xi21s, math.radians(g.stop_heading_deg) * per_rad,
                              math.radians(g.stop_noise_deg) * per_rad)
        else:
            heading = abs(xi21) < g.stop_heading_px
        return depth, heading

    @property
    def wants_zoom(self) -> bool:
        """Whether the next period's measurement should carry the zoom of I2 against I3
        (``Measured.zoom23``): with ``depth_cue = "zoom"`` in step 2 until its first zoom, once
        xi12's stop held (``_trim``) and through the trim; a sensing computes it only then (exact
        sensing projects the scene's points for it, 50 times the cost of its epipoles)."""
        return (self.g.depth_cue == "zoom" and self.step == 2
                and (self._zoom0 is None or self._asked or math.isfinite(self._scene)))

    def _trim(self, zoom: float, xi12_done: bool) -> float:
        """``depth_cue = "zoom"``: the depth (m in front of the target, ``zoom_depth``) once xi12's
        stop held with a zoom measured, NaN before (and for a period without zoom). The scene's
        depth is measured then, from step 2's first zoom and the motion since (``scene_depth``)."""
        g = self.g
        if g.depth_cue != "zoom" or not math.isfinite(zoom):
            return math.nan
        if self._zoom0 is None:
            self._zoom0 = (zoom, self._moved)
        if not math.isfinite(self._scene):
            if not xi12_done:
                return math.nan
            z0, m0 = self._zoom0
            self._scene = scene_depth(z0, zoom, self._moved - m0, g.zoom_depth_m)
        delta = zoom_depth(zoom, self._scene)
        self._deltas.append(delta)
        return delta

    def _step2(self, t: float, m: Measured) -> tuple[float, float, str]:
        """Eqs. (19)-(22): depth correction with drift compensation."""
        g = self.g
        xi12 = m.e12 - self._e13
        self._xi0 += xi12 * (t - self._t_prev)
        self._t_prev = t
        xi21 = m.e21 - self._e31
        self._xi12s.append(xi12)
        self._xi21s.append(xi21)
        a1 = math.atan(m.e12 / g.alpha_e)  # phi1 - psi12
        a2 = math.atan(m.e21 / g.alpha_e)  # phi2 - psi12
        d12 = -self._distances(m)[1]  # signed: C1 is behind C2
        depth_done, heading_done = self._arrived(xi12, xi21, a1, a2, d12)
        delta = self._trim(m.zoom23, depth_done)
        trimming = math.isfinite(self._scene)
        if (depth_done and not trimming and not self._asked and g.depth_cue == "zoom"
                and not math.isfinite(m.zoom23)):
            # xi12's stop holds in a period measured without the zoom: ask for it (wants_zoom) and
            # hold the stop back one period; without a zoom then, the stop is xi12's.
            self._asked, depth_done = True, False
        if trimming:
            depth_done = math.isfinite(delta) and reached(delta, self._deltas, g.stop_depth_m,
                                                          g.stop_noise_m)
        # Rotational law (22): e23 while it is usable, then the aligned image I2ar (latched).
        # final_heading = "e21" uses xi21 = e21 - e31 instead of e22ar: zero at the target only
        # with phi2 = 0, from the long, well-conditioned I1-I2 baseline; it also takes over once the
        # depth is reached, and the stop then waits for the heading too.
        off = not math.isfinite(m.e23) or abs(m.e23) > g.e23_switch_px
        self._e23_off = self._e23_off + 1 if off else 0
        if not self._use_ar and (self._e23_off >= g.e23_switch_periods
                                 or ((depth_done or trimming) and g.final_heading == "e21")):
            self._use_ar = g.final_heading == "e21" or math.isfinite(m.e22ar)
        at_goal = depth_done and (g.final_heading != "e21"
                                  or (self._use_ar and heading_done))
        self._at_goal = self._at_goal + 1 if at_goal else 0
        if self._at_goal >= g.stop_periods:
            return 0.0, 0.0, "stop"
        if g.surface_hold:
            # Keep the state on the surface s = 0 of (20): xi12 then follows the reduced dynamics
            # xi12' = -k0 xi12 through the equivalent control of (21). Off the surface, a model
            # mismatch (d12_e != d12) drives s away faster than k1 sign(s) brings it back, and (21)
            # parks at xi12 = -(k1/k0) sign(s) for as long as s keeps its sign.
            self._xi0 = -xi12 / g.k0
        s = g.k0 * self._xi0 + xi12
        v = d12 * math.cos(a1) ** 2 / (g.alpha_e * math.sin(a2)) * (
            -g.k0 * xi12 - g.k1 * sat_sign(s, g.boundary_px))
        if g.anti_windup and abs(v) > g.v_max:
            # Saturated: the equivalent control of (21) is not applied, so integrating xi12 would
            # drive s away from 0 (windup) and leave xi12 parked near -k1/k0 sign(s) for as long as
            # s takes to come back. Keep the state on the surface s = 0 instead.
            self._xi0 = -xi12 / g.k0
        if trimming:  # depth_cue = zoom: the depth in metres, at the surface's rate k0
            v = -g.k0 * delta if math.isfinite(delta) else 0.0
        if not self._use_ar:
            e_rot, mode = m.e23, "depth_e23"  # NaN (a dropped frame): w = 0 this period
        elif g.final_heading == "e21":
            e_rot, mode = xi21, "depth_e21"
            if g.turn_first_deg > 0.0 and math.isfinite(xi21):
                # (19)'s xi12 = 0 and xi21 = 0 hold anywhere on the line C1 C3 with phi2 = 0: what
                # puts the robot on C3 is step 1's x2 = 0, kept only if step 2 translates along the
                # target's axis. After an early step 2 (step2_entry = parallax) the heading can be
                # tens of degrees off: turn first, translate as the heading comes in.
                err = math.degrees(abs(xi21) * math.cos(a2) ** 2 / g.alpha_e)  # d e21 / d phi2
                v *= max(0.0, 1.0 - err / g.turn_first_deg)
        else:
            e_rot, mode = m.e22ar, "depth_e22ar"
        w = -g.k_w * sat_sign(e_rot, g.boundary_px) if math.isfinite(e_rot) else 0.0
        return v, w, mode
