"""What every figure panel draws on its axes besides the data: notes for missing data, legends,
the step switch and the mode changes as vertical lines.

Matplotlib is used through ``Figure`` objects and the Agg canvas, never ``pyplot``.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

from matplotlib.axes import Axes  # noqa: E402

from epivs_mj.outputs.run_log import RunLog  # noqa: E402


def note(ax: Axes, text: str) -> None:
    """A centred note in the axes (for missing data)."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=11,
            color="0.3", bbox={"boxstyle": "round", "fc": "0.95", "ec": "0.6"})


def legend(ax: Axes, loc: str = "best") -> None:
    """A small legend, only when something is labelled."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc=loc, fontsize=8)


def step_lines(r: RunLog, ax: Axes, switches: bool = False) -> None:
    """Vertical lines at the step switch (and, if asked, at the decoupling/bounded changes)."""
    if switches:
        for k, ts in enumerate(r.mode_switches()):
            ax.axvline(ts, color="0.5", ls=":", lw=0.8, label="decoupling/bounded switch" if k == 0 else None)
    t2 = r.t_step2()
    if math.isfinite(t2):
        ax.axvline(t2, color="k", ls="--", lw=1.0, label=f"step 2 ({t2:.1f} s)")
