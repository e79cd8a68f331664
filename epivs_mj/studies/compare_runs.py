"""The runs of a law comparison (``Run``, from results.csv rows and their run folders) and the
statistics over them; the constants of the comparison's rules (``studies.compare`` has them in
words).

Final errors and sim time are results.csv's columns. ``path_ratio`` (path length over the start
distance), ``reverse_m`` (distance driven backwards), ``max_abs_v`` and ``max_abs_w`` are taken
from the row when it has them, else derived from the run's ``log.csv`` (``path_figures``). The
depth error is |z| of the log's last row (the final state). Medians and percentiles are over the
runs that have the figure.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from epivs_mj.config.laws import LAWS

#: The grid key whose variation triggers the report; rows are grouped by it.
GROUP_KEY = "controller.law"
#: Where a row's group is looked for when no group key is given: the grid column, the metrics column.
GROUP_COLUMNS = ("controller.law", "law")

PAPER, TWO_VIEW, MARIOTTINI, PBVS = LAWS  # the laws by role, as config.laws declares them

#: A start is "at or near the singularity" when its heading is within this of the bearing (deg).
SINGULAR_DEG = 2.0
#: Success rate a claim needs in each condition.
CLAIM_SUCCESS = 0.9
#: Median final position error a claim allows in each condition (m): the scenarios' goal.position_m.
CLAIM_POSITION_M = 0.05
#: Grid keys that make a calibration-error condition (claim c).
CALIBRATION_KEYS = ("camera.focal_mm", "controller.focal_mm", "camera.principal_px")
NOISE_KEY = "camera.noise_px"

START_KEYS = ("start.x", "start.z", "start.phi_deg")
#: Columns of results.csv that are never a condition.
_NOT_CONDITIONS = frozenset((
    *GROUP_COLUMNS, "seed", *START_KEYS, "start.name", "converged", "stop_reason", "position_m",
    "heading_deg", "sim_time_s", "wall_time_s", "run_dir", "goal_reached", "message",
    "path_length_m", "path_ratio", "reverse_m", "min_target_matches", "max_abs_v", "max_abs_w",
    "search_s", "step1_s", "step2_s", "settle_s"))
NOT_MEASURED = "not measured in this sweep"


# --- per-run figures ------------------------------------------------------------------------------


def num(v: Any) -> float:
    """A cell as a float; NaN for empty, None, text or non-finite values."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f if math.isfinite(f) else math.nan


def read_path(log: Path) -> dict[str, np.ndarray]:
    """t, x, z, phi, v, w of a ``log.csv`` as float arrays (NaN for empty cells); {} when unreadable."""
    want = ("t", "x", "z", "phi", "v", "w")
    try:
        with open(log, newline="") as f:
            reader = csv.reader(f)
            header = next(reader, [])
            idx = {k: header.index(k) for k in want if k in header}
            rows = [r for r in reader if r]
    except OSError:
        return {}
    if "x" not in idx or "z" not in idx:
        return {}
    nan_col = np.full(len(rows), math.nan)
    return {k: np.array([num(r[idx[k]]) if idx[k] < len(r) else math.nan for r in rows], dtype=float)
            if k in idx else nan_col.copy() for k in want}


def path_figures(path: dict[str, np.ndarray], start: tuple[float, float]) -> dict[str, float]:
    """path_length_m, path_ratio, reverse_m, max_abs_v, max_abs_w, depth_m from one run's log."""
    nan = dict.fromkeys(("path_length_m", "path_ratio", "reverse_m", "max_abs_v", "max_abs_w",
                         "depth_m"), math.nan)
    if not path:
        return nan
    ok = np.isfinite(path["x"]) & np.isfinite(path["z"])
    x, z, phi = path["x"][ok], path["z"][ok], np.nan_to_num(path["phi"][ok])
    if x.size == 0:
        return nan
    dx, dz = np.diff(x), np.diff(z)
    seg = np.hypot(dx, dz)
    ahead = -np.sin(phi[:-1]) * dx + np.cos(phi[:-1]) * dz
    length = float(seg.sum())
    d0 = math.hypot(*start) if all(math.isfinite(s) for s in start) else math.hypot(x[0], z[0])

    def peak(a: np.ndarray) -> float:
        a = np.abs(a[np.isfinite(a)])
        return float(a.max()) if a.size else math.nan

    return {"path_length_m": length, "path_ratio": length / d0 if d0 > 0 else math.nan,
            "reverse_m": float(seg[ahead < 0].sum()), "max_abs_v": peak(path["v"]),
            "max_abs_w": peak(path["w"]), "depth_m": float(abs(z[-1]))}


def _json(p: Path) -> dict:
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return {}


def _v_max(run_dir: Path) -> float:
    """``controller.v_max`` of the run's resolved scenario.toml (the schema default without one)."""
    from epivs_mj.config.scenario import ControllerSpec

    try:
        data = tomllib.loads((run_dir / "scenario.toml").read_text())
    except (OSError, tomllib.TOMLDecodeError):
        data = {}
    v = num(data.get("controller", {}).get("v_max"))
    return v if math.isfinite(v) else ControllerSpec().v_max


