"""How far a run's measured epipoles were from eqs. (3)-(5) at its true poses.

``epipole_error_px`` reads a run folder: log.csv's true pose (x, z, phi) and measured e23, e32 of
every period, and scenario.toml's true camera (alpha_x, principal point). The error of a period is
|e23 - e23(3-5)| and |e32 - e32(3-5)| (both counted); the run's figure is their median over the
periods whose true distance to the target is at least ``min_baseline_m`` (near the target the
epipoles are 0/0 and any small error of the pose moves them without bound).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from epivs_mj.config.scenario import ScenarioError, load
from epivs_mj.geometry import TARGET, Pose, epipole

#: The shortest baseline (m) at which a period's epipoles count (near the target the epipoles are 0/0).
MIN_BASELINE_M = 1.0


def epipole_errors(rows: list[dict[str, str]], alpha: float, x0: float,
                   min_baseline_m: float = MIN_BASELINE_M) -> np.ndarray:
    """The |measured - eqs. (3)-(5)| of e23 and e32 (px) of every log row with both measured and
    at least ``min_baseline_m`` from the target."""
    out = []
    for r in rows:
        try:
            x, z, phi = float(r["x"]), float(r["z"]), float(r["phi"])
            e23, e32 = float(r["e23"]), float(r["e32"])
        except (KeyError, ValueError):
            continue
        if not (math.isfinite(e23) and math.isfinite(e32)) or math.hypot(x, z) < min_baseline_m:
            continue
        c2 = Pose(x, z, phi)
        out += [abs(e23 - (epipole(c2, TARGET, alpha) + x0)),
                abs(e32 - (epipole(TARGET, c2, alpha) + x0))]
    return np.array(out, dtype=float)


def epipole_error_px(run_dir: str | Path, min_baseline_m: float = MIN_BASELINE_M) -> float:
    """The median epipole error (px) of the run in ``run_dir``; NaN when it has no period to count
    (or no readable log.csv and scenario.toml)."""
    run_dir = Path(run_dir)
    try:
        cam = load(run_dir / "scenario.toml").camera
        with open(run_dir / "log.csv", newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, ScenarioError):
        return math.nan
    err = epipole_errors(rows, cam.camera.alpha, float(cam.principal_px[0]), min_baseline_m)
    return float(np.median(err)) if len(err) else math.nan
