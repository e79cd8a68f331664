"""The route law: a route repeated key by key with the three-view law (``epivs_mj.route.teach``).

Repeat (``RouteLaw``), key by key: segment k uses I1 = the image where the segment began and
I3 = key k. Each period measures the current image against the key's by the least-squares fit
p2 = (1 + zoom23) p3 + (shift23, v) of their matched points (``measures.zoom_shift``): zoom23 is
negative behind the key and zero at it; shift23 is about alpha times the heading difference, plus
the parallax of a lateral offset.

* *Step 1* of the law (eqs. 12-18, T = ``route.segment_T_s``, the belief d23_m = d12_m = the
  teach's odometry to the key, else ``route.key_spacing_m``) puts the robot on the key's optical
  axis facing it; skipped when it already lies within ``route.axis_deg`` of that axis (a heading
  offset is the turn's), or when the teach drove less than ``route.step1_min_m`` to the key (the
  keys of a turn, a few cm apart, where the epipoles of so short a baseline jump about).
* *Turn*: the key's view turned more than ``route.turn_deg`` from the current one after step 1:
  the robot turns on the spot, w = -``k_heading`` atan(shift23 / alpha), down to half of it. A
  key taken where the robot stands (no parallax between the current image and the key: a turn on
  the spot of the teach, or the end of step 1 at the key's position) turns all the way, to
  within ``AT_KEY_DEG``.
* *Approach*: v = ``approach_mps`` sat(-zoom23 / ``approach_scale``); w = -``k_heading``
  atan(e23 / alpha) toward the key's position while the key is far (zoom23 < -``NEAR_ZOOM``,
  ``route.steer = "epipole"``), else toward its view as in the turn.
* A key but the last is *reached*, and the robot moves on to the next without stopping, once the
  approach runs and zoom23 > -``route.switch_scale`` (about that fraction of the scene's depth
  before the key, or past it), or the current image and the key have no parallax
  (``Reading.no_parallax23``: a homography explains the pair; the robot stands where the key was
  taken), and its view is turned to the key's within ``AT_KEY_DEG`` (else it turns there first,
  on the spot: the next key's view then overlaps the current one as it did in the teach).
* The last key stops once |zoom23| < ``route.stop_scale`` and |atan(shift23 / alpha)| <
  ``route.stop_deg`` for ``controller.stop_periods`` periods. With ``route.final = "law"`` it gets
  the paper's whole law instead (steps 1 and 2, eqs. 12-22, and its stop) when the segment's I1
  is off the key's axis (|e31| >= ``controller.aligned_tol_px``).
"""

from __future__ import annotations

import math
from dataclasses import replace

from epivs_mj.config.gains import Gains
from epivs_mj.laws.becerra2011 import measured
from epivs_mj.laws.command import Command
from epivs_mj.laws.distances import D_MIN
from epivs_mj.laws.law import Law
from epivs_mj.laws.smc import EpipolarSMC
from epivs_mj.sensing.reading import Reading
from epivs_mj.vision.measures import Needs

#: The approach steers toward a key's position (``route.steer = "epipole"``) while zoom23 is
#: below minus this (the key about a tenth of the scene's depth away, or farther).
NEAR_ZOOM = 0.04

#: A key taken where the robot stands (no parallax) is reached once the turn to its view is within
#: this (deg).
AT_KEY_DEG = 1.0


