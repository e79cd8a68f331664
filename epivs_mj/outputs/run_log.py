"""A finished run read back from its folder (``log.csv``, ``timing.csv``, ``metrics.json``).

What the figures draw from: columns as arrays, the control periods apart from the final row,
the step switch and the mode changes. No matplotlib here.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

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


def read_metrics(run_dir: Path) -> dict[str, Any]:
    """``metrics.json`` as a dict, or an empty dict when missing or unreadable."""
    try:
        data = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def column(log: dict[str, np.ndarray], name: str, n: int) -> np.ndarray:
    """Column ``name`` as floats, all NaN when absent (or not numeric)."""
    a = log.get(name)
    if a is None or a.dtype.kind not in "fiu":
        return np.full(n, math.nan)
    return a.astype(float)


def has_values(a: np.ndarray) -> bool:
    """Whether ``a`` holds any finite value."""
    return bool(np.isfinite(a).any())


class RunLog:
    """The data of one run folder, split into control periods and the final row."""

    def __init__(self, run_dir: Path):
        self.dir = run_dir
        self.metrics = read_metrics(run_dir)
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
        return column(self.log, name, self.n)

    def pose_all(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, z, phi over every row, final row included."""
        return (column(self.all, "x", self.n_all), column(self.all, "z", self.n_all),
                column(self.all, "phi", self.n_all))

    def t_all(self) -> np.ndarray:
        """t over every row, final row included."""
        return column(self.all, "t", self.n_all)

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
