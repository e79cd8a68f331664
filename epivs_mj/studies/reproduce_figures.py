"""The reproduction's combined figures at the top level of DIR: Fig. 5's paths, Fig. 7's errors
against the focal length, Fig. 8's panels and the real experiment beside its rendered analogue."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from epivs_mj.studies.reproduce_entries import cm_text, num_text
from epivs_mj.studies.reproduce_summary import Outcome, tracking_mse

#: Combined figures at the top level of DIR, by group.
FIGURES = {"fig5": "fig5_paths.png", "fig7": "fig7_focal.png", "fig8": "fig8_noise.png",
           "real": "real_experiment.png"}


def _float(v: object) -> float:
    return float(v) if isinstance(v, (int, float)) else math.nan


def _save(fig, path: Path) -> Path:
    fig.savefig(path, format="png", dpi=110)
    return path


def plot_fig5_paths(outcomes: list[Outcome], path: Path) -> Path:
    """The Fig. 5 paths on one x-z plot, with the robot at the start and the target."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    from epivs_mj.outputs.plots import glyph

    fig = Figure(figsize=(7.0, 7.5), layout="constrained")
    ax = fig.subplots()
    size = 0.35
    for k, o in enumerate(outcomes):
        d = o.data
        x, z, phi = d.col("x"), d.col("z"), d.col("phi")
        ok = np.isfinite(x) & np.isfinite(z) & np.isfinite(phi)
        if not ok.any():
            continue
        x, z, phi = x[ok], z[ok], phi[ok]
        c = f"C{k}"
        fe = o.metrics.get("final_error") or {}
        lab = f"{o.entry.name} ({cm_text(fe.get('position_m'))} cm, {num_text(fe.get('heading_deg'), 2)} deg)"
        ax.plot(x, z, "-", color=c, lw=1.6, label=lab)
        every = max(1, len(x) // 10)
        for i in range(0, len(x), every):
            ax.add_patch(Polygon(glyph(x[i], z[i], phi[i], size), closed=True, fc=c, ec="k", lw=0.4,
                                 alpha=0.45))
        ax.add_patch(Polygon(glyph(x[0], z[0], phi[0], 1.5 * size), closed=True, fc=c, ec="k", lw=0.8))
    ax.add_patch(Polygon(glyph(0.0, 0.0, 0.0, 1.5 * size), closed=True, fc="none", ec="r", lw=1.8,
                         label="target (0, 0, 0 deg)", zorder=5))
    ax.plot([0.0], [0.0], "+", color="r", ms=12, zorder=5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title("Fig. 5: paths from four initial locations (exact epipoles, unicycle)", fontsize=10)
    return _save(fig, path)


def plot_fig7_focal(outcomes: list[Outcome], path: Path) -> Path:
    """Final error and step-1 tracking error against the true focal length (believed 6 mm)."""
    from matplotlib.figure import Figure

    rows = sorted(outcomes, key=lambda o: o.scn.camera.focal_mm)
    f = np.array([o.scn.camera.focal_mm for o in rows])
    fe = [o.metrics.get("final_error") or {} for o in rows]
    pos = 100.0 * np.array([_float(d.get("position_m")) for d in fe])
    head = np.array([_float(d.get("heading_deg")) for d in fe])
    mse = np.array([tracking_mse(o.log) for o in rows]).reshape(-1, 2)
    conv = np.array([bool(o.metrics.get("converged")) for o in rows])
    believed = rows[0].scn.controller.focal_mm if rows else 6.0
    fig = Figure(figsize=(7.0, 8.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    lim_pos = 100.0 * rows[0].entry.max_position_m if rows else 1.0
    lim_head = rows[0].entry.max_heading_deg if rows else 0.5
    for ax, y, lab, lim in ((axes[0], pos, "final position error (cm)", lim_pos),
                            (axes[1], head, "final heading error (deg)", lim_head)):
        ax.plot(f, y, "-", color="C0", lw=1.0)
        ax.plot(f[conv], y[conv], "o", color="C0", label="converged")
        if (~conv).any():
            ax.plot(f[~conv], y[~conv], "X", color="C3", ms=9, label="not converged")
        ax.axhline(lim, color="C3", ls="--", lw=0.9, label=f"criterion ({lim:g})")
        ax.set_ylabel(lab)
        ax.set_ylim(bottom=0.0)
    for j, (name, c) in enumerate((("e23", "C0"), ("e32", "C1"))):
        axes[2].plot(f, mse[:, j], "o-", color=c, label=f"{name} - {name}_ref")
    axes[2].set_ylabel("step-1 MSE tracking error (px$^2$)")
    axes[2].set_xlabel("true focal length f (mm)")
    for ax in axes:
        ax.axvline(believed, color="0.4", ls=":", lw=1.0, label=f"believed f_e = {believed:g} mm")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 7: robustness to the focal length (projected points, 8-point F, "
                 "start (2, -7, 30 deg))", fontsize=10)
    return _save(fig, path)


def plot_fig8_noise(o: Outcome, path: Path) -> Path:
    """Fig. 8's panels for the noise run: path (a), state (c), e23/e32 (d), step 2 (e), velocities (f)."""
    from matplotlib.figure import Figure

    from epivs_mj.outputs import plots

    r = plots.RunLog(o.run_dir)
    fig = Figure(figsize=(17.0, 10.5), layout="constrained")
    top, bottom = fig.subfigures(2, 1)
    sa, sc, sd = top.subfigures(1, 3)
    se, sf, sn = bottom.subfigures(1, 3)
    panels = (
        (sa, 1, "(a) robot trajectory", lambda a: plots.plot_path(r, a[0])),
        (sc, 3, "(c) state", lambda a: plots.plot_state(r, a)),
        (sd, 2, "(d) epipoles e23, e32", lambda a: plots.plot_epipoles_step1(r, a)),
        (se, 3, "(e) step-2 epipoles", lambda a: plots.plot_epipoles_step2(r, a)),
        (sf, 2, "(f) velocities", lambda a: plots.plot_velocities(r, a)),
    )
    for sub, n, title, draw in panels:
        axes = list(np.atleast_1d(sub.subplots(n, 1, sharex=n > 1)))
        draw(axes)
        sub.suptitle(title, fontsize=10)
    ax = sn.subplots()
    ax.set_axis_off()
    m = o.metrics
    fe = m.get("final_error") or {}
    text = "\n".join([
        f"{o.entry.name}: {m.get('stop_reason')}",
        f"noise {o.scn.camera.noise_px:g} px, {o.scn.camera.rate_hz:g} Hz, T = {o.scn.controller.T_s:g} s",
        f"final position error {cm_text(fe.get('position_m'))} cm",
        f"final heading error {num_text(fe.get('heading_deg'), 3)} deg",
        f"sim time {num_text(m.get('sim_time_s'), 2)} s",
        f"statement met: {'yes' if o.met else 'no'}",
        "(b), the image points, is not logged",
    ])
    ax.text(0.05, 0.6, text, transform=ax.transAxes, va="center", fontsize=11, family="monospace")
    fig.suptitle("Fig. 8: image noise 0.5 px, start (-6, -16, -10 deg)", fontsize=11)
    return _save(fig, path)


def plot_real(outcomes: list[Outcome], path: Path) -> Path:
    """The real experiment's settings (ideal) and the rendered MuJoCo analogue: paths and distance."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12.0, 5.0), layout="constrained")
    a0, a1 = fig.subplots(1, 2)
    for k, o in enumerate(outcomes):
        d = o.data
        x, z, t = d.col("x"), d.col("z"), d.col("t")
        c = f"C{k}"
        lab = f"{o.entry.name} ({o.scn.sensing}/{o.scn.plant})"
        a0.plot(x, z, "-", color=c, lw=1.5, label=lab)
        a0.plot(x[:1], z[:1], "o", color=c)
        a1.plot(t, 100.0 * np.hypot(x, z), "-", color=c, label=lab)
        t2 = o.metrics.get("t_step2_s")
        if isinstance(t2, (int, float)):
            a1.axvline(t2, color=c, ls=":", lw=0.9, label=f"step 2 ({t2:.1f} s)")
    a0.plot([0.0], [0.0], "r+", ms=12, label="target")
    a0.set_aspect("equal", adjustable="datalim")
    a0.set_xlabel("x (m)")
    a0.set_ylabel("z (m)")
    a1.axhline(5.0, color="C3", ls="--", lw=0.9, label="paper: < 5 cm")
    a1.set_yscale("log")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("distance to the target (cm)")
    for ax in (a0, a1):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Sec. 5.2, Fig. 9: the real experiment's settings (ideal) and the rendered MuJoCo analogue",
                 fontsize=10)
    return _save(fig, path)


def combined_figures(outcomes: list[Outcome], out: Path) -> list[Path]:
    """The top-level figures of the groups that ran (a figure that fails is left out, with a warning)."""
    by: dict[str, list[Outcome]] = {}
    for o in outcomes:
        if o.log:
            by.setdefault(o.entry.group, []).append(o)
    makers: dict[str, Callable[[list[Outcome], Path], Path]] = {
        "fig5": plot_fig5_paths, "fig7": plot_fig7_focal,
        "fig8": lambda os_, p: plot_fig8_noise(os_[0], p), "real": plot_real,
    }
    written = []
    for group, name in FIGURES.items():
        if group not in by:
            continue
        try:
            written.append(makers[group](by[group], out / name))
        except Exception as exc:  # noqa: BLE001 - the table matters more than one figure
            print(f"epivs-mj: warning: {name} not written: {type(exc).__name__}: {exc}", file=sys.stderr)
    return written
