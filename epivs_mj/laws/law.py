"""The interface every control law offers the loop (``Law``), with its defaults.

A law is pure and stateful, and knows nothing of MuJoCo or images. It says what it needs of the
sensing (``needs``), how it stops (``Command.stop``) and with what message (``stop_message``),
whether it backs away from the target by design (``retreats``), and, for a law over several
targets (a route's keys, ``laws.route``), when the current target but the last is ``reached``.
A law class subclasses ``Law`` to take these defaults.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

from epivs_mj.vision.measures import EPIPOLES_ONLY, Needs

if TYPE_CHECKING:
    from epivs_mj.laws.command import Command
    from epivs_mj.sensing.reading import Reading


@runtime_checkable
class Law(Protocol):
    """A control law: ``reset`` once, then one call per control period."""

    #: What it asks of the sensing besides the epipoles this period (the loop hands it on).
    needs: Needs = EPIPOLES_ONLY
    #: It backs away from the target by design (mariottini2007): the loop's divergence guard
    #: (``limits.diverge_*``) is off for it; ``left_workspace`` still holds.
    retreats: bool = False
    #: metrics.json's message when its stop condition holds (``Command.stop``).
    stop_message: str = "the law's stop condition holds"
    #: A law over several targets: the current target, not the last, is reached this period; the
    #: run moves on to the next (``route.course``). Never true for a law of one target.
    reached: bool = False
    #: One-line notes for the user about this run's law, e.g. a T_s its references cannot keep
    #: (printed on stderr by the command and kept in metrics.json ``notes``). A law that has any
    #: gives itself a list of its own.
    notes: tuple[str, ...] | list[str] = ()

    def reset(self, e13: float, e31: float, first: Reading) -> None:
        """Start a run: constant epipoles e13, e31 (I1-I3) and the first reading (at C1)."""

    def __call__(self, t: float, reading: Reading) -> Command:
        """The command for the period starting at time ``t`` (s)."""
