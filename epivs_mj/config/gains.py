"""The settings of the paper's law (``[controller]`` keys): one list and its profiles.

``Gains`` is the one list of the law's beliefs, gains and options; ``PROFILE_DEFAULTS`` the
defaults that the ``paper`` and ``printed`` profiles change (the dataclass defaults are
``robust``); ``Gains.resolved`` applies the ``"auto"`` rules of ``auto`` for a loop's rate and
latency (``scenario.gains_of``: a scenario's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from epivs_mj.config import auto
from epivs_mj.config.schema import AUTO, MAX_DISTANCE_M, MAX_DURATION_S, MAX_GAIN, setting

PROFILES = ("robust", "paper", "printed")


@dataclass(frozen=True)
class Gains:
    """The law's beliefs, gains and options: the one list of its settings (``[controller]`` keys).

    Units are the scenario's (mm, m, s, deg); the law reads the derived properties (``alpha_e``,
    ``T``, ``T_h``, ``w_max``, ...). The dataclass defaults are the ``robust`` profile; ``paper`` and
    ``printed`` change the defaults in ``PROFILE_DEFAULTS``. Settings that are ``"auto"`` are derived
    from the control period and latency by ``resolved`` (rules in ``auto``).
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
    k0: float = setting(AUTO, "integral weight of the sliding surface (20), the rate of step 2's "
                        "depth (1/s); auto: 0.15 / tau within [1, 3], tau = period + latency (the "
                        "paper: 1)", ge=0.001, le=MAX_GAIN, auto=True)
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
    mirror_max_deg: float = setting(15.0, "a start with e23(0) on the side of e32(0) (Fig. 4b): the e23 "
                                    "reference of (18) starts at its mirror sigma e23(0), at most "
                                    "this far past the target's direction (deg; the escape floor "
                                    "still holds): a mirror 27 deg past it turned a rendered "
                                    "target's corners out of view (90 = no limit, the paper)",
                                    ge=0.0, le=90.0)
    governor: bool = setting(True, "step 1 runs the references (18) on a clock that slows by the "
                             "factor the command was saturated by (at most to governor_min): "
                             "references a saturated robot cannot follow wait for it, and step 2 "
                             "starts when that clock reaches T_s (false = the paper: wall time)")
    governor_margin: float = setting(0.1, "step 1 ends by max((1 + this) T_s, the T the references "
                                     "need, references.needed_T): the governed clock runs at least "
                                     "at the rate that reaches T_s then (0 = no bound, the clock may "
                                     "slow to governor_min for as long as the robot lags)", ge=0.0,
                                     le=10.0)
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
                                   "the true camera; generic features: their median distance), the "
                                   "run ends stopped_short instead of converged "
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
    heading_switch_m: float = setting(0.02, "step 2 with final_heading = e21: the rotational "
                                      "feedback leaves e23 for e21 once the depth (xi12 in metres, "
                                      "eq. 19) is within this, not only at the stop: near C3 e23 is "
                                      "0/0 and turned the MuJoCo robot a few degrees off while the "
                                      "last millimetres closed (0 = at the stop only)", ge=0.0,
                                      le=10.0)
    turn_first_deg: float = setting(10.0, "step 2 with final_heading = e21: v of (21) is scaled by "
                                    "1 - |heading error| / this, 0 beyond it (the heading error from "
                                    "xi21 = e21 - e31): the stop's xi12 = 0, xi21 = 0 hold on the whole "
                                    "line C1 C3 with phi2 = 0, so the robot must reach that line along "
                                    "the target's axis, where step 1 left it (0 = off, the paper)",
                                    ge=0.0, le=90.0)
    turn_rate: float = setting(1.0, "step 2 with final_heading = e21: the bounded rotation of (22) "
                               "turns at max(k_w, this times the heading error in rad) (1/s), up "
                               "to w_max, instead of the fixed k_w: a heading 90 deg off took 16 s "
                               "at k_w = 0.1 rad/s (0 = k_w, the paper)", ge=0.0, le=MAX_GAIN)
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
    band_speed: str = setting("references", "the speed of the bounded law (16) in the singular "
                              "band: k_v (the paper's fixed k_v, with band_rate) or references (what "
                              "(15) asks for on the references (18), |d23| cos^2(psi2) |e32d'| / "
                              "(alpha_e |sin(phi2d - psi2)|), within [k_v, v_max]: in the band the "
                              "robot drives along the line to C3 at the pace of the references)",
                              choices=("k_v", "references"))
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
    search: bool = setting(True, "a start whose view shares too few features with the target image "
                           "first turns on the spot (mode search) until it does, then starts the law "
                           "there; a whole turn without: target_not_found (false = the paper, which "
                           "starts with the target in view)")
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

        - threshold_rad = max(0.03, 0.4 tau) (``auto.threshold_rad``);
        - boundary_px = 2 alpha_e k_w tau (``auto.boundary_px``);
        - k0 = 0.15 / tau within [1, 3] (``auto.k0``);
        - stop_px, stop_heading_px stay ``"auto"``: the law scales them every period
          (``EpipolarSMC._arrived``).
        """
        tau = 1.0 / rate_hz + latency_s
        kw: dict[str, float] = {}
        if self.threshold_rad == AUTO:
            kw["threshold_rad"] = auto.threshold_rad(tau)
        if self.boundary_px == AUTO:
            kw["boundary_px"] = auto.boundary_px(self.alpha_e, self.k_w, tau)
        if self.k0 == AUTO:
            kw["k0"] = auto.k0(tau)
        return replace(self, **kw)


#: Defaults that differ from the robust ones (the dataclass defaults), by profile.
_PAPER = dict(d23_m=10.0, d12_m=10.0, threshold_rad=0.03, k0=1.0, escape_band=3.0, distances="constant",
              surface_hold=False, governor=False, rotate_first=False, saturation="curvature",
              boundary_px=0.0, stop_px=0.05, stop_heading_px=1.5, stop_periods=1, step2_entry="time",
              step2_early_periods=1, hold_decay=1.0, accel_max=0.0,
              turn_first_deg=0.0, e23_switch_periods=1, distance_scale="belief", band_rate=0.0,
              step2_passed=0.0, depth_cue="e12", escape_ratio=0.0, search=False,
              governor_margin=0.0, band_speed="k_v",
              heading_switch_m=0.0, turn_rate=0.0, mirror_max_deg=90.0)
PROFILE_DEFAULTS: dict[str, dict] = {
    "robust": {},
    "paper": _PAPER,
    "printed": {**_PAPER, "escape_band": 0.0, "final_heading": "e22ar", "anti_windup": False},
}

