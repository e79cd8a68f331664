"""Figures of a finished run, rebuilt from its folder only (``log.csv``, ``timing.csv``, ``metrics.json``).

The figures follow the paper: ``path`` (Fig. 5), ``state`` (Fig. 6a), ``velocities`` (Fig. 6b),
``epipoles_step1`` (Fig. 8d), ``epipoles_step2`` (Fig. 8e), plus ``features`` and ``timing``.
Matplotlib is used through ``Figure`` objects and the Agg canvas, never ``pyplot``.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

#: Figure names written by :func:`make_plots`, in order.
PLOT_NAMES = ("path", "state", "velocities", "epipoles_step1", "epipoles_step2", "features", "timing")

#: Columns kept as strings by :func:`read_log`.
STRING_COLUMNS = ("mode",)

_SWITCH_MODES = ("decoupling", "bounded")


def read_log(path: Path | str) -> dict[str, np.ndarray]:
    """Read a ``log.csv`` (or ``timing.csv``): float arrays with NaN for empty cells, ``mode`` as str."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            return {}
        rows = [r for r in reader if r]
    cols: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        cells = [r[j] if j < len(r) else "" for r in rows]
        if name in STRING_COLUMNS:
            cols[name] = np.array(cells, dtype=str)
            continue
        try:
            cols[name] = np.array([float(c) if c != "" else math.nan for c in cells], dtype=float)
        except ValueError:
            cols[name] = np.array(cells, dtype=str)
    return cols


def _read_metrics(run_dir: Path) -> dict[str, Any]:
    """``metrics.json`` as a dict, or an empty dict when missing or unreadable."""
    try:
        data = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _title(metrics: dict[str, Any], run_dir: Path, what: str) -> str:
    """Figure title: what it shows, run name, stop reason and final error."""
    name = metrics.get("name") or run_dir.name
    parts = [f"{name}: {what}"]
    reason = metrics.get("stop_reason")
    fe = metrics.get("final_error") or {}
    pos, head = fe.get("position_m"), fe.get("heading_deg")
    tail = []
    if reason:
        tail.append(str(reason))
    if isinstance(pos, (int, float)) and isinstance(head, (int, float)):
        tail.append(f"final error {100.0 * pos:.2f} cm, {head:.2f} deg")
    if tail:
        parts.append(" | ".join(tail))
    return "\n".join(parts)


def _col(log: dict[str, np.ndarray], name: str, n: int) -> np.ndarray:
    """Column ``name`` as floats, all NaN when absent (or not numeric)."""
    a = log.get(name)
    if a is None or a.dtype.kind not in "fiu":
        return np.full(n, math.nan)
    return a.astype(float)


def _has(a: np.ndarray) -> bool:
    """Whether ``a`` holds any finite value."""
    return bool(np.isfinite(a).any())


def _note(ax: Axes, text: str) -> None:
    """A centred note in the axes (for missing data)."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=11,
            color="0.3", bbox={"boxstyle": "round", "fc": "0.95", "ec": "0.6"})


def _legend(ax: Axes, loc: str = "best") -> None:
    """A small legend, only when something is labelled."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc=loc, fontsize=8)


