"""``DIR/camera_realism.md``: a sweep over a real camera's effects, condition by condition.

The sweep's hook (``maybe_report``) writes it when the sweep varies a real camera's key
(``config.runnable.REAL_CAMERA_KEYS``, ``vision.undistort``, ``controller.distortion``) in its
``[grid]`` or ``[[conditions]]``. Its table is ``condition_report``'s: each condition (the
``condition`` column, else the varied grid keys) reports its runs, how many converged and reached
the goal, the p95 final position and heading errors, the median epipole error against eqs. (3)-(5)
(``epipole_errors``), the fewest I2-I3 matches, the median inlier ratio, the vision's cost per
frame and the other stops.

The paper's claim (c), robustness to the camera's calibration, extended to lens distortion, is
judged by a written rule (``CLAIM_RULE``): met when every run with a distorted lens seen as it
is (``vision.undistort = "none"``) ends within the goal's tolerances.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from epivs_mj.config.runnable import REAL_CAMERA_KEYS
from epivs_mj.config.scenario import ScenarioError, load
from epivs_mj.studies import condition_report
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


def _distorted_as_seen(run_dir: Path) -> bool | None:
    """Whether the run's lens is distorted and its corners go to F as seen; None if unreadable."""
    try:
        scn = load(run_dir / "scenario.toml")
    except (OSError, ScenarioError):
        return None
    return any(scn.camera.distortion) and scn.vision.undistort == "none"


def markdown(sw: Sweep, rows: Sequence[dict], out: Path) -> str:
    """The report's text."""
    out = Path(out)
    grid_keys = [k for k in sw.grid if k in CAMERA_KEYS]
    lines = [f"# {sw.name}: a real camera's effects", ""]
    if sw.description:
        lines += [sw.description, ""]
    table, _ = condition_report.table(rows, out, grid_keys)
    lines += [condition_report.intro(sw.path, len(rows)), "", *table]
    claim = [r for r in rows if r.get("run_dir") and _distorted_as_seen(out / r["run_dir"])]
    claim_ok = sum(condition_report.is_true(r.get("goal_reached")) for r in claim)
    lines += ["", "## Claim (c), extended to lens distortion", "", f"Rule: {CLAIM_RULE}.", ""]
    if not claim:
        lines.append("Not judged: no run has a distorted lens with vision.undistort = \"none\".")
    else:
        verdict = "met" if claim_ok == len(claim) else "not met"
        lines.append(f"**{verdict}**: {claim_ok} of {len(claim)} such runs ended within the goal's "
                     "tolerances.")
    return "\n".join(lines) + "\n"


def maybe_report(sw: Sweep, rows: Sequence[dict], out: Path) -> list[Path]:
    """The sweep's hook: ``DIR/camera_realism.md`` when ``sw`` varies a real camera's key."""
    if not varies(sw):
        return []
    return condition_report.write(out, "camera_realism.md", markdown(sw, rows, Path(out)))
