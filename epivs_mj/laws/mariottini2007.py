"""The epipole-based law of ref. [7]: Mariottini, Oriolo and Prattichizzo, "Image-based visual
servoing for nonholonomic mobile robots using epipolar geometry", IEEE T-RO 23(1), 2007, in the
three sequential steps of its ICRA version ("Epipole-based visual servoing for nonholonomic mobile
robots") as restated by Xu et al. (J. Applied Mathematics 2014, "Three-step epipolar-based visual
servoing for nonholonomic robot with FOV constraint"):

1. Rotation (v = 0): the robot turns on the spot until the current epipole e23 has the same sign
   as the target epipole e32 and rho times its size. A pure rotation leaves e32 (the position)
   unchanged and moves phi2 - psi2 = atan(e23 / alpha) one for one, so
   w = -k_rot (atan(e23 / alpha_e) - atan(rho e32 / alpha_e)) converges exponentially.
2. Epipole zeroing (input-output linearization): (v, w) = M_e^-1 u, M the epipole Jacobian (10)
   (the same kinematics the 2011 paper writes), its inverse (11) with the believed alpha_e and the
   signed belief -|d23_e| (behind the target); u tracks references e(t2) exp(-k_e (t - t2)) from
   the values at the start of the step, u = de_ref/dt - k_track (e - e_ref). With M_e = M both
   epipoles decay as exp(-k_e t), their ratio stays rho, so e23 never crosses zero (the singularity
   of (11)); the feedback keeps that ratio when d23_e is wrong (plain u = -k_e e lets the ratio
   drift to 1 as the robot backs away beyond d23_e, where phi = 0 and x can no longer change). With
   the same sign, v < 0: the robot backs away from the target while it corrects the lateral error
   (the motion the 2011 paper describes in sec. 1 and 3.2); its distance grows by about
   (e32(0) / e32_end)^(1 / rho). The step ends with |e23|, |e32| below ``align_px``: x = 0, phi = 0.
3. Depth step without rotation (w = 0), from the feature points: v = -k_t s23, s23 the scale of I2
   against I3 about the image centre (``measures.scale_error``, about z / Z3 once aligned, negative
   behind the target). It stops when |s23| < ``stop_scale``.

The structure is the sources'; the numerical gains are this project's (the material read gave no
values), listed in docs/scenarios.md. Signs are checked against finite differences of eqs. (3)-(4)
in tests/test_laws.py.
"""

from __future__ import annotations

import math

from epivs_mj.config.scenario import Mariottini2007Spec, Scenario
from epivs_mj.geometry import alpha_x
from epivs_mj.laws.command import Command, saturate
from epivs_mj.laws.law import Law
from epivs_mj.sensing.reading import Reading
from epivs_mj.vision.measures import Needs


def inverse_jacobian_command(e23: float, e32: float, ue23: float, ue32: float, alpha: float,
                             d23: float) -> tuple[float, float]:
    """(v, w) with d/dt (e23, e32) = (ue23, ue32) through M^-1 of eq. (11) (``d23`` signed)."""
    a, psi2 = math.atan(e23 / alpha), -math.atan(e32 / alpha)  # phi2 - psi2, psi2 (below eq. 6)
    c1sq, c2sq = math.cos(a) ** 2, math.cos(psi2) ** 2
    v = -d23 * c2sq / (alpha * math.sin(a)) * ue32
    w = (c1sq * ue23 - c2sq * ue32) / alpha
    return v, w


class Mariottini2007(Law):
    """Rotation, epipole zeroing, feature-based translation (ref. [7])."""

    stop_message = "the stop condition of controller.law = mariottini2007 holds"

    needs: Needs = Needs(scale=True)
    retreats = True  # step 2 backs away from the target while it corrects the lateral error

    def __init__(self, spec: Mariottini2007Spec, alpha_e: float, d23_e: float, v_max: float,
                 w_max: float):
        self.p = spec
        self.alpha_e, self.d23_e = alpha_e, d23_e
        self.v_max, self.w_max = v_max, w_max
        self.step = 1
        self._t2 = 0.0  # start of step 2
        self._e0 = (0.0, 0.0)  # e23, e32 at the start of step 2
        self._last = Command.halt(1, "hold", math.nan, math.nan)

    def reset(self, e13: float, e31: float, first: Reading) -> None:
        del e13, e31
        for name, val in (("e23", first.e23), ("e32", first.e32)):
            if not math.isfinite(val):
                raise ValueError(f"initial epipole {name} is not finite ({val})")
        self.step = 1
        self._last = Command.halt(1, "hold", math.nan, math.nan)

    def _hold(self) -> Command:
        return self._last._replace(mode="hold")

    def _out(self, v: float, w: float, mode: str, refs: tuple[float, float] = (math.nan, math.nan)
             ) -> Command:
        vs, ws = saturate(v, w, self.v_max, self.w_max)
        self._last = Command(vs, ws, v, w, self.step, mode, *refs)
        return self._last

    def __call__(self, t: float, r: Reading) -> Command:
        p, a = self.p, self.alpha_e
        if self.step == 1:
            if not (math.isfinite(r.e23) and math.isfinite(r.e32)):
                return self._hold()
            err = math.atan(r.e23 / a) - math.atan(p.rho * r.e32 / a)
            if abs(err) >= math.radians(p.rot_tol_deg):
                return self._out(0.0, -p.k_rot * err, "rotate")
            self.step, self._t2, self._e0 = 2, t, (r.e23, r.e32)
        if self.step == 2:
            if not (math.isfinite(r.e23) and math.isfinite(r.e32)):
                return self._hold()
            if max(abs(r.e23), abs(r.e32)) >= p.align_px:
                c = math.exp(-p.k_e * (t - self._t2))  # references e0 exp(-k_e t), tracked
                ref23, ref32 = self._e0[0] * c, self._e0[1] * c
                u23 = -p.k_e * ref23 - p.k_track * (r.e23 - ref23)
                u32 = -p.k_e * ref32 - p.k_track * (r.e32 - ref32)
                v, w = inverse_jacobian_command(r.e23, r.e32, u23, u32, a, -self.d23_e)
                return self._out(v, w, "align", (ref23, ref32))
            self.step = 3
        if not math.isfinite(r.scale23):
            return self._hold()
        if abs(r.scale23) < p.stop_scale:
            return Command.stopped(3, math.nan, math.nan)
        return self._out(-p.k_t * r.scale23, 0.0, "translate")


def needs(scn: Scenario) -> Needs:
    return Mariottini2007.needs


def make(scn: Scenario) -> Mariottini2007:
    c = scn.controller
    return Mariottini2007(c.mariottini2007, alpha_x(c.focal_mm, c.pixel_um), c.d23_m, c.v_max,
                          math.radians(c.w_max_deg))
