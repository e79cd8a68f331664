"""The two-view sliding-mode law of ref. [20] (Becerra and Sagüés, IROS 2008).

The 2011 paper extends it (sec. 1: "a robust two-view-based control law that is able to correct
orientation and lateral error but not depth"), and its step 1 is that law: the references (18) of
e23 and e32, tracked by the decoupling-based SMC (13)-(15) through the estimated inverse of the
decoupling matrix (11), or by the bounded law (16)-(17) when |phi2 - psi2| < T_h. Only I2 and I3
are used.

Past T the references are zero and the same law keeps the epipoles there; the law stops once
|e23| and |e32| are both below ``controller.becerra2008.stop_px``, or ``settle_s`` after T at the
latest (the 2011 paper ends this step at T, sec. 3.1.3; near the target e23, e32 are 0/0 and the
sign() law chatters around them without a pixel threshold ever holding): aligned with the target
(x = 0, phi = 0, the zero dynamics (9)) at whatever depth the alignment left. That depth error is
the result this baseline shows.

The law is ``EpipolarSMC.align`` (the 2011 law's step 1) with the [controller] gains, options and
profile, so it differs from ``becerra2011`` only by the missing depth step. Under the 2011
paper's profiles its distance belief is the constant |d23_e|; the robust profile's triangle
distances use I1 too.
"""

from __future__ import annotations

import math

from epivs_mj.config.gains import Gains
from epivs_mj.config.scenario import Scenario
from epivs_mj.laws.becerra2011 import measured
from epivs_mj.laws.command import Command
from epivs_mj.laws.law import Law
from epivs_mj.laws.smc import EpipolarSMC
from epivs_mj.sensing.reading import Reading
from epivs_mj.vision.measures import EPIPOLES_ONLY, Needs


class Becerra2008(Law):
    """Alignment with the target by the two-view SMC, eqs. (12)-(18) (``EpipolarSMC.align``, the
    paper's step 1); no depth correction."""

    stop_message = "the stop condition of controller.law = becerra2008 holds"

    needs: Needs = EPIPOLES_ONLY

    def __init__(self, gains: Gains, stop_px: float, settle_s: float):
        self.smc = EpipolarSMC(gains)
        self.stop_px, self.settle_s = stop_px, settle_s

    def reset(self, e13: float, e31: float, first: Reading) -> None:
        """Start from e23(0), e32(0) of the first reading (e13, e31 only pass the aligned-start
        check: the law uses two views)."""
        self.smc.reset(e13, e31, first.e23, first.e32)

    def __call__(self, t: float, r: Reading) -> Command:
        end = t >= self.smc.g.T + self.settle_s - 1e-9
        if not (math.isfinite(r.e23) and math.isfinite(r.e32)):
            return Command.stopped(1) if end else self.smc.hold()
        aligned = abs(r.e23) < self.stop_px and abs(r.e32) < self.stop_px
        if t >= self.smc.g.T and (aligned or end):
            return Command.stopped(1)
        return self.smc.align(t, measured(r))


def needs(scn: Scenario) -> Needs:
    return EPIPOLES_ONLY


def make(scn: Scenario) -> Becerra2008:
    from epivs_mj.config.scenario import gains_of

    b = scn.controller.becerra2008
    return Becerra2008(gains_of(scn), b.stop_px, b.settle_s)
