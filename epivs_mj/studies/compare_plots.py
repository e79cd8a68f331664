"""The figures of a law comparison: the paths of every law from each start (Fig. 5) and box plots
of the per-run figures by law. matplotlib only inside the functions."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from epivs_mj.studies.compare_runs import Run, figure_values, groups


def _starts(runs: Sequence[Run]) -> list[tuple[float, float, float]]:
    return list(dict.fromkeys(r.start for r in runs))


def reference_runs(runs: Sequence[Run]) -> list[Run]:
    """The runs of one condition (the first run's) and its first seed: one per (start, group)."""
    if not runs:
        return []
    cond = runs[0].condition
    seen: dict[tuple, Run] = {}
    for r in runs:
        if r.condition == cond:
            seen.setdefault((r.start, r.group), r)
    return list(seen.values())


_STYLES = ("-", "--", "-.", ":")


def paths_figure(runs: Sequence[Run], label: str = "law"):
    """Fig. 5 for every law: one panel per start, each group's path in its colour, the target."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    ref = reference_runs(runs)
    starts = _starts(ref)
    names = list(groups(runs))
    cols = min(max(len(starts), 1), 4)
    rows = max(1, math.ceil(len(starts) / cols))
    fig = Figure(figsize=(3.6 * cols, 3.6 * rows + 0.6))
    for i, s in enumerate(starts):
        ax = fig.add_subplot(rows, cols, i + 1)
        x, z, phi = s
        arrow = 0.08 * max(math.hypot(x, z), 1.0)
        for r in ref:
            if r.start != s or not r.path:
                continue
            ok = np.isfinite(r.path["x"]) & np.isfinite(r.path["z"])
            j = names.index(r.group)
            px, pz = r.path["x"][ok], r.path["z"][ok]
            # earlier groups wider, so that paths on the same line stay visible
            ax.plot(px, pz, _STYLES[j % 4], lw=max(3.2 - 0.6 * j, 1.0), color=f"C{j % 10}", label=r.group,
                    zorder=2 + j)
            if px.size:
                ax.plot(px[-1:], pz[-1:], "x", color=f"C{j % 10}", ms=7, zorder=10)
        ax.plot([x], [z], "o", color="k", ms=4, zorder=11)
        ax.plot([x, x - arrow * math.sin(math.radians(phi))], [z, z + arrow * math.cos(math.radians(phi))],
                "-", color="k", lw=1, zorder=11)
        ax.plot([0.0, 0.0], [0.0, arrow], "-", color="r", lw=1.5, zorder=11)  # target heading: +z
        ax.plot([0.0], [arrow], "^", color="r", ms=6, zorder=11)
        ax.plot([0.0], [0.0], "*", color="r", ms=12, zorder=11)
        title = next((str(r.row.get("start.name")) for r in ref if r.start == s and r.row.get("start.name")),
                     "")
        ax.set_title(f"{title + ': ' if title else ''}({x:g}, {z:g}, {phi:.1f} deg)", fontsize=8)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    handles = [Line2D([], [], color=f"C{i % 10}", ls=_STYLES[i % 4], lw=2, label=n or "(none)")
               for i, n in enumerate(names)]
    cond = ", ".join(f"{k} = {v}" for k, v in (runs[0].condition if runs else ()))
    fig.legend(handles=handles, loc="upper center", ncol=min(len(names), 6), fontsize=8, title=label)
    fig.suptitle(cond, y=0.01, va="bottom", fontsize=8)
    return fig


#: Box-plot panels: figure key, axis label, scale.
BOX_PANELS = (("position_m", "final position error (m)", "log"),
              ("heading_deg", "final heading error (deg)", "log"),
              ("path_ratio", "path ratio", "linear"), ("reverse_m", "reverse distance (m)", "linear"),
              ("max_abs_v", "max |v| (m/s)", "linear"), ("max_abs_w", "max |w| (rad/s)", "linear"),
              ("sim_time_s", "sim time to stop (s)", "linear"))


def box_figure(runs: Sequence[Run], label: str = "law"):
    """Box plots of the per-run figures by group, one panel per figure."""
    from matplotlib.figure import Figure

    by = groups(runs)
    names = list(by)
    fig = Figure(figsize=(14.0, 6.4))
    for i, (key, ylabel, scale) in enumerate(BOX_PANELS):
        ax = fig.add_subplot(2, 4, i + 1)
        data = [figure_values(by[n], key) for n in names]
        if scale == "log":
            data = [np.maximum(d, 1e-6) for d in data]
        pos = [j for j, d in enumerate(data) if d.size]
        if pos:
            ax.boxplot([data[j] for j in pos], positions=pos, widths=0.6)
        ax.set_xticks(range(len(names)), [n or "(none)" for n in names], rotation=30, fontsize=7)
        ax.set_xlim(-0.6, len(names) - 0.4)
        if pos:
            ax.set_yscale(scale)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"per-run figures by {label}", fontsize=10)
    return fig


def save(fig, path: Path) -> Path:
    """Lay out ``fig`` and write it to ``path`` as a PNG (110 dpi)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.tight_layout(rect=(0, 0.03, 1, 0.93))
    fig.savefig(path, dpi=110)
    return path