@dataclass
class Run:
    """One results.csv row with its group, condition, start and figures."""

    row: dict[str, Any]
    group: str
    condition: tuple[tuple[str, str], ...]
    start: tuple[float, float, float]
    figs: dict[str, float]
    path: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def converged(self) -> bool:
        return str(self.row.get("converged")) == "True"

    def off_bearing_deg(self) -> float:
        """Start heading minus the bearing to the target, atan2(x, -z), wrapped to [-180, 180)."""
        x, z, phi = self.start
        d = phi - math.degrees(math.atan2(x, -z))
        return (d + 180.0) % 360.0 - 180.0


def group_of(row: dict[str, Any], group: str | None = None) -> str:
    """The row's group label: ``row[group]``, or the first of :data:`GROUP_COLUMNS` it has."""
    keys = (group,) if group else GROUP_COLUMNS
    for k in keys:
        v = row.get(k)
        if v not in (None, ""):
            return str(v)
    return ""


def condition_keys(rows: Sequence[dict], grid: dict[str, list] | None = None,
                   group: str | None = None) -> list[str]:
    """The grid keys (or, without a grid, the parameter columns) other than the group and the
    start that take more than one value in ``rows``."""
    keys = list(grid) if grid is not None else list(dict.fromkeys(k for r in rows for k in r))
    skip = _NOT_CONDITIONS | {group or GROUP_KEY}
    return [k for k in keys if k not in skip and len({str(r.get(k)) for r in rows}) > 1]


def load_runs(rows: Sequence[dict], root: Path, grid: dict[str, list] | None = None,
              group: str | None = None) -> list[Run]:
    """Every row as a :class:`Run`; figures from the row, else from ``root/run_dir/log.csv``."""
    keys = condition_keys(rows, grid, group)
    runs = []
    for r in rows:
        start = tuple(num(r.get(k)) for k in START_KEYS)
        run_dir = root / str(r.get("run_dir", "")) if r.get("run_dir") else None
        path = read_path(run_dir / "log.csv") if run_dir else {}
        figs = path_figures(path, start[:2])
        for k in ("path_length_m", "path_ratio", "reverse_m", "max_abs_v", "max_abs_w"):
            if math.isfinite(num(r.get(k))):
                figs[k] = num(r[k])
        for k in ("position_m", "heading_deg", "sim_time_s", "step1_s", "step2_s", "settle_s"):
            figs[k] = num(r.get(k))
        m = _json(run_dir / "metrics.json") if run_dir else {}
        raw = num(m.get("max_abs_v_unsaturated"))
        figs["max_abs_v_unsaturated"] = raw if math.isfinite(raw) else figs["max_abs_v"]
        figs["v_max"] = _v_max(run_dir) if run_dir else math.nan
        cond = tuple((k, str(r.get(k))) for k in keys)
        runs.append(Run(r, group_of(r, group), cond, start, figs, path))
    return runs


# --- statistics -----------------------------------------------------------------------------------


def figure_values(runs: Iterable[Run], key: str) -> np.ndarray:
    """A figure of every run that has it (finite values, in run order)."""
    a = np.array([r.figs.get(key, math.nan) for r in runs], dtype=float)
    return a[np.isfinite(a)]


def median(runs: Iterable[Run], key: str) -> float:
    """Median of a figure over the runs that have it (NaN when none)."""
    a = figure_values(runs, key)
    return float(np.median(a)) if a.size else math.nan


def p95(runs: Iterable[Run], key: str) -> float:
    """95th percentile (linear) of a figure over the runs that have it."""
    a = figure_values(runs, key)
    return float(np.percentile(a, 95)) if a.size else math.nan


def peak(runs: Iterable[Run], key: str) -> float:
    """Largest value of a figure over the runs that have it."""
    a = figure_values(runs, key)
    return float(a.max()) if a.size else math.nan


def success(runs: Sequence[Run]) -> float:
    """Fraction of runs that converged (NaN for no runs)."""
    return sum(r.converged for r in runs) / len(runs) if runs else math.nan


def summarize(runs: Sequence[Run]) -> dict[str, float]:
    """The figures of one table row."""
    return {
        "runs": len(runs), "converged": sum(r.converged for r in runs), "success": success(runs),
        "pos_med_cm": 100 * median(runs, "position_m"), "pos_p95_cm": 100 * p95(runs, "position_m"),
        "head_med_deg": median(runs, "heading_deg"), "head_p95_deg": p95(runs, "heading_deg"),
        "path_ratio_med": median(runs, "path_ratio"), "reverse_med_m": median(runs, "reverse_m"),
        "max_v": peak(runs, "max_abs_v"), "max_w": peak(runs, "max_abs_w"),
        "time_med_s": median(runs, "sim_time_s"),
        "step1_med_s": median(runs, "step1_s"), "step2_med_s": median(runs, "step2_s"),
        "settle_med_s": median(runs, "settle_s"), "settle_max_s": peak(runs, "settle_s"),
    }


def groups(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """Runs by group, groups in order of first appearance."""
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(r.group, []).append(r)
    return out

