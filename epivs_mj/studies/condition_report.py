"""The table of a sweep's report, condition by condition: what ``camera_report`` (camera_realism.md)
and ``features_report`` (features.md) share.

One row per condition: the ``condition`` column of results.csv (with the varied grid keys appended
when the sweep has a ``[grid]`` too), else the varied grid keys. ``COLUMNS`` are its columns:

- runs, converged, goal reached (``goal_reached``: goal.position_m and goal.heading_deg);
- p95 position (cm) and p95 heading (deg): the 95th percentiles of the final errors;
- epipole error (px): the median over the runs of each run's median |e23|, |e32| against
  eqs. (3)-(5) at the true poses (``epipole_errors.epipole_error_px``, periods at least
  ``MIN_BASELINE_M`` from the target);
- fewest I2-I3 matches: the fewest over the runs of ``min_target_matches`` (the fewest
  correspondences of the current image with the target image in a period);
- inlier ratio: the median over the runs of ``inlier_ratio23`` (each run's median I2-I3 ratio);
- vision (ms/frame): the median over the runs of each run's median track_ms + estimate_ms of
  timing.csv (tracking and F; rendering and control left out);
- other stops: the stop reasons other than converged, with their counts.

A cell that no run can fill (exact sensing, a run folder without its files) is "-".
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epivs_mj.studies.epipole_errors import MIN_BASELINE_M, epipole_error_px

__all__ = ["COLUMNS", "ConditionRow", "fmt", "groups", "header", "intro", "is_true", "label", "median",
           "num", "row_of", "run_epipole_px", "table", "vision_ms"]

#: The table's columns, in order.
COLUMNS = ("condition", "runs", "converged", "goal reached", "p95 position (cm)",
           "p95 heading (deg)", "epipole error (px)", "fewest I2-I3 matches", "inlier ratio",
           "vision (ms/frame)", "other stops")


def num(v) -> float:
    """A results.csv cell (or a row's value) as a float; NaN for empty, text or None."""
    if isinstance(v, bool) or v is None:
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def is_true(v) -> bool:
    """A boolean cell: True, or its text as results.csv writes it."""
    return v is True or str(v) in ("True", "true", "1")


def _finite(values: Iterable[float]) -> np.ndarray:
    return np.array([v for v in values if math.isfinite(v)], dtype=float)


def _p95(values: Iterable[float]) -> float:
    a = _finite(values)
    return float(np.percentile(a, 95)) if len(a) else math.nan


def median(values: Iterable[float]) -> float:
    """The median of the finite ``values``; NaN when none."""
    a = _finite(values)
    return float(np.median(a)) if len(a) else math.nan


def fmt(v: float, digits: int = 2) -> str:
    """``v`` with ``digits`` decimals; "-" when not finite."""
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def label(row: dict, grid_keys: Sequence[str]) -> str:
    """The row's condition: its ``condition`` cell (then the grid keys' values, if any), else the
    grid keys' values; "all" when neither."""
    grid = ", ".join(f"{k} = {row.get(k)}" for k in grid_keys)
    if row.get("condition"):
        return f"{row['condition']}, {grid}" if grid else str(row["condition"])
    return grid or "all"


def groups(rows: Sequence[dict], grid_keys: Sequence[str]) -> dict[str, list[dict]]:
    """The rows by ``label``, in the order of their first run."""
    out: dict[str, list[dict]] = {}
    for r in rows:
        out.setdefault(label(r, grid_keys), []).append(r)
    return out


def run_epipole_px(row: dict, out: Path) -> float:
    """The run's median epipole error (px; ``epipole_error_px`` of its folder), NaN without one."""
    return epipole_error_px(Path(out) / row["run_dir"]) if row.get("run_dir") else math.nan


def vision_ms(run_dir: Path) -> float:
    """The median over a run's periods of track_ms + estimate_ms (timing.csv); NaN without it."""
    try:
        with open(Path(run_dir) / "timing.csv", newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError:
        return math.nan
    return median(num(r.get("track_ms")) + num(r.get("estimate_ms")) for r in rows)


@dataclass(frozen=True)
class ConditionRow:
    """One condition's figures (NaN where no run has one)."""

    name: str
    runs: int
    converged: int
    goal_reached: int
    p95_position_cm: float
    p95_heading_deg: float
    epipole_px: float
    fewest_matches: float
    inlier_ratio: float
    vision_ms: float
    other_stops: dict[str, int]

    def cells(self) -> list[str]:
        """The row's cells, in ``COLUMNS`` order."""
        other = ", ".join(f"{k} {n}" for k, n in sorted(self.other_stops.items())) or "-"
        return [self.name, str(self.runs), str(self.converged), str(self.goal_reached),
                fmt(self.p95_position_cm), fmt(self.p95_heading_deg), fmt(self.epipole_px),
                fmt(self.fewest_matches, 0), fmt(self.inlier_ratio), fmt(self.vision_ms, 1), other]

    def markdown(self) -> str:
        return "| " + " | ".join(self.cells()) + " |"


def row_of(name: str, rs: Sequence[dict], out: Path) -> ConditionRow:
    """The figures of the runs ``rs`` (results.csv rows; their folders under ``out``)."""
    out = Path(out)
    stops: dict[str, int] = {}
    for r in rs:
        if r.get("stop_reason") != "converged":
            stops[str(r.get("stop_reason"))] = stops.get(str(r.get("stop_reason")), 0) + 1
    matches = _finite(num(r.get("min_target_matches")) for r in rs)
    return ConditionRow(
        name=name, runs=len(rs),
        converged=sum(is_true(r.get("converged")) for r in rs),
        goal_reached=sum(is_true(r.get("goal_reached")) for r in rs),
        p95_position_cm=_p95(100.0 * num(r.get("position_m")) for r in rs),
        p95_heading_deg=_p95(num(r.get("heading_deg")) for r in rs),
        epipole_px=median(run_epipole_px(r, out) for r in rs),
        fewest_matches=float(matches.min()) if len(matches) else math.nan,
        inlier_ratio=median(num(r.get("inlier_ratio23")) for r in rs),
        vision_ms=median(vision_ms(out / r["run_dir"]) for r in rs if r.get("run_dir")),
        other_stops=stops)


def header() -> list[str]:
    """The table's header and rule lines."""
    return ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]


def sweep_name(path: Path) -> str:
    """How ``epivs-mj sweep`` names the sweep file ``path``: a shipped one by its name
    (``studies/camera_realism``), any other by its file name."""
    from epivs_mj.config import shipped

    try:
        rel = Path(path).resolve().relative_to(shipped.scenarios_dir().resolve())
    except ValueError:
        return Path(path).name
    return str(rel.with_suffix(""))


def intro(sw_path: str | Path, n_runs: int) -> str:
    """The sentence above the table: where it comes from and how its figures are taken."""
    return (f"Written by `epivs-mj sweep {sweep_name(Path(sw_path))} --out DIR` ({n_runs} runs). "
            "Epipole error: the "
            f"median over runs of each run's median |e23|, |e32| against eqs. (3)-(5) at the true "
            f"poses, over the periods at least {MIN_BASELINE_M:g} m from the target. Fewest I2-I3 "
            "matches: the fewest over runs of min_target_matches; inlier ratio: the median of "
            "inlier_ratio23; vision: the median over runs of each run's median track_ms + "
            "estimate_ms per frame (timing.csv).")


def table(rows: Sequence[dict], out: Path, grid_keys: Sequence[str]) -> tuple[list[str],
                                                                              list[ConditionRow]]:
    """The table's lines (header included) and its rows, one per condition."""
    stats = [row_of(name, rs, out) for name, rs in groups(rows, grid_keys).items()]
    return header() + [s.markdown() for s in stats], stats


def write(out: Path, name: str, text: str) -> list[Path]:
    """``out/name`` written atomically with ``text``; the list of it (a sweep hook's return)."""
    from epivs_mj.outputs import record

    md = Path(out) / name
    record.write_atomic(md, text)
    return [md]
