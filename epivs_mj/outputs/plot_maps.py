"""Figure panels on the floor plan: a run's x-z path (Fig. 5) and a route run's taught and repeated
paths with its keys; ``glyph`` draws a robot as a triangle."""

from __future__ import annotations

import json
import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Polygon

from epivs_mj.outputs.plot_axes import legend, note
from epivs_mj.outputs.run_log import RunLog, column


def glyph(x: float, z: float, phi: float, size: float) -> np.ndarray:
    """Triangle vertices of a robot at (x, z) heading phi (forward = (-sin phi, cos phi))."""
    fx, fz = -math.sin(phi), math.cos(phi)
    lx, lz = fz, -fx
    tip = (x + size * fx, z + size * fz)
    back_l = (x - 0.6 * size * fx + 0.5 * size * lx, z - 0.6 * size * fz + 0.5 * size * lz)
    back_r = (x - 0.6 * size * fx - 0.5 * size * lx, z - 0.6 * size * fz - 0.5 * size * lz)
    return np.array([tip, back_l, back_r])


def _floor_axes(ax: Axes, loc: str) -> None:
    """Metre axes of equal scale, a light grid and the legend."""
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    legend(ax, loc)


def plot_path(r: RunLog, ax: Axes) -> None:
    """x-z path with robot glyphs, start and target (Fig. 5)."""
    x, z, phi = r.pose_all()
    ok = np.isfinite(x) & np.isfinite(z)
    if not ok.any():
        note(ax, "no pose logged")
        return
    xs, zs, ps = x[ok], z[ok], np.nan_to_num(phi[ok])
    ax.plot(xs, zs, "-", color="C0", lw=1.5, label="path")
    span = max(float(np.ptp(np.append(xs, 0.0))), float(np.ptp(np.append(zs, 0.0))), 0.5)
    size = 0.03 * span
    every = max(1, len(xs) // 15)
    for i in range(0, len(xs), every):
        ax.add_patch(Polygon(glyph(xs[i], zs[i], ps[i], size), closed=True, fc="C0", ec="k",
                             lw=0.5, alpha=0.6))
    ax.add_patch(Polygon(glyph(xs[0], zs[0], ps[0], 1.6 * size), closed=True, fc="C2", ec="k",
                         lw=0.8, label=f"start ({xs[0]:.2f}, {zs[0]:.2f}, {math.degrees(ps[0]):.0f} deg)"))
    ax.add_patch(Polygon(glyph(xs[-1], zs[-1], ps[-1], 1.2 * size), closed=True, fc="C1", ec="k",
                         lw=0.6, alpha=0.8, label="final", zorder=3))
    ax.add_patch(Polygon(glyph(0.0, 0.0, 0.0, 1.8 * size), closed=True, fc="none", ec="C3", lw=1.5,
                         label="target (0, 0, 0 deg)", zorder=4))
    ax.plot([0.0], [0.0], "+", color="C3", ms=10, zorder=4)
    step = column(r.all, "step", r.n_all)[ok]
    i2 = np.flatnonzero(step == 2)
    if i2.size:
        ax.plot([xs[i2[0]]], [zs[i2[0]]], "o", mfc="none", color="C4", ms=8, label="step 2 begins")
    _floor_axes(ax, "best")


def _keys(ax: Axes, keys: list[dict]) -> float:
    """The route's keys as numbered heading triangles; the triangles' size."""
    pts = np.array([[k["x_m"], k["z_m"]] for k in keys]).reshape(-1, 2)
    span = max(float(np.ptp(pts[:, 0])) if len(pts) else 1.0,
               float(np.ptp(pts[:, 1])) if len(pts) else 1.0, 1.0)
    size = 0.025 * span
    for i, k in enumerate(keys):
        ph = math.radians(k["phi_deg"])
        ax.add_patch(Polygon(glyph(k["x_m"], k["z_m"], ph, size), closed=True, fc="C3", ec="k",
                             lw=0.5, alpha=0.8, label="keys (heading)" if i == 0 else None, zorder=3))
        ax.annotate(str(k.get("index", i)), (k["x_m"], k["z_m"]), textcoords="offset points",
                    xytext=(4, 4), fontsize=7, color="C3")
    return size


def plot_route(r: RunLog, ax: Axes) -> None:
    """A route run: the taught and the repeated paths, the keys with their headings (numbered),
    and where the robot moved on to the next key."""
    try:
        doc = json.loads((r.dir / "keys" / "keys.json").read_text())
    except (OSError, ValueError):
        note(ax, "no keys/keys.json in the run folder")
        return
    taught = np.array(doc.get("path") or np.empty((0, 2)), dtype=float).reshape(-1, 2)
    if len(taught):
        ax.plot(taught[:, 0], taught[:, 1], "--", color="0.45", lw=1.2, label="taught path")
    x, z, phi = r.pose_all()
    ok = np.isfinite(x) & np.isfinite(z)
    ax.plot(x[ok], z[ok], "-", color="C0", lw=1.5, label="repeated path")
    size = _keys(ax, doc.get("keys", []))
    key = column(r.log, "key", r.n)
    xs, zs = r.c("x"), r.c("z")
    sw = np.flatnonzero(np.diff(key) != 0) + 1 if key.size > 1 else np.array([], dtype=int)
    if sw.size:
        ax.plot(xs[sw], zs[sw], "x", color="C4", ms=7, label="moved on to the next key")
    if ok.any():
        ax.add_patch(Polygon(glyph(x[ok][0], z[ok][0], float(np.nan_to_num(phi[ok][0])), 1.4 * size),
                             closed=True, fc="C2", ec="k", lw=0.8, label="start", zorder=4))
    route = r.metrics.get("route", {})
    if route:
        ax.text(0.01, 0.01, f"{route.get('keys_reached')} of {route.get('keys_total')} keys reached; "
                f"largest deviation from the taught path "
                f"{100 * (route.get('max_deviation_m') or math.nan):.1f} cm", transform=ax.transAxes,
                fontsize=8, color="0.25")
    _floor_axes(ax, "upper right")