class RouteLaw(Law):
    """The route's rule, key by key (the module's docstring); ``begin`` each segment, then one
    call per period. ``reached`` turns true in the period a key but the last is reached (the last
    key's arrival is the command's ``stop``)."""

    needs = Needs(scale=True)

    def __init__(self, gains: Gains, spec, n_keys: int = 1):
        self.spec = spec
        self.stop_message = f"the last of {n_keys} keys reached"
        self.gains = replace(gains, d23_m=spec.key_spacing_m, d12_m=spec.key_spacing_m)
        self.seg_gains = replace(self.gains, T_s=spec.segment_T_s)
        self.smc = EpipolarSMC(self.seg_gains)
        self.phase = "approach"
        self.last = False
        self.reached = False
        self._t0 = 0.0
        self._still = 0
        self._cmd = Command.halt(2, "hold")

    def begin(self, t: float, e13: float, e31: float, first: Reading, last: bool,
              odometry_m: float = math.nan) -> None:
        """Start a segment at time ``t`` toward a key (``last``: the route's last key;
        ``odometry_m``: how far the teach drove to it from the key before)."""
        sp = self.spec
        known = math.isfinite(odometry_m) and odometry_m >= 0.0
        d = max(odometry_m, D_MIN) if known else sp.key_spacing_m
        self.gains = replace(self.gains, d23_m=d, d12_m=d)
        self.seg_gains = replace(self.seg_gains, d23_m=d, d12_m=d)
        g = self.gains
        self.last, self.reached, self._t0, self._still = last, False, t, 0
        if not (math.isfinite(e13) and math.isfinite(e31)) or first.no_parallax23:
            self.phase = "at_key"  # the key was taken where the robot stands: a turn is left
            return
        if last and self.spec.final == "law" and abs(e31) >= g.aligned_tol_px:
            self.smc = EpipolarSMC(g)
            self.smc.reset(e13, e31, first.e23, first.e32)
            self.phase = "law"
            return
        on_axis = math.isfinite(first.e32) and abs(math.degrees(math.atan(
            first.e32 / g.alpha_e))) <= self.spec.axis_deg  # a heading offset: the turn's job
        near = known and odometry_m < sp.step1_min_m  # a key of a turn: the epipoles of so short
        if on_axis or near:  # a baseline jump about, and the turn and the approach serve
            self.phase = self._after_step1(first)
        else:
            self.smc = EpipolarSMC(self.seg_gains)
            self.smc.reset(e13, e31, first.e23, first.e32, check=False)
            self.phase = "step1"

    def reset(self, e13: float, e31: float, first: Reading) -> None:
        """``laws.Law.reset``: a one-key route from time 0."""
        self.begin(0.0, e13, e31, first, last=True)

    def _angle(self, r: Reading) -> float:
        """atan(shift23 / alpha) (deg): how far the key's view is turned from the current one."""
        return math.degrees(math.atan(r.shift23 / self.gains.alpha_e)) if math.isfinite(
            r.shift23) else 0.0

    def _after_step1(self, r: Reading) -> str:
        return "turn" if abs(self._angle(r)) > self.spec.turn_deg else "approach"

    def _hold(self) -> Command:
        self._cmd = self._cmd._replace(v=self._cmd.v * self.gains.hold_decay,
                                       w=self._cmd.w * self.gains.hold_decay, mode="hold")
        return self._cmd

    def __call__(self, t: float, r: Reading) -> Command:
        if self.phase == "law":
            return self.smc(t - self._t0, measured(r))
        if self.phase == "step1":
            if not (math.isfinite(r.e23) and math.isfinite(r.e32)):
                if not r.no_parallax23:
                    return self._hold()
                self.phase = "at_key"  # at the key's position: the turn is left
            else:
                cmd = self.smc(t - self._t0, measured(r))
                ended = cmd.mode == "hold" and t - self._t0 >= self.seg_gains.T_s
                if self.smc.step == 1 and not ended:  # (past T the law waits for e12: not here)
                    self._cmd = cmd
                    return cmd
                self.phase = self._after_step1(r)  # step 1 done (T, or I2-I3 without parallax)
        sp, g = self.spec, self.gains
        if not (math.isfinite(r.zoom23) and math.isfinite(r.shift23)):
            return self._hold()
        angle = self._angle(r)
        w = -sp.k_heading * math.radians(angle)
        if self.phase == "turn" and abs(angle) <= 0.5 * sp.turn_deg:
            self.phase = "approach"
        if self.phase == "approach" and r.no_parallax23 and not self.last:
            self.phase = "at_key"  # where the key was taken: only its turn is left
        if self.phase == "at_key":  # turn on the spot all the way to the key's view
            if abs(angle) > AT_KEY_DEG:
                self._cmd = Command(0.0, max(-g.w_max, min(g.w_max, w)), 0.0, w, 2, "turn", 0.0, 0.0)
                return self._cmd
            if not self.last:
                self.reached = True
                self._cmd = Command.halt(2, "turn")
                return self._cmd
            self.phase = "approach"
        if (self.phase == "approach" and sp.steer == "epipole" and math.isfinite(r.e23)
                and r.zoom23 < -NEAR_ZOOM):
            w = -sp.k_heading * math.atan(r.e23 / g.alpha_e)
        if self.last:
            done = abs(r.zoom23) < sp.stop_scale and abs(angle) < sp.stop_deg
            self._still = self._still + 1 if done else 0
            if self._still >= g.stop_periods:
                return Command.stopped(2)
        elif self.phase == "approach" and r.zoom23 > -sp.switch_scale:
            if abs(angle) <= AT_KEY_DEG:
                self.reached = True
            else:  # at the key's depth: turn to its view, so the next key's view overlaps as taught
                self.phase = "at_key"
                return self(t, r)
        v = 0.0 if self.phase == "turn" else sp.approach_mps * max(
            -1.0, min(1.0, -r.zoom23 / sp.approach_scale))
        cmd = Command(max(-g.v_max, min(g.v_max, v)), max(-g.w_max, min(g.w_max, w)), v, w, 2,
                      self.phase, 0.0, 0.0)
        self._cmd = cmd
        return cmd
