"""``DIR/camera_realism.md``: a sweep over a real camera's effects, condition by condition.

The sweep's hook (``maybe_report``) writes it when the sweep varies a real camera's key
(``config.runnable.REAL_CAMERA_KEYS``, ``vision.undistort``, ``controller.distortion``) in its
``[grid]`` or ``[[conditions]]``. Each condition (the ``condition`` column, else the varied grid
keys) reports its runs, how many converged and reached the goal, the p95 final position and
heading errors, and the median epipole error against eqs. (3)-(5) (``epipole_errors``).

The paper's claim (c), robustness to the camera's calibration, extended to lens distortion, is
judged by a written rule (``CLAIM_RULE``): met when every run with a distorted lens seen as it
is (``vision.undistort = "none"``) ends within the goal's tolerances.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from epivs_mj.config.runnable import REAL_CAMERA_KEYS
from epivs_mj.config.scenario import ScenarioError, load
from epivs_mj.studies.epipole_errors import MIN_BASELINE_M, epipole_error_px
from epivs_mj.studies.sweep_file import Sweep

#: The keys whose variation makes a sweep a camera-realism study.
CAMERA_KEYS = (*REAL_CAMERA_KEYS, "vision.undistort", "controller.distortion")
CLAIM_RULE = ("claim (c) extended to lens distortion is met when every run whose lens is "
              "distorted (camera.distortion not 0) and whose corners go to F as they are seen "
              "(vision.undistort = \"none\") ends within the goal's tolerances (goal_reached: "
              "goal.position_m and goal.heading_deg)")


def varies(sw: Sweep) -> bool:
    """Whether ``sw`` varies a real camera's key (its grid or its conditions)."""
    keys = set(sw.grid) | {k for c in sw.conditions for k in c.sets}
    return bool(keys & set(CAMERA_KEYS))


def _num(v) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f


def _p95(values: list[float]) -> float:
    a = np.array([v for v in values if math.isfinite(v)], dtype=float)
    return float(np.percentile(a, 95)) if len(a) else math.nan


def _fmt(v: float, digits: int = 2) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def _label(row: dict, grid_keys: list[str]) -> str:
    if row.get("condition"):
        return str(row["condition"])
    return ", ".join(f"{k} = {row.get(k)}" for k in grid_keys) or "all"


def _distorted_as_seen(run_dir: Path) -> bool | None:
    """Whether the run's lens is distorted and its corners go to F as seen; None if unreadable."""
    try:
        scn = load(run_dir / "scenario.toml")
    except (OSError, ScenarioError):
        return None
    return any(scn.camera.distortion) and scn.vision.undistort == "none"


def markdown(sw: Sweep, rows: Sequence[dict], out: Path) -> str:
    """The report's text."""
    grid_keys = [k for k in sw.grid if k in CAMERA_KEYS]
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(_label(r, grid_keys), []).append(r)
    lines = [f"# {sw.name}: a real camera's effects", ""]
    if sw.description:
        lines += [sw.description, ""]
    lines += [f"Written by `epivs-mj sweep {sw.path.name} --out DIR` ({len(rows)} runs). "
              f"Epipole error: the median of |e23|, |e32| against eqs. (3)-(5) at the true poses, "
              f"over the periods at least {MIN_BASELINE_M:g} m from the target.", "",
              "| condition | runs | converged | goal reached | p95 position (cm) | "
              "p95 heading (deg) | epipole error (px) | other stops |",
              "|---|---|---|---|---|---|---|---|"]
    claim_runs, claim_ok = 0, 0
    for name, rs in groups.items():
        conv = sum(str(r.get("converged")) in ("True", "true", "1") for r in rs)
        goal = sum(str(r.get("goal_reached")) in ("True", "true", "1") for r in rs)
        pos = _p95([100.0 * _num(r.get("position_m")) for r in rs])
        head = _p95([_num(r.get("heading_deg")) for r in rs])
        errs = [epipole_error_px(out / r["run_dir"]) for r in rs if r.get("run_dir")]
        errs = [e for e in errs if math.isfinite(e)]
        err = float(np.median(errs)) if errs else math.nan
        stops: dict[str, int] = {}
        for r in rs:
            if r.get("stop_reason") != "converged":
                stops[str(r.get("stop_reason"))] = stops.get(str(r.get("stop_reason")), 0) + 1
        other = ", ".join(f"{k} {n}" for k, n in sorted(stops.items())) or "-"
        lines.append(f"| {name} | {len(rs)} | {conv} | {goal} | {_fmt(pos)} | {_fmt(head)} | "
                     f"{_fmt(err)} | {other} |")
        for r in rs:
            if r.get("run_dir") and _distorted_as_seen(out / r["run_dir"]):
                claim_runs += 1
                claim_ok += str(r.get("goal_reached")) in ("True", "true", "1")
    lines += ["", "## Claim (c), extended to lens distortion", "", f"Rule: {CLAIM_RULE}.", ""]
    if claim_runs == 0:
        lines.append("Not judged: no run has a distorted lens with vision.undistort = \"none\".")
    else:
        verdict = "met" if claim_ok == claim_runs else "not met"
        lines.append(f"**{verdict}**: {claim_ok} of {claim_runs} such runs ended within the goal's "
                     "tolerances.")
    return "\n".join(lines) + "\n"


def maybe_report(sw: Sweep, rows: Sequence[dict], out: Path) -> list[Path]:
    """The sweep's hook: ``DIR/camera_realism.md`` when ``sw`` varies a real camera's key."""
    if not varies(sw):
        return []
    from epivs_mj.outputs import record

    md = Path(out) / "camera_realism.md"
    record.write_atomic(md, markdown(sw, rows, Path(out)))
    return [md]
