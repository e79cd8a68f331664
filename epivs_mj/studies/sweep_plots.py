"""The plots of a sweep, in ``DIR/plots``: the start map (when the starts vary) and the final
position error against each grid key."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from epivs_mj.studies.sweep_file import Sweep
from epivs_mj.studies.sweep_runs import number


def plot(sw: Sweep, rows: list[dict], out: Path) -> list[Path]:
    """Summary plots in ``out/plots``: start map (when starts vary), final error vs each grid key."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    pdir = out / "plots"
    pdir.mkdir(exist_ok=True)
    written: list[Path] = []
    ok = [r for r in rows if number(r.get("position_m")) is not None]
    if not ok:
        return written
    err = [max(number(r["position_m"]), 1e-5) for r in ok]

    def save(fig: Any, name: str) -> None:
        FigureCanvasAgg(fig)
        fig.tight_layout()
        p = pdir / name
        fig.savefig(p, dpi=110)
        written.append(p)

    if sw.random is not None or sw.starts or "start.x" in sw.grid or "start.z" in sw.grid:
        save(start_map(sw, ok, err), "start_map.png")
    for key in sw.grid:
        if key in ("start.x", "start.z"):
            continue
        save(error_vs(sw, ok, err, key), f"error_vs_{key}.png")
    return written


def start_map(sw: Sweep, ok: list[dict], err: list[float]) -> Any:
    """The starts in the x-z plane, coloured by final position error ``err`` (log scale), each with
    a short arrow of its initial heading; converged and not converged runs marked apart."""
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    xs = [number(r["start.x"]) for r in ok]
    zs = [number(r["start.z"]) for r in ok]
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.add_subplot()
    norm = LogNorm(vmin=min(err), vmax=max(max(err), min(err) * 10))
    conv = [bool(r["converged"]) for r in ok]
    sc = None
    for flag, marker, label in ((True, "o", "converged"), (False, "X", "not converged")):
        sel = [i for i, c in enumerate(conv) if c == flag]
        if sel:
            sc = ax.scatter([xs[i] for i in sel], [zs[i] for i in sel], c=[err[i] for i in sel],
                            norm=norm, cmap="viridis", marker=marker, s=60 if flag else 90,
                            edgecolors="k", linewidths=0.5, label=label)
    for r in ok:  # initial heading as a short arrow
        phi = math.radians(number(r["start.phi_deg"]) or 0.0)
        x0, z0 = number(r["start.x"]), number(r["start.z"])
        ax.plot([x0, x0 - 0.15 * math.sin(phi)], [z0, z0 + 0.15 * math.cos(phi)], color="0.4", lw=0.8)
    ax.plot([0], [0], marker="*", color="r", ms=14, ls="", label="target")
    ax.set_xlabel("start x (m)")
    ax.set_ylabel("start z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="final position error (m)")
    ax.set_title(f"{sw.name}: starts")
    return fig


def error_vs(sw: Sweep, ok: list[dict], err: list[float], key: str) -> Any:
    """Final position error ``err`` (log scale) against the values of grid key ``key`` (numbers,
    else categories in order of first appearance)."""
    from matplotlib.figure import Figure

    vals = [r.get(key) for r in ok]
    nums = [number(v) for v in vals]
    fig = Figure(figsize=(6.0, 4.0))
    ax = fig.add_subplot()
    if all(n is not None for n in nums):
        xv = nums
    else:  # categorical (strings, lists)
        cats = list(dict.fromkeys(str(v) for v in vals))
        xv = [cats.index(str(v)) for v in vals]
        ax.set_xticks(range(len(cats)), cats)
    conv = [bool(r["converged"]) for r in ok]
    for flag, marker, label in ((True, "o", "converged"), (False, "X", "not converged")):
        sel = [i for i, c in enumerate(conv) if c == flag]
        if sel:
            ax.scatter([xv[i] for i in sel], [err[i] for i in sel], marker=marker, label=label,
                       alpha=0.7)
    ax.set_yscale("log")
    ax.set_xlabel(key)
    ax.set_ylabel("final position error (m)")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(f"{sw.name}: final error vs {key}")
    return fig
