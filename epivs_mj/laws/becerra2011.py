"""This paper's law (Becerra, López-Nicolás, Sagüés, T-RO 2011, eqs. 8-22): a thin adapter.

The law itself is ``controller.EpipolarSMC``; this module maps the sensing's ``Reading`` to the
controller's ``Measured`` exactly as the loop did before the law interface (same fields, same
order), so that logs stay byte-identical; with ``depth_cue = "zoom"`` it asks the sensing for the
zoom of I2 against I3 too (``Reading.zoom23``).
"""

from __future__ import annotations

from epivs_mj.config.scenario import Scenario
from epivs_mj.laws.command import Command
from epivs_mj.laws.law import Law
from epivs_mj.laws.smc import EpipolarSMC, Measured
from epivs_mj.sensing.reading import Reading
from epivs_mj.vision.measures import EPIPOLES_ONLY, Needs

#: What ``depth_cue = "zoom"`` asks of the sensing: the zoom of I2 against I3 (``Reading.zoom23``).
ZOOM = Needs(scale=True)


def measured(r: Reading) -> Measured:
    """The controller's input from one period's reading."""
    return Measured(r.e23, r.e32, r.e12, r.e21, r.e22ar, r.no_parallax23, r.zoom23)


class Becerra2011(Law):
    """``laws.smc.EpipolarSMC`` behind the ``laws.Law`` interface."""

    stop_message = "|e12 - e13| below controller.stop_px"
    notes = property(lambda self: self.smc.notes)  # the law's own list, filled from reset on

    def __init__(self, smc: EpipolarSMC):
        self.smc = smc

    @property
    def needs(self) -> Needs:
        """The epipoles, and the I2-I3 zoom in the periods whose step 2 reads it
        (``EpipolarSMC.wants_zoom``)."""
        return ZOOM if self.smc.wants_zoom else EPIPOLES_ONLY

    def reset(self, e13: float, e31: float, first: Reading) -> None:
        """``EpipolarSMC.reset`` with e13, e31 and the first reading's e23(0), e32(0)."""
        self.smc.reset(e13, e31, first.e23, first.e32)

    def __call__(self, t: float, reading: Reading) -> Command:
        return self.smc(t, measured(reading))


def needs(scn: Scenario) -> Needs:
    """What the law may ask for in a run: the I2-I3 zoom too with ``depth_cue = "zoom"`` (exact
    sensing then keeps the scene's points)."""
    return ZOOM if scn.controller.depth_cue == "zoom" else EPIPOLES_ONLY


def make(scn: Scenario) -> Becerra2011:
    from epivs_mj.config.scenario import gains_of  # the scenario-to-Gains mapping lives with the loop

    return Becerra2011(EpipolarSMC(gains_of(scn)))
