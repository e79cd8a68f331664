"""Figure panels of the measured epipoles: step 1's e23 and e32 with their references (Fig. 8d) and
step 2's e12 - e13, e21 - e31 and e22ar (Fig. 8e), with y limits that survive a few wild values."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.axes import Axes

from epivs_mj.outputs.plot_axes import legend, note, step_lines
from epivs_mj.outputs.run_log import RunLog, has_values


def _robust_ylim(ax: Axes, ref: np.ndarray, data: np.ndarray) -> None:
    """Limit y to ``ref``'s range (with margin) when ``data`` blows far out of it; say so."""
    ref = ref[np.isfinite(ref)]
    data = data[np.isfinite(data)]
    if ref.size == 0 or data.size == 0:
        return
    lo, hi = float(ref.min()), float(ref.max())
    pad = 0.2 * max(hi - lo, 1.0)
    if data.min() < lo - 3 * pad or data.max() > hi + 3 * pad:
        ax.set_ylim(lo - pad, hi + pad)
        ax.text(0.99, 0.02, "y clipped (step-2 values leave the range)", transform=ax.transAxes,
                ha="right", va="bottom", fontsize=7, color="0.3")


def plot_epipoles_step1(r: RunLog, axes: list[Axes]) -> None:
    """e23 and e32 with their references, step switch and mode changes (Fig. 8d)."""
    step = r.c("step")
    s1 = step == 1
    for ax, name in zip(axes, ("e23", "e32"), strict=True):
        y, ref = r.c(name), r.c(name + "_ref")
        ref = np.where(s1, ref, math.nan)
        if has_values(y):
            ax.plot(r.t, y, color="C0", lw=1.2, label=name)
        if has_values(ref):
            ax.plot(r.t, ref, color="C3", ls="--", lw=1.0, label=f"{name}_ref (step 1)")
        if not has_values(y) and not has_values(ref):
            note(ax, f"{name} never measured")
        _robust_ylim(ax, np.concatenate([y[s1], ref[s1]]), y)
        step_lines(r, ax, switches=True)
        ax.set_ylabel(f"{name} (px)")
        ax.grid(True, alpha=0.3)
        legend(ax)
    axes[-1].set_xlabel("t (s)")


def _clip_outliers(ax: Axes, y: np.ndarray) -> None:
    """Limit y to the bulk of the data when a few short-baseline spikes would flatten the rest; say so."""
    a = np.abs(y[np.isfinite(y)])
    if a.size < 10:
        return
    bulk = max(float(np.median(a)), 1e-9)
    if a.max() > 30.0 * bulk:
        lim = 5.0 * bulk
        ax.set_ylim(-lim, lim)
        ax.text(0.99, 0.02, f"y clipped to +-{lim:.3g} px ({int((a > lim).sum())} outliers)",
                transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="0.3")


def plot_epipoles_step2(r: RunLog, axes: list[Axes]) -> None:
    """e12 - e13, e21 - e31 and e22ar over step 2 (Fig. 8e)."""
    s2 = r.c("step") == 2
    if not s2.any():
        for ax in axes:
            ax.set_axis_off()
        note(axes[1], "no step 2: the run never reached the depth correction")
        return
    t = r.t[s2]
    series = (
        ("e12 - e13", r.c("e12")[s2] - r.c("e13")[s2]),
        ("e21 - e31", r.c("e21")[s2] - r.c("e31")[s2]),
        ("e22ar", r.c("e22ar")[s2]),
    )
    mode = r.mode[s2]
    for ax, (lab, y) in zip(axes, series, strict=True):
        if has_values(y):
            ax.plot(t, y, color="C0", lw=1.2, label=lab)
            _clip_outliers(ax, y)
        else:
            note(ax, f"{lab}: not measured")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ch = np.flatnonzero(mode[1:] != mode[:-1])
        for k, i in enumerate(ch):
            ax.axvline(t[i + 1], color="0.5", ls=":", lw=0.8,
                       label=f"-> {mode[i + 1]}" if k < 3 else None)
        ax.set_ylabel(f"{lab} (px)")
        ax.grid(True, alpha=0.3)
        legend(ax)
    axes[-1].set_xlabel("t (s)")
