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
                        escape_band: float, escape_ratio: float = 0.0,
                        mirror_max: float = math.inf) -> float:
    """Initial value of the e23 reference.

    The paper's (18) starts at sigma e23(0) with sigma = -sign(e23(0) e32(0)), i.e. at
    -sign(e32(0)) |e23(0)|: on the side opposite to e32 (direct motion, Fig. 4a). Near the
    singularity (|e23(0)| small) that reference never leaves the |phi2 - psi2| < T_h band, where the
    robot can only move along the line to the target and the lateral error is never corrected; so
    the magnitude is raised to at least alpha_e tan(escape_band T_h), and to ``escape_ratio`` |e32(0)|:
    under (18) the depth shrinks as c(t)^(psi2 / (phi2 - psi2)), so a small initial phi2 - psi2
    against psi2 brings the robot to the target long before T, where the epipoles are 0/0.
    escape_band = escape_ratio = 0 gives (18) as printed.

    A start with e23(0) on the side of e32(0) (Fig. 4b) has its reference at the mirror of e23(0),
    at most ``mirror_max`` rad past the target's direction (``controller.mirror_max_deg``; the
    floor still holds): a mirror 27 deg past it turned a rendered target's corners out of view.
    """
    side = -1.0 if e32_0 > 0.0 else 1.0
    floor = max(alpha_e * math.tan(min(escape_band * T_h, 1.2)), escape_ratio * abs(e32_0))
    size = abs(e23_0)
    if e23_0 * side < 0.0 and mirror_max < math.pi / 2:
        size = min(size, alpha_e * math.tan(mirror_max))
    return side * max(size, floor)


def depth_exponent(e23_start: float, e32_0: float, alpha: float) -> float:
    """k of the depth that the references (18) ask for, d(t) = d(0) c(t)^k: with e23 / e32 held at
    its initial ratio, |phi2 - psi2| / |psi2| stays about constant, and the polar kinematics (6)
    d' = v cos(phi2 - psi2), psi2' = v sin(phi2 - psi2) / d give k = |psi2| / |phi2 - psi2|."""
    a = abs(math.atan(e23_start / alpha))
    return abs(math.atan(e32_0 / alpha)) / a if a > 0.0 else math.inf


def peak_speed(d0: float, k: float, T: float) -> float:
    """The largest |v| that d(t) = d0 c(t)^k of (18) asks for over step 1 (m/s).

    With u = pi t / T, c = cos^2(u/2) and v = d0 k (pi / T) sin(u/2) cos^(2k-1)(u/2), whose maximum
    over u is at tan^2(u/2) = 1 / m, m = 2k - 1: m^(m/2) / (1 + m)^((1+m)/2). For k < 1/2 the
    speed grows without bound as t -> T (the last few millimetres); this takes m = 0 there."""
    if not math.isfinite(k):
        return math.inf
    m = max(2.0 * k - 1.0, 0.0)
    # m^(m/2) / (1 + m)^((1+m)/2) in logarithms: both powers overflow for a start near the
    # singularity (k large), their ratio does not
    g = math.exp((0.5 * m * math.log(m) if m > 0.0 else 0.0) - 0.5 * (1.0 + m) * math.log1p(m))
    return d0 * k * math.pi * g / T


def needed_T(d0: float, k: float, v_max: float, accel_max: float) -> float:
    """The least T (s) whose references (18) stay within ``v_max`` (``peak_speed``) and, with
    ``accel_max`` > 0, within the acceleration d0 k pi^2 / (2 T^2) of a cosine profile."""
    t_v = peak_speed(d0, k, 1.0) / v_max
    t_a = math.pi * math.sqrt(0.5 * d0 * k / accel_max) if accel_max > 0.0 and math.isfinite(k) else 0.0
    return max(t_v, t_a)


def reference_speed(d23: float, psi2: float, e23d: float, de32d: float, alpha: float) -> float:
    """|v| that (15) asks for on the references: (15)'s v with e23 = e23d and u_t = de32d (its
    feedforward), |d23| cos^2(psi2) |de32d| / (alpha |sin(atan(e23d / alpha))|); inf at e23d = 0.
    Inside the singular band this is the speed at which e32 follows its reference (eq. 10's second
    row: e32' = -alpha sin(phi2 - psi2) v / (d23 cos^2 psi2))."""
    s = abs(math.sin(math.atan(e23d / alpha)))
    return abs(d23) * math.cos(psi2) ** 2 * abs(de32d) / (alpha * s) if s > 0.0 else math.inf
