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
from typing import NamedTuple

from epivs_mj.config.gains import Gains
from epivs_mj.config.schema import AUTO
from epivs_mj.laws.arrival import NOISE_WINDOW, px_per_m, reached
from epivs_mj.laws.command import Command, saturate, saturate_wheels
from epivs_mj.laws.distances import (
    D_MIN,
    PATH_RATIO,
    path_scale,
    scene_depth,
    triangle_ratios,
    zoom_depth,
)
from epivs_mj.laws.references import (
    depth_exponent,
    e23_reference_start,
    needed_T,
    reference_speed,
    references,
    sat_sign,
)


class AlignedStartError(ValueError):
    """The start is on the target's optical axis (e31 ~ 0): depth is not observable."""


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


class EpipolarSMC:
    """The two-step sliding-mode controller of the paper (eqs. 12-22)."""

    def __init__(self, gains: Gains):
        for name in ("threshold_rad", "boundary_px", "k0"):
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
                                              g.escape_ratio, math.radians(g.mirror_max_deg))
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
        self._last = Command.halt(1, "hold")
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
        self.notes: list[str] = []  # one-line notes for the user (Law.notes)
        self._k = depth_exponent(self._e23_start, e32_0, g.alpha_e)
        self._t_end = math.inf  # the governed step 1 ends by this time (governor_margin)
        if check:
            self._plan(0.0)

    def _plan(self, t: float) -> None:
        """The time step 1 ends by, max((1 + ``governor_margin``) T, ``needed_T``) for the believed
        |C1 C3|; a note when the references (18) need more than T (at the start, or at ``t`` when
        ``distance_scale`` raised the distance)."""
        g = self.g
        if not (g.governor and g.governor_margin > 0.0):
            return  # the paper's clock: step 1 ends at T, whatever the references need
        need = needed_T(self._d13, self._k, g.v_max, g.accel_max)
        self._t_end = max((1.0 + g.governor_margin) * g.T, need)
        if need > g.T and math.isfinite(need):
            end = f", step 1 ends by {self._t_end:.1f} s" if math.isfinite(self._t_end) else ""
            self.notes.append(f"at t = {t:.1f} s: controller.T_s = {g.T:g} s is short for a believed "
                              f"|C1 C3| of {self._d13:.2f} m: the references (18) need T_s >= "
                              f"{math.ceil(need):.0f} s within v_max, accel_max{end}")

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
                return Command.stopped(2)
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
            clock = self._clock + self._rate * (t - self._t_clock)
            left = self._t_end - self._t_clock  # governor_margin: the clock reaches T by _t_end
            if math.isfinite(left):
                late = max(0.0, self._t_end - t) / left if left > 0.0 else 0.0
                clock = max(clock, self.g.T - (self.g.T - self._clock) * late)
            self._clock, self._t_clock = clock, t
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
        gain = -d23 * c2sq / (g.alpha_e * sin_a) if sin_a != 0.0 else math.inf  # (15): v per u_t
        v = gain * u_t if sin_a != 0.0 else math.copysign(math.inf, u_t)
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
            if g.band_speed == "references":  # the pace of the references, not a fixed k_v
                k_v = min(g.v_max, max(g.k_v, reference_speed(d23, psi2, e23d, de32d, g.alpha_e)))
            elif self._d13 > g.d23_m and g.band_rate > 0.0 and abs(s_t) > g.boundary_px:
                # Inside the band e32 cannot move: the robot drives along the line to C3, at a
                # speed that scales with the believed distance (Gains.band_rate).
                k_v = min(g.v_max, max(g.k_v, g.band_rate * abs(d23)))
            v = -k_v * sat_sign(s_t, g.boundary_px) * sat_sign(b, 0.0)
            w = -g.k_w * sat_sign(s_c, g.boundary_px)
            return v, w, "bounded", e23d, e32d
        if g.saturation == "wheels":
            # w for the v the robot can give: from e23' = M11 v + M12 w = u_c of (10), which is
            # (15)'s w when v is not clipped, and still tracks e23 when it is.
            # A v far beyond reach is applied scaled by 2 v_max over the v that the references
            # and the switched term ask for (v_ff, without the proportional term): near the
            # singularity of (11) that is large, and the robot drives the slower along the line
            # to C3 while w turns it out of the band. A robot that lags its e32 reference far
            # from the singularity drives at v_max to catch up (scaled by the whole v, the lag
            # itself made it crawl).
            u_ff = de32d - g.kappa_t * sat_sign(s_t, g.boundary_px)
            v_ff = abs(gain * u_ff) if sin_a != 0.0 else math.inf
            v_ok = max(-g.v_max, min(g.v_max, v)) * min(1.0, 2.0 * g.v_max / max(v_ff, 1e-12)) if v else 0.0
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
                if self._d13 > g.d23_m:
                    self._plan(self._t_now)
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
            per_m = px_per_m(g.alpha_e, a1, a2, d12)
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
        near = abs(xi12) < g.heading_switch_m * px_per_m(g.alpha_e, a1, a2, d12)  # within that depth
        if not self._use_ar and (self._e23_off >= g.e23_switch_periods
                                 or ((depth_done or trimming or near) and g.final_heading == "e21")):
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
        k_w = g.k_w
        if mode == "depth_e21" and g.turn_rate > 0.0 and math.isfinite(xi21):
            # Gains.turn_rate: the heading error's own pace, not a fixed k_w (a turn of 90 deg at
            # 0.1 rad/s is 16 s); the error from the angles of e21 and e31, not their linearisation
            err = abs(math.atan(m.e21 / g.alpha_e) - math.atan(self._e31 / g.alpha_e))
            k_w = max(k_w, g.turn_rate * err)
        w = -k_w * sat_sign(e_rot, g.boundary_px) if math.isfinite(e_rot) else 0.0
        return v, w, mode
