"""The ``"auto"`` rules: what a setting that a scenario leaves at ``"auto"`` becomes, in one place.

One small pure function per setting, of plain values (so that the law's settings, ``gains.Gains``,
can use them below the scenario's tables); each docstring gives the rule and why. The callers:
``Gains.resolved`` (``threshold_rad``, ``boundary_px``, ``k0``), ``scenario.estimator_of``
(``vision.estimator``), ``sensing.factory`` (``vision.estimator`` of points sensing,
``points.cloud``) and ``sensing.rendered`` (``vision.no_parallax_px``). ``controller.stop_px`` and
``controller.stop_heading_px`` stay ``"auto"`` here: the law scales them every period
(``EpipolarSMC._arrived``).
"""

from __future__ import annotations

from epivs_mj.config.schema import AUTO

#: boundary_px = auto spans what e23 moves under the bounded rotation in this many delays.
BOUNDARY_DELAYS = 2.0

#: ``vision.no_parallax_px = "auto"``: at least this (px). Rendered corners are off their true
#: image points by about 0.1 px (median) without any added noise; at 0.25 px, a robot 2.3 cm from a
#: key's position, turned 16 deg from its view, found 0.65 px of homography residual, and the
#: epipoles of so short a baseline turned it the wrong way (the rendered u-turn route's corner key).
RENDERED_NO_PARALLAX_PX = 0.5


def threshold_rad(tau: float) -> float:
    """``controller.threshold_rad`` (T_h) for a delay ``tau`` = period + latency (s):
    max(0.03, 0.4 tau). The decoupled v grows as 1 / sin(phi2 - psi2); with a delay it saturates
    and overshoots just outside the paper's band (0.03 rad at 50 Hz)."""
    return max(0.03, 0.4 * tau)


def boundary_px(alpha_e: float, k_w: float, tau: float) -> float:
    """``controller.boundary_px``: 2 alpha_e k_w tau (``BOUNDARY_DELAYS``). e23 moves
    alpha_e k_w tau under the bounded rotation within one delay; a layer of two delays keeps the
    loop gain k_w alpha_e / boundary at 1 / (2 tau), which the delay (and the wheels' lag) leaves
    stable, where a thinner layer limit-cycles."""
    return BOUNDARY_DELAYS * alpha_e * k_w * tau


#: k0 = "auto": the depth's rate times the delay (half the 0.3 that e' = -k e(t - tau) allows
#: without overshoot, below 1 / e), and the range it is taken in (1 / s: the paper's 1 at the
#: slowest loops, 3 where the MuJoCo wheels and image noise still follow).
K0_DELAY = 0.15
K0_RANGE = (1.0, 3.0)


def k0(tau: float) -> float:
    """``controller.k0``, the rate of step 2's depth (1/s), for a delay ``tau`` = period + latency
    (s): 0.15 / tau within [1, 3] (``K0_DELAY``, ``K0_RANGE``). On the surface s = 0 of (20) the
    depth decays as e^(-k0 t); the delay alone leaves e' = -k0 e(t - tau) without overshoot for
    k0 tau < 1 / e, and at the paper's 1 / s the last metre to 1 mm took 7 s whatever the loop.
    Half that product, because step 2's heading settles through a boundary layer as wide as the
    delay: at 0.3 / tau (1.5 / s at 10 Hz with 0.1 s) the robot drove farther along a line a few
    tenths of a degree off the target's axis, and rendered lab runs stopped 0.34 cm out (p95,
    against 0.13 at 1 / s). Loops with tau >= 0.15 s keep the paper's 1 / s."""
    return min(K0_RANGE[1], max(K0_RANGE[0], K0_DELAY / tau))


def estimator(name: str, sensing: str, route_active: bool, generic: bool = False) -> str:
    """``vision.estimator``: the name, or for "auto" planar (the 2-parameter essential matrix of a
    level camera moving in the plane) on a [route] and on rendered generic features, else as before
    the planar estimator came: magsac for rendered coded corners, the paper's 8point otherwise.

    Why planar on generic features: their I1-I3 matches gather on the planes that keep their
    look across the scale change, and a 7-parameter F fit there puts the epipoles off where the
    two parameters of planar motion do not. Static I1-I3 pairs of the 14 lab starts on SIFT: at
    (-0.9, -1.2, -44.9 deg) MAGSAC++ put e13, e31 3.7 and 9.6 px off, planar 0.6 and 1.1 px (the
    other starts: at most 7.8 px against 3.2). Closed loop (``studies/features_lab_starts``): 14
    of 14 converged, p95 2.14 cm and 0.28 deg, against 13 of 14 (one stopped short 0.80 deg
    off, its heading set by the biased e31) on MAGSAC++. The coded corners keep MAGSAC++ (their
    epipoles are 0.09 px off on it, and their logs stay as they were)."""
    if name != AUTO:
        return name
    if route_active or (generic and sensing == "rendered"):
        return "planar"
    return "magsac" if sensing == "rendered" else "8point"


def points_estimator(name: str, route_active: bool) -> str:
    """``vision.estimator`` of ``sensing = "points"``: planar when named, or for "auto" on a
    [route]; the paper's 8point otherwise, whatever robust estimator is named (the settings of
    [vision] are the rendered pipeline's; points sensing ran the paper's 8-point before there was a
    choice, and still does off routes)."""
    return estimator(name, "points", route_active) if name in (AUTO, "planar") else "8point"


def point_cloud(name: str, plant: str, route_active: bool, coded: bool = True) -> str:
    """``points.cloud``: the name, or for "auto" the MuJoCo scene's pattern corners (patterns) on
    the mujoco plant or a [route] (the points that world holds) when its boards are coded
    (``coded``), the paper's cloud of two large planes otherwise."""
    if name != AUTO:
        return name
    return "patterns" if (plant == "mujoco" or route_active) and coded else "paper"


def features(name: str, coded: bool) -> str:
    """``vision.features``: the name, or for "auto" coded where the scene has coded boards
    (``coded``), sift otherwise (of the generic detectors the one whose epipoles measured best:
    docs/results/features.md)."""
    if name != AUTO:
        return name
    return "coded" if coded else "sift"


def descriptors(name: str, coded: bool) -> str:
    """``vision.descriptors``: the name, or for "auto" opponent in a scene of coded boards
    (``coded``: the lab, the route room), grey otherwise (docs/results/features.md). The boards'
    squares repeat their grey pattern and differ by colour: in the lab without its codes 14 starts
    on SIFT ended 13 converged and 14 within the goal, p95 1.86 cm, with the opponent channels,
    against 9 and 11, p95 102.6 cm, on the luma. The gallery's textures gain nothing from colour:
    with them its 14 starts under 0.5 px of noise stopped at p95 1.58 cm (0.61 on the luma), and
    its route 6.81 cm from the last key (2.24 cm)."""
    if name != AUTO:
        return name
    return "opponent" if coded else "grey"


def no_parallax_px(value: float | str, noise_px: float) -> float:
    """``vision.no_parallax_px``: the homography residual (RMS px) below which a pair has no
    parallax: the number, or for "auto" max(``RENDERED_NO_PARALLAX_PX``, 2.5 ``camera.noise_px``):
    above what the image noise alone leaves (about 2 noise_px RMS for noise in both images)."""
    return max(RENDERED_NO_PARALLAX_PX, 2.5 * noise_px) if value == AUTO else float(value)
