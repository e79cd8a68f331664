"""The search turn (``controller.search``): a start whose view shares too few features with the
target image I3 turns on the spot until it does, then the law starts there.

Each control period of the search is one row of log.csv in mode ``search``: v = 0, the turn's w,
no epipoles (``n23``: the features the view shares with I3, ``Sensing.view``). The turn is at
``SEARCH_DEG_S`` (within ``controller.w_max_deg``), in one direction chosen from the start's image
alone, never from the true pose (the law sees only images): toward the side where the start's view
holds the features it shares with I3 (turning toward image +x is w < 0, design.md), and with none,
the fixed sign w < 0. A start that sees too little of the target, or sees it but cannot start from
it (``Failure.DEGENERATE_GEOMETRY``: the target at the edge of the view), searches. The search ends
once the view shares enough features (``TargetView.enough``) and their mean has come to the image
centre in the turn's direction (I1 holds the target's view, not its edge): the sensing takes I1
there (``Sensing.start_here``) and the law's clock starts at that period (step 1's T counts from
it). After a whole turn (commanded, plus the latency) without it, the run ends
``target_not_found``.
"""

from __future__ import annotations

import math

from epivs_mj.config.scenario import Scenario
from epivs_mj.laws.command import Command
from epivs_mj.sensing.reading import TargetView

#: The search turn's rate (deg/s), at most ``controller.w_max_deg``: 3 deg a frame at 10 Hz (about
#: 30 px at alpha = 600), so that the target's corners are seen within a frame or two of entering
#: the view, and a whole turn takes 12 s.
SEARCH_DEG_S = 30.0
#: The search ends once the shared features' mean lies no more than this fraction of the image
#: width ahead of its centre in the turn's direction (0: at the centre).
AHEAD_FRACTION = 0.0


#: The time after T_s that a run is given for step 2 (s): the paper's margin (Fig. 8: T = 32 s
#: in 40 s), which a user's duration_s = T_s + 8 keeps only without a search before the law.
STEP2_MARGIN_S = 8.0


def duration_note(scn: Scenario, t: float) -> str | None:
    """A note when the search, ended at ``t`` (s), leaves less than ``controller.T_s`` plus
    ``STEP2_MARGIN_S`` of ``duration_s`` for the law: step 1's T counts from the search's end."""
    need = t + scn.controller.T_s + STEP2_MARGIN_S
    if t <= 0.0 or scn.duration_s >= need:
        return None
    return (f"the search turn took {t:.1f} s, and step 1's T_s = "
            f"{scn.controller.T_s:g} s counts from its end: duration_s = {scn.duration_s:g} s leaves "
            f"{scn.duration_s - t:.1f} s for both steps; give duration_s >= {math.ceil(need):.0f} s")


def searches(scn: Scenario) -> bool:
    """Whether a start that does not see the target searches for it: ``controller.search``, on a
    single target (a route's keys are taught from where it starts)."""
    return bool(scn.controller.search) and not scn.route.active


class Search:
    """The state of a search turn that starts from the view ``first`` (not enough of I3 in it)."""

    def __init__(self, scn: Scenario, first: TargetView):
        rate = math.radians(min(SEARCH_DEG_S, scn.controller.w_max_deg))
        side = first.side_px
        # features at image +x lie to the robot's right: w < 0 turns toward them; none: w < 0
        self.w = rate if math.isfinite(side) and side < 0.0 else -rate
        period = 1.0 / scn.camera.rate_hz
        turn_s = 2.0 * math.pi / rate + scn.camera.latency_s
        self.max_periods = math.ceil(turn_s / period - 1e-9) + 1
        self.ahead_px = AHEAD_FRACTION * scn.camera.width
        self.periods = 0
        self.first = first

    def found(self, view: TargetView) -> bool:
        """Whether ``view`` holds the target's: enough shared features, not far ahead of the
        centre in the turn's direction."""
        ahead = -math.copysign(1.0, self.w) * view.side_px
        return view.enough and ahead <= self.ahead_px

    def exhausted(self) -> bool:
        """A whole turn (commanded, with the latency) and no target's view."""
        return self.periods >= self.max_periods

    def command(self) -> Command:
        """The period's turn on the spot (one more period of the search)."""
        self.periods += 1
        return Command(0.0, self.w, 0.0, self.w, 0, "search", math.nan, math.nan)

    def message(self) -> str:
        """Why the run ends ``target_not_found``."""
        return (f"a whole turn on the spot ({self.periods} periods at "
                f"{math.degrees(abs(self.w)):g} deg/s) found no view that shares enough features with "
                "the target image")
