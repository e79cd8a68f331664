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
   |e12 - e13| is small.

Signs (checked against finite differences of eqs. 3-5 in tests/test_controller.py): with the polar
form (6) a robot behind the target has a *negative* d23, and C1 behind C2 a negative d12. The
controller's beliefs ``d23_m``, ``d12_m`` are magnitudes; the law uses -d23_m and -d12_m. With the
signed d23 the first row of (11) changes sign, so b of (17) becomes +sin(phi2 - psi2).

Beyond the paper (named options): the e23 reference starts at least ``escape_band`` T_h away from
the singularity, on the side opposite to e32 (the direct motion of Fig. 4a), so a start that looks at
the target leaves the |phi2 - psi2| < T_h band instead of staying in it forever; ``boundary_px``
replaces sign() by a saturation of that width (0 keeps the paper's sign()); ``step2_early_frac``
ends step 1 early when e23, e32 cannot be measured late in step 1 (the I2-I3 pair loses its
parallax as the robot nears C3) while e12, e21 can, instead of holding a stale command;
``step2_early_periods`` asks for that many periods in a row without them (one frame without
e23, e32 is a glitch, not the end of the parallax); ``step2_no_parallax`` ends step 1 at any time
once the sensing reports that I2-I3 has no parallax left (the robot is near C3: from some
starts, and with image noise, the path of (18) gets there well before T).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple


class AlignedStartError(ValueError):
    """The start is on the target's optical axis (e31 ~ 0): depth is not observable."""


@dataclass(frozen=True)
class Gains:
    """Beliefs and gains of the law; see ``scenario.ControllerSpec`` for units."""

    alpha_e: float = 600.0
    d23_e: float = 10.0
    d12_e: float = 10.0
    T: float = 16.0
    T_h: float = 0.03
    kappa_c: float = 1.0
    kappa_t: float = 1.0
    lambda_c: float = 1.0
    lambda_t: float = 1.0
    k_v: float = 0.1
    k_w: float = 0.1
    k0: float = 1.0
    k1: float = 1.0
    e23_switch_px: float = 20.0
    stop_px: float = 0.05
    v_max: float = 1.2
    w_max: float = math.radians(300.0)
    escape_band: float = 3.0
    escape_ratio: float = 0.0
    distances: str = "constant"
    anti_windup: bool = True
    d_min: float = 0.05
    boundary_px: float = 0.0
    aligned_tol_px: float = 1.0
    final_heading: str = "e21"
    stop_heading_px: float = 1.5
    step2_early_frac: float = 1.0
    step2_no_parallax: bool = False
    step2_early_periods: int = 1


class Measured(NamedTuple):
    """Epipoles measured in one control period (pixels, NaN where not available)."""

    e23: float
    e32: float
    e12: float
    e21: float
    e22ar: float = math.nan
    #: The I2-I3 pair has no parallax (a homography explains its points): the robot is near C3.
    no_parallax23: bool = False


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


def saturate(v: float, w: float, v_max: float, w_max: float) -> tuple[float, float]:
    """Scale (v, w) together so |v| <= v_max and |w| <= w_max, keeping the curvature w / v."""
    r = max(1.0, abs(v) / v_max, abs(w) / w_max)
    return v / r, w / r


class EpipolarSMC:
    """The two-step sliding-mode controller of the paper (eqs. 12-22)."""

    def __init__(self, gains: Gains):
        self.g = gains
        self.step = 1
        self._e13 = self._e31 = 0.0
        self._e23_start = self._e32_0 = 0.0
        self._xi0 = 0.0
        self._t_prev = 0.0
        self._use_ar = False
        self._lost = 0  # consecutive periods without the epipoles the current step needs
        self._last = Command(0.0, 0.0, 0.0, 0.0, 1, "hold", 0.0, 0.0)
        self._d_last = (gains.d23_e, gains.d12_e)

    # -- set-up ----------------------------------------------------------------------------------

    def reset(self, e13: float, e31: float, e23_0: float, e32_0: float) -> None:
        """Start a run with the constant epipoles e13, e31 (I1-I3) and e23(0), e32(0).

        Raises ``AlignedStartError`` when |e31| is below ``aligned_tol_px``: C1 on the target's
        optical axis, where e12 = e13 along the whole approach and depth cannot be corrected.
        """
        g = self.g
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
        self._use_ar = False
        self._lost = 0
        self._d_last = (g.d23_e, g.d12_e)

    # -- one period ------------------------------------------------------------------------------

    def __call__(self, t: float, m: Measured) -> Command:
        """The command for the period starting at time ``t`` (s) from the measured epipoles."""
        g = self.g
        needed = (m.e23, m.e32) if self.step == 1 and t < g.T else (m.e12, m.e21)
        self._lost = self._lost + 1 if not all(map(math.isfinite, needed)) else 0
        early = ((t >= g.step2_early_frac * g.T and self._lost >= g.step2_early_periods)
                 or (g.step2_no_parallax and m.no_parallax23))
        if (self.step == 1 and early and self._lost and math.isfinite(m.e12)
                and math.isfinite(m.e21)):
            return self._enter_step2(t, m)  # I2-I3 unmeasurable near C3: step 2 now
        if not all(math.isfinite(e) for e in needed):
            # No usable measurement: hold the last command (the loop stops after a while).
            return self._last._replace(mode="hold", store_aligned=False)
        if self.step == 1 and t >= g.T:
            return self._enter_step2(t, m)
        if self.step == 1:
            v, w, mode, e23d, e32d = self._step1(t, m)
        else:
            v, w, mode = self._step2(t, m)
            e23d = e32d = 0.0
            if mode == "stop":
                return Command(0.0, 0.0, 0.0, 0.0, 2, "stop", 0.0, 0.0, stop=True)
        vs, ws = saturate(v, w, g.v_max, g.w_max)
        self._last = Command(vs, ws, v, w, self.step, mode, e23d, e32d)
        return self._last

    def _step1(self, t: float, m: Measured) -> tuple[float, float, str, float, float]:
        """Eqs. (12)-(18): decoupling-based SMC, or the bounded law near the singularity."""
        g = self.g
        e23d, e32d, de23d, de32d = references(t, self._e23_start, self._e32_0, g.T)
        s_c = m.e23 - e23d
        s_t = m.e32 - e32d
        a, psi2 = math.atan(m.e23 / g.alpha_e), -math.atan(m.e32 / g.alpha_e)  # phi2-psi2, psi2
        d23 = -self._distances(m)[0]  # signed: the robot is behind the target
        if abs(a) < g.T_h:
            # Bounded law (16); b from the first row of (11) with the signed d23: -sign(d23) sin(a).
            b = math.sin(a) if d23 < 0.0 else -math.sin(a)
            v = -g.k_v * sat_sign(s_t, g.boundary_px) * sat_sign(b, 0.0)
            w = -g.k_w * sat_sign(s_c, g.boundary_px)
            return v, w, "bounded", e23d, e32d
        # Decoupling-based law (15) = (13) + (14) through M_e^-1 of (11).
        u_c = de23d - g.kappa_c * sat_sign(s_c, g.boundary_px) - g.lambda_c * s_c
        u_t = de32d - g.kappa_t * sat_sign(s_t, g.boundary_px) - g.lambda_t * s_t
        c1sq, c2sq = math.cos(a) ** 2, math.cos(psi2) ** 2
        v = -d23 * c2sq / (g.alpha_e * math.sin(a)) * u_t
        w = (c1sq * u_c - c2sq * u_t) / g.alpha_e
        return v, w, "decoupling", e23d, e32d

    def _distances(self, m: Measured) -> tuple[float, float]:
        """|d23_e|, |d12_e|: the constant beliefs, or with ``distances = "triangle"`` the belief
        ``d23_e`` of the initial distance |C1 C3| scaled by the triangle's ratios (law of sines)."""
        g = self.g
        if g.distances == "triangle":
            r = triangle_ratios(self._e13, self._e31, m.e12, m.e32, g.alpha_e)
            if r is not None:
                self._d_last = (max(g.d23_e * r[0], g.d_min), max(g.d23_e * r[1], g.d_min))
            return self._d_last  # the initial belief until the triangle opens
        return g.d23_e, g.d12_e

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

    def _step2(self, t: float, m: Measured) -> tuple[float, float, str]:
        """Eqs. (19)-(22): depth correction with drift compensation."""
        g = self.g
        xi12 = m.e12 - self._e13
        self._xi0 += xi12 * (t - self._t_prev)
        self._t_prev = t
        xi21 = m.e21 - self._e31
        depth_done = abs(xi12) < g.stop_px
        # Rotational law (22): e23 while it is usable, then the aligned image I2ar (latched).
        # final_heading = "e21" uses xi21 = e21 - e31 instead of e22ar: zero at the target only
        # with phi2 = 0, from the long, well-conditioned I1-I2 baseline; it also takes over once the
        # depth is reached, and the stop then waits for the heading too.
        if not self._use_ar and (not math.isfinite(m.e23) or abs(m.e23) > g.e23_switch_px
                                 or (depth_done and g.final_heading == "e21")):
            self._use_ar = g.final_heading == "e21" or math.isfinite(m.e22ar)
        if depth_done and (g.final_heading != "e21" or (self._use_ar and abs(xi21) < g.stop_heading_px)):
            return 0.0, 0.0, "stop"
        s = g.k0 * self._xi0 + xi12
        a1 = math.atan(m.e12 / g.alpha_e)  # phi1 - psi12
        a2 = math.atan(m.e21 / g.alpha_e)  # phi2 - psi12
        d12 = -self._distances(m)[1]  # signed: C1 is behind C2
        v = d12 * math.cos(a1) ** 2 / (g.alpha_e * math.sin(a2)) * (
            -g.k0 * xi12 - g.k1 * sat_sign(s, g.boundary_px))
        if g.anti_windup and abs(v) > g.v_max:
            # Saturated: the equivalent control of (21) is not applied, so integrating xi12 would
            # drive s away from 0 (windup) and leave xi12 parked near -k1/k0 sign(s) for as long as
            # s takes to come back. Keep the state on the surface s = 0 instead.
            self._xi0 = -xi12 / g.k0
        if not self._use_ar:
            e_rot, mode = m.e23, "depth_e23"
        elif g.final_heading == "e21":
            e_rot, mode = xi21, "depth_e21"
        else:
            e_rot, mode = m.e22ar, "depth_e22ar"
        w = -g.k_w * sat_sign(e_rot, g.boundary_px) if math.isfinite(e_rot) else 0.0
        return v, w, mode
