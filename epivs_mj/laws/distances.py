"""The distances the law believes: the triangle C1 C2 C3 from the epipoles (eqs. 3-5), the path's
scale, and the depth of the scene from the zoom of I2 against I3 (``depth_cue = "zoom"``)."""

from __future__ import annotations

import math

#: Smallest believed distance of the triangle scaling (m).
D_MIN = 0.05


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