class RunLog:
    """The data of one run folder, split into control periods and the final row."""

    def __init__(self, run_dir: Path):
        self.dir = run_dir
        self.metrics = _read_metrics(run_dir)
        log = read_log(run_dir / "log.csv") if (run_dir / "log.csv").exists() else {}
        n_all = len(log.get("t", ()))
        mode_all = log.get("mode", np.full(n_all, "", dtype=str))
        self.final = mode_all == "final"
        keep = ~self.final
        self.all = log
        self.n_all = n_all
        self.log = {k: v[keep] for k, v in log.items()}
        self.n = int(keep.sum())
        self.mode = self.log.get("mode", np.full(self.n, "", dtype=str))
        self.t = self.c("t")
        timing_path = run_dir / "timing.csv"
        self.timing = read_log(timing_path) if timing_path.exists() else {}

    def c(self, name: str) -> np.ndarray:
        """A column over the control periods (final row left out)."""
        return _col(self.log, name, self.n)

    def pose_all(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, z, phi over every row, final row included."""
        return (_col(self.all, "x", self.n_all), _col(self.all, "z", self.n_all),
                _col(self.all, "phi", self.n_all))

    def t_all(self) -> np.ndarray:
        """t over every row, final row included."""
        return _col(self.all, "t", self.n_all)

    def t_step2(self) -> float:
        """Time of the switch to step 2 (NaN if never reached)."""
        step = self.c("step")
        idx = np.flatnonzero(step == 2)
        return float(self.t[idx[0]]) if idx.size else math.nan

    def mode_switches(self) -> list[float]:
        """Times where the mode changes between ``decoupling`` and ``bounded``."""
        m = self.mode
        if m.size < 2:
            return []
        ch = (m[1:] != m[:-1]) & np.isin(m[1:], _SWITCH_MODES) & np.isin(m[:-1], _SWITCH_MODES)
        return [float(self.t[i + 1]) for i in np.flatnonzero(ch)]


def glyph(x: float, z: float, phi: float, size: float) -> np.ndarray:
    """Triangle vertices of a robot at (x, z) heading phi (forward = (-sin phi, cos phi))."""
    fx, fz = -math.sin(phi), math.cos(phi)
    lx, lz = fz, -fx
    tip = (x + size * fx, z + size * fz)
    back_l = (x - 0.6 * size * fx + 0.5 * size * lx, z - 0.6 * size * fz + 0.5 * size * lz)
    back_r = (x - 0.6 * size * fx - 0.5 * size * lx, z - 0.6 * size * fz - 0.5 * size * lz)
    return np.array([tip, back_l, back_r])


def plot_path(r: RunLog, ax: Axes) -> None:
    """x-z path with robot glyphs, start and target (Fig. 5)."""
    x, z, phi = r.pose_all()
    ok = np.isfinite(x) & np.isfinite(z)
    if not ok.any():
        _note(ax, "no pose logged")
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
    step = _col(r.all, "step", r.n_all)[ok]
    i2 = np.flatnonzero(step == 2)
    if i2.size:
        ax.plot([xs[i2[0]]], [zs[i2[0]]], "o", mfc="none", color="C4", ms=8, label="step 2 begins")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    _legend(ax)


def plot_route(r: RunLog, ax: Axes) -> None:
    """A route run: the taught and the repeated paths, the keys with their headings (numbered),
    and where the robot moved on to the next key."""
    import json

    try:
        doc = json.loads((r.dir / "keys" / "keys.json").read_text())
    except (OSError, ValueError):
        _note(ax, "no keys/keys.json in the run folder")
        return
    taught = np.array(doc.get("path") or np.empty((0, 2)), dtype=float).reshape(-1, 2)
    if len(taught):
        ax.plot(taught[:, 0], taught[:, 1], "--", color="0.45", lw=1.2, label="taught path")
    x, z, phi = r.pose_all()
    ok = np.isfinite(x) & np.isfinite(z)
    ax.plot(x[ok], z[ok], "-", color="C0", lw=1.5, label="repeated path")
    keys = doc.get("keys", [])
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
    key = _col(r.log, "key", r.n)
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
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    _legend(ax, "upper right")


def _vlines(r: RunLog, ax: Axes, switches: bool = False) -> None:
    """Vertical lines at the step switch (and, if asked, at the decoupling/bounded changes)."""
    if switches:
        for k, ts in enumerate(r.mode_switches()):
            ax.axvline(ts, color="0.5", ls=":", lw=0.8, label="decoupling/bounded switch" if k == 0 else None)
    t2 = r.t_step2()
    if math.isfinite(t2):
        ax.axvline(t2, color="k", ls="--", lw=1.0, label=f"step 2 ({t2:.1f} s)")


def plot_state(r: RunLog, axes: list[Axes]) -> None:
    """x, z (m) and phi (deg) against t (Fig. 6a)."""
    t = r.t_all()
    x, z, phi = r.pose_all()
    for ax, y, lab in zip(axes, (x, z, np.degrees(phi)), ("x (m)", "z (m)", "phi (deg)"), strict=True):
        if _has(y):
            ax.plot(t, y, color="C0")
        else:
            _note(ax, f"no {lab.split()[0]} logged")
        ax.axhline(0.0, color="0.6", lw=0.6)
        _vlines(r, ax)
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t (s)")


def plot_velocities(r: RunLog, axes: list[Axes]) -> None:
    """v and w against t with the unsaturated commands lightly (Fig. 6b)."""
    t = r.t
    for ax, name, unit in ((axes[0], "v", "m/s"), (axes[1], "w", "rad/s")):
        y, raw = r.c(name), r.c(name + "_raw")
        if _has(raw):
            ax.plot(t, raw, color="C1", lw=0.8, alpha=0.35, label=f"{name}_raw (unsaturated)")
        if _has(y):
            ax.plot(t, y, color="C0", lw=1.2, label=f"{name} (commanded)")
        else:
            _note(ax, f"no {name} logged")
        if _has(raw) and _has(y):
            lo, hi = np.nanmin(y), np.nanmax(y)
            pad = 0.25 * max(hi - lo, 1e-6)
            if np.nanmax(np.abs(raw)) > 3.0 * max(abs(lo), abs(hi), 1e-9):
                ax.set_ylim(lo - pad, hi + pad)
                ax.text(0.99, 0.02, "raw clipped to the saturated range", transform=ax.transAxes,
                        ha="right", va="bottom", fontsize=7, color="C1")
        _vlines(r, ax)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axes[-1].set_xlabel("t (s)")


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
        if _has(y):
            ax.plot(r.t, y, color="C0", lw=1.2, label=name)
        if _has(ref):
            ax.plot(r.t, ref, color="C3", ls="--", lw=1.0, label=f"{name}_ref (step 1)")
        if not _has(y) and not _has(ref):
            _note(ax, f"{name} never measured")
        _robust_ylim(ax, np.concatenate([y[s1], ref[s1]]), y)
        _vlines(r, ax, switches=True)
        ax.set_ylabel(f"{name} (px)")
        ax.grid(True, alpha=0.3)
        _legend(ax)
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
        _note(axes[1], "no step 2: the run never reached the depth correction")
        return
    t = r.t[s2]
    series = (
        ("e12 - e13", r.c("e12")[s2] - r.c("e13")[s2]),
        ("e21 - e31", r.c("e21")[s2] - r.c("e31")[s2]),
        ("e22ar", r.c("e22ar")[s2]),
    )
    mode = r.mode[s2]
    for ax, (lab, y) in zip(axes, series, strict=True):
        if _has(y):
            ax.plot(t, y, color="C0", lw=1.2, label=lab)
            _clip_outliers(ax, y)
        else:
            _note(ax, f"{lab}: not measured")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ch = np.flatnonzero(mode[1:] != mode[:-1])
        for k, i in enumerate(ch):
            ax.axvline(t[i + 1], color="0.5", ls=":", lw=0.8,
                       label=f"-> {mode[i + 1]}" if k < 3 else None)
        ax.set_ylabel(f"{lab} (px)")
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axes[-1].set_xlabel("t (s)")


def plot_features(r: RunLog, ax: Axes) -> None:
    """Correspondences and inliers per image pair against t."""
    any_data = False
    for k, pair in enumerate(("12", "23", "22ar")):
        n, inl = r.c("n" + pair), r.c("inliers" + pair)
        if _has(n) and np.nanmax(n) > 0:
            ax.plot(r.t, n, color=f"C{k}", lw=1.2, label=f"n{pair}")
            any_data = True
        if _has(inl) and np.nanmax(inl) > 0:
            ax.plot(r.t, inl, color=f"C{k}", lw=0.9, ls="--", alpha=0.8, label=f"inliers{pair}")
            any_data = True
    if not any_data:
        _note(ax, "no feature counts (exact sensing)")
        if _has(r.t):
            ax.set_xlim(float(np.nanmin(r.t)), max(float(np.nanmax(r.t)), float(np.nanmin(r.t)) + 1e-3))
    else:
        _legend(ax)
    _vlines(r, ax)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("count")
    ax.grid(True, alpha=0.3)


def plot_timing(r: RunLog, ax: Axes) -> None:
    """Wall-clock stage costs per control period (stacked)."""
    tm = r.timing
    n = len(tm.get("t", ()))
    stages = [k for k in tm if k.endswith("_ms")]
    if n == 0 or not stages:
        _note(ax, "no timing.csv")
        return
    t = _col(tm, "t", n)
    ys = [np.nan_to_num(_col(tm, k, n)) for k in stages]
    total = np.sum(ys, axis=0)
    labels = [f"{k[:-3]} (mean {y.mean():.2f} ms)" for k, y in zip(stages, ys, strict=True)]
    ax.stackplot(t, ys, labels=labels, alpha=0.8)
    ax.plot(t, total, color="k", lw=0.6, label=f"total (mean {total.mean():.2f}, max {total.max():.2f} ms)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("wall time per period (ms)")
    ax.grid(True, alpha=0.3)
    _legend(ax, "upper right")


def _figure(nrows: int, height: float) -> tuple[Figure, list[Axes]]:
    """A figure with ``nrows`` stacked axes sharing x (one axis when ``nrows`` is 1)."""
    fig = Figure(figsize=(8.0, height))
    # Fixed margins in inches (a constrained layout would cost as much as drawing the figure).
    fig.subplots_adjust(left=1.0 / 8.0, right=1.0 - 0.25 / 8.0, top=1.0 - 0.45 / height,
                        bottom=0.5 / height, hspace=0.35)
    axes = fig.subplots(nrows, 1, sharex=nrows > 1, squeeze=False)[:, 0]
    return fig, list(axes)


class FigureSpec(NamedTuple):
    """One figure of :func:`make_plots`: its file name, rows of axes, height (in), title, drawer."""

    name: str
    nrows: int
    height: float
    what: str
    draw: Callable[[RunLog, list[Axes]], None]


#: The figures of :func:`make_plots`, in order.
FIGURES = (
    FigureSpec("path", 1, 7.0, "x-z path (Fig. 5)", lambda r, a: plot_path(r, a[0])),
    FigureSpec("state", 3, 7.0, "state (Fig. 6a)", plot_state),
    FigureSpec("velocities", 2, 5.5, "velocities (Fig. 6b)", plot_velocities),
    FigureSpec("epipoles_step1", 2, 5.5, "epipoles e23, e32 (Fig. 8d)", plot_epipoles_step1),
    FigureSpec("epipoles_step2", 3, 7.0, "step-2 epipoles (Fig. 8e)", plot_epipoles_step2),
    FigureSpec("features", 1, 4.5, "correspondences and inliers", lambda r, a: plot_features(r, a[0])),
    FigureSpec("timing", 1, 4.5, "stage costs per period", lambda r, a: plot_timing(r, a[0])),
)
#: A route run's map, in place of ``path``.
ROUTE_FIGURE = FigureSpec("route", 1, 7.0, "route: taught and repeated", lambda r, a: plot_route(r, a[0]))


def figure_specs(r: RunLog) -> list[FigureSpec]:
    """The figures of the run ``r``, in order (a route run's map replaces the path)."""
    return [ROUTE_FIGURE, *FIGURES[1:]] if "key" in r.log else list(FIGURES)


#: A figure and its axes, before anything is drawn.
Blank = tuple[Figure, list[Axes]]


def blank_figures() -> dict[tuple[int, float], list[Blank]]:
    """One empty figure for each of ``FIGURES``, by (rows, height): made before the run ends, they
    are ~15 % of the figures' cost that need not wait for it (``draw_figure(blank=...)``)."""
    blanks: dict[tuple[int, float], list[Blank]] = {}
    for spec in FIGURES:
        blanks.setdefault((spec.nrows, spec.height), []).append(_figure(spec.nrows, spec.height))
    return blanks


#: PNG zlib level: 1 encodes in about 60 % of the time of Pillow's default 6, files ~8 % larger.
PNG_COMPRESS_LEVEL = 1


def draw_figure(r: RunLog, spec: FigureSpec, formats: tuple[str, ...], out: Path,
                blank: Blank | None = None) -> list[Path]:
    """Draw one figure of ``r`` (into ``blank``, an unused figure of its shape, if given) and save it
    in ``out`` once per format; returns the paths."""
    fig, axes = blank or _figure(spec.nrows, spec.height)
    spec.draw(r, axes)
    fig.suptitle(_title(r.metrics, r.dir, spec.what), fontsize=10)
    written = []
    for fmt in formats:
        fmt = fmt.lstrip(".")
        path = out / f"{spec.name}.{fmt}"
        extra = {"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if fmt == "png" else {}
        fig.savefig(path, format=fmt, dpi=110, **extra)
        written.append(path)
    return written


def make_plots(run_dir: Path, formats: tuple[str, ...] = ("png",)) -> list[Path]:
    """Write the figures of the run in ``run_dir`` into ``run_dir/plots``; returns the paths written."""
    r = RunLog(Path(run_dir))
    out = r.dir / "plots"
    out.mkdir(parents=True, exist_ok=True)
    return [p for spec in figure_specs(r) for p in draw_figure(r, spec, formats, out)]
