"""Figures of a finished run, rebuilt from its folder only (``log.csv``, ``timing.csv``, ``metrics.json``).

The figures follow the paper: ``path`` (Fig. 5), ``state`` (Fig. 6a), ``velocities`` (Fig. 6b),
``epipoles_step1`` (Fig. 8d), ``epipoles_step2`` (Fig. 8e), plus ``features`` and ``timing``.
Matplotlib is used through ``Figure`` objects and the Agg canvas, never ``pyplot``.

This module assembles them (which figures, their shapes and titles, saving); the folder is read by
``run_log``, the panels are drawn by ``plot_maps``, ``plot_motion``, ``plot_epipoles`` and
``plot_pipeline``, whose names are offered here too.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import matplotlib

matplotlib.use("Agg")

from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from epivs_mj.outputs.plot_epipoles import plot_epipoles_step1, plot_epipoles_step2  # noqa: E402
from epivs_mj.outputs.plot_maps import glyph, plot_path, plot_route  # noqa: E402
from epivs_mj.outputs.plot_motion import plot_state, plot_velocities  # noqa: E402
from epivs_mj.outputs.plot_pipeline import plot_features, plot_timing  # noqa: E402
from epivs_mj.outputs.run_log import STRING_COLUMNS, RunLog, read_log  # noqa: E402

__all__ = [
    "FIGURES", "PLOT_NAMES", "PNG_COMPRESS_LEVEL", "ROUTE_FIGURE", "STRING_COLUMNS", "Blank",
    "FigureSpec", "RunLog", "blank_figures", "draw_figure", "figure_specs", "glyph", "make_plots",
    "plot_epipoles_step1", "plot_epipoles_step2", "plot_features", "plot_path", "plot_route",
    "plot_state", "plot_timing", "plot_velocities", "read_log",
]

#: Figure names written by :func:`make_plots`, in order.
PLOT_NAMES = ("path", "state", "velocities", "epipoles_step1", "epipoles_step2", "features", "timing")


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
