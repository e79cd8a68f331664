"""The references of step 1 (eq. 18) and the sign of the sliding-mode laws.

sigma e23(0) of (18) decays to zero at T, with the reference of e32 following it; a start on or
near the singularity (e23(0) ~ 0) starts the e23 reference clear of the band instead
(``e23_reference_start``, ``controller.escape_band`` and ``escape_ratio``).
"""

from __future__ import annotations

import math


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
