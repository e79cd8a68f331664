"""Figure panels of the robot's motion against time: the state x, z, phi (Fig. 6a) and the
velocities v, w with the unsaturated commands (Fig. 6b)."""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes

from epivs_mj.outputs.plot_axes import legend, note, step_lines
from epivs_mj.outputs.run_log import RunLog, has_values


def plot_state(r: RunLog, axes: list[Axes]) -> None:
    """x, z (m) and phi (deg) against t (Fig. 6a)."""
    t = r.t_all()
    x, z, phi = r.pose_all()
    for ax, y, lab in zip(axes, (x, z, np.degrees(phi)), ("x (m)", "z (m)", "phi (deg)"), strict=True):
        if has_values(y):
            ax.plot(t, y, color="C0")
        else:
            note(ax, f"no {lab.split()[0]} logged")
        ax.axhline(0.0, color="0.6", lw=0.6)
        step_lines(r, ax)
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t (s)")


def plot_velocities(r: RunLog, axes: list[Axes]) -> None:
    """v and w against t with the unsaturated commands lightly (Fig. 6b)."""
    t = r.t
    for ax, name, unit in ((axes[0], "v", "m/s"), (axes[1], "w", "rad/s")):
        y, raw = r.c(name), r.c(name + "_raw")
        if has_values(raw):
            ax.plot(t, raw, color="C1", lw=0.8, alpha=0.35, label=f"{name}_raw (unsaturated)")
        if has_values(y):
            ax.plot(t, y, color="C0", lw=1.2, label=f"{name} (commanded)")
        else:
            note(ax, f"no {name} logged")
        if has_values(raw) and has_values(y):
            lo, hi = np.nanmin(y), np.nanmax(y)
            pad = 0.25 * max(hi - lo, 1e-6)
            if np.nanmax(np.abs(raw)) > 3.0 * max(abs(lo), abs(hi), 1e-9):
                ax.set_ylim(lo - pad, hi + pad)
                ax.text(0.99, 0.02, "raw clipped to the saturated range", transform=ax.transAxes,
                        ha="right", va="bottom", fontsize=7, color="C1")
        step_lines(r, ax)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
        legend(ax)
    axes[-1].set_xlabel("t (s)")
