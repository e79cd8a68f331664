"""Control laws behind one interface: the paper's SMC and the baselines it is compared with.

A law is pure and stateful, and knows nothing of MuJoCo or images (``laws.law.Law``):

* ``needs``: what it asks of the sensing besides the epipoles (``measures.Needs``: the measured
  pose, the I2-I3 feature scale error); the loop hands it to the sensing each period;
* ``retreats``: true for a law that backs away from the target by design (mariottini2007), for
  which the loop's divergence guard (``limits.diverge_*``) is off; ``left_workspace`` still holds;
* ``stop_message``: what metrics.json says when its stop holds;
* ``reset(e13, e31, first)``: a new run, with the constant I1-I3 epipoles and the first reading;
* ``law(t, reading) -> Command``: one control period (``laws.command.Command``: v, w, their values
  before saturation, step, mode, references, stop, store_aligned).

A route is a law over keys (``laws.route.RouteLaw``, driven by ``route.course``).

``controller.law`` picks one (``make_law``), each in a module of its own:

* ``becerra2011``: this paper (Becerra, López-Nicolás, Sagüés, T-RO 2011), ``laws.smc.EpipolarSMC``;
* ``becerra2008``: the two-view SMC of ref. [20] (Becerra, Sagüés, IROS 2008): alignment only;
* ``mariottini2007``: ref. [7] (Mariottini, Oriolo, Prattichizzo, T-RO 2007): rotation, epipole
  zeroing by input-output linearization, feature-based depth step without rotation;
* ``pbvs``: position-based, the measured pose into the polar-coordinate regulator of Aicardi et
  al. (1995).

A law that cannot use a period's reading returns mode ``hold`` (the loop stops after a second of
those) and ``stop = True`` once its own stop condition holds.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from epivs_mj.config.laws import LAWS
from epivs_mj.laws.command import Command
from epivs_mj.laws.law import Law
from epivs_mj.vision.measures import Needs

if TYPE_CHECKING:
    from epivs_mj.config.scenario import Scenario

__all__ = ["LAWS", "Command", "Law", "Needs", "make_law", "needs_of"]


def _module(name: str):
    if name not in LAWS:
        raise ValueError(f"unknown law {name!r}; one of {', '.join(LAWS)}")
    return importlib.import_module(f"{__name__}.{name}")


def make_law(scn: Scenario) -> Law:
    """The law ``scn.controller.law`` names, with its gains from the scenario."""
    return _module(scn.controller.law).make(scn)


def needs_of(scn: Scenario) -> Needs:
    """What the scenario's law needs from the sensing (without building the law)."""
    return _module(scn.controller.law).needs(scn)
