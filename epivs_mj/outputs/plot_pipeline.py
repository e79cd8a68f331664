"""Figure panels of the sensing pipeline's work: correspondences and inliers per image pair, and
the wall-clock cost of each stage per control period (``timing.csv``)."""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes

from epivs_mj.outputs.plot_axes import legend, note, step_lines
from epivs_mj.outputs.run_log import RunLog, column, has_values


def plot_features(r: RunLog, ax: Axes) -> None:
    """Correspondences and inliers per image pair against t."""
    any_data = False
    for k, pair in enumerate(("12", "23", "22ar")):
        n, inl = r.c("n" + pair), r.c("inliers" + pair)
        if has_values(n) and np.nanmax(n) > 0:
            ax.plot(r.t, n, color=f"C{k}", lw=1.2, label=f"n{pair}")
            any_data = True
        if has_values(inl) and np.nanmax(inl) > 0:
            ax.plot(r.t, inl, color=f"C{k}", lw=0.9, ls="--", alpha=0.8, label=f"inliers{pair}")
            any_data = True
    if not any_data:
        note(ax, "no feature counts (exact sensing)")
        if has_values(r.t):
            ax.set_xlim(float(np.nanmin(r.t)), max(float(np.nanmax(r.t)), float(np.nanmin(r.t)) + 1e-3))
    else:
        legend(ax)
    step_lines(r, ax)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("count")
    ax.grid(True, alpha=0.3)


def plot_timing(r: RunLog, ax: Axes) -> None:
    """Wall-clock stage costs per control period (stacked)."""
    tm = r.timing
    n = len(tm.get("t", ()))
    stages = [k for k in tm if k.endswith("_ms")]
    if n == 0 or not stages:
        note(ax, "no timing.csv")
        return
    t = column(tm, "t", n)
    ys = [np.nan_to_num(column(tm, k, n)) for k in stages]
    total = np.sum(ys, axis=0)
    labels = [f"{k[:-3]} (mean {y.mean():.2f} ms)" for k, y in zip(stages, ys, strict=True)]
    ax.stackplot(t, ys, labels=labels, alpha=0.8)
    ax.plot(t, total, color="k", lw=0.6, label=f"total (mean {total.mean():.2f}, max {total.max():.2f} ms)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("wall time per period (ms)")
    ax.grid(True, alpha=0.3)
    legend(ax, "upper right")
