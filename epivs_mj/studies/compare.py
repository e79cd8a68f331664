"""The laws side by side (issue 12): ``DIR/compare.md`` and ``DIR/plots/`` of a sweep over the law.

When a sweep's grid varies ``controller.law``, ``epivs-mj sweep`` calls :func:`maybe_report`, which
writes

- ``compare.md``: one row per law (runs, success rate, median and p95 final position error in cm
  and heading error in deg, median path ratio, median reverse distance, largest |v| and |w|, median
  sim time to the stop); a table per other varying grid key (law x value) and, when several vary,
  one over every condition (law x combination); then the paper's claims (a)-(d), each with the
  figures measured here and a verdict by the rules below;
- ``plots/paths_by_law.png``: the path of every law from each start, one panel per start, laws
  overlaid (Fig. 5), in one condition (the first grid value of every other varying key, first seed);
- ``plots/box_by_law.png``: box plots of the per-run figures by law.

Where the figures come from. Final errors and sim time are results.csv's columns. ``path_ratio``
(path length over the start distance), ``reverse_m`` (distance driven backwards), ``max_abs_v``
and ``max_abs_w`` are taken from the row when it has them (the law metrics of issue 12 item 2),
else derived from the run's ``log.csv``: the path is the polyline of (x, z), a segment is backwards
when its displacement points against the heading (-sin phi, cos phi) at its start, and the speeds
are the largest |v|, |w| logged. The depth error is |z| of the log's last row (the final state).
A run that failed (``stop_reason = error``) counts in the runs and against the success rate;
medians and percentiles are over the runs that have the figure.

The claims and their rules (``met`` / ``not met``; ``not measured in this sweep`` when the rows
lack the laws or conditions a rule needs; never a figure that was not measured):

- (a) depth correction: met when becerra2011's median final position error is below becerra2008's
  median final depth error |z| (all runs of each law).
- (b) direct path with bounded velocities through the singularity, on the starts at or near the
  singularity (heading within :data:`SINGULAR_DEG` of the bearing to the target, atan2(x, -z)):
  met when becerra2011 converges in at least :data:`CLAIM_SUCCESS` of them, its median path ratio
  is below mariottini2007's, its median reverse distance is not above mariottini2007's, and its
  largest |v| before saturation (metrics.json ``max_abs_v_unsaturated``, else ``max_abs_v``) is
  within its ``controller.v_max`` (the run's scenario.toml, else the schema default).
- (c) no calibration, over the calibration conditions (values of :data:`CALIBRATION_KEYS`; at
  least two): met when becerra2011 converges in at least :data:`CLAIM_SUCCESS` of the runs of every
  condition with a median final position error within :data:`CLAIM_POSITION_M`; pbvs (which uses
  the believed intrinsics) is listed beside it.
- (d) robustness to image noise, over the ``camera.noise_px`` levels (at least two, one above 0):
  the same rule as (c), per noise level.

The group key is a parameter (default ``controller.law``, or the metrics' ``law`` column), so any
grid key can be compared in the same way (e.g. ``controller.escape_band``). numpy at import;
matplotlib only inside the plotting functions. The runs and their statistics are in
``studies.compare_runs``, the claims in ``studies.compare_claims``, compare.md's tables in
``studies.compare_tables``, the figures in ``studies.compare_plots``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from epivs_mj.studies.compare_claims import Claim, claim_a, claim_b, claim_c, claim_d, claims
from epivs_mj.studies.compare_plots import BOX_PANELS, box_figure, paths_figure, reference_runs, save
from epivs_mj.studies.compare_runs import (
    CALIBRATION_KEYS,
    CLAIM_POSITION_M,
    CLAIM_SUCCESS,
    GROUP_COLUMNS,
    GROUP_KEY,
    MARIOTTINI,
    NOISE_KEY,
    NOT_MEASURED,
    PAPER,
    PBVS,
    SINGULAR_DEG,
    START_KEYS,
    TWO_VIEW,
    Run,
    condition_keys,
    group_of,
    groups,
    load_runs,
    median,
    num,
    p95,
    path_figures,
    peak,
    read_path,
    success,
    summarize,
)
from epivs_mj.studies.compare_tables import markdown, table

#: Names kept importable from here (tests, ``sweep``); each lives in its compare_* module.
__all__ = ["BOX_PANELS", "CALIBRATION_KEYS", "CLAIM_POSITION_M", "CLAIM_SUCCESS", "GROUP_COLUMNS",
           "GROUP_KEY", "MARIOTTINI", "NOISE_KEY", "NOT_MEASURED", "PAPER", "PBVS", "SINGULAR_DEG",
           "START_KEYS", "TWO_VIEW", "Claim", "Run", "box_figure", "claim_a", "claim_b", "claim_c",
           "claim_d", "claims", "condition_keys", "group_of", "groups", "load_runs", "markdown",
           "maybe_report", "median", "num", "p95", "path_figures", "paths_figure", "peak", "read_path",
           "reference_runs", "success", "summarize", "table", "varies", "write_report"]


def varies(grid: dict[str, list], key: str | None = None) -> bool:
    """True when the grid gives ``key`` (default :data:`GROUP_KEY`) at least two distinct values."""
    values = grid.get(key or GROUP_KEY, [])
    return len({json.dumps(v, sort_keys=True, default=str) for v in values}) > 1


def write_report(rows: Sequence[dict], out: Path, grid: dict[str, list] | None = None,
                 group: str | None = None, name: str = "") -> list[Path]:
    """compare.md, plots/paths_by_law.png and plots/box_by_law.png in ``out``; the paths written."""
    from epivs_mj.outputs import record

    out = Path(out)
    label = "law" if (group or GROUP_KEY) in GROUP_COLUMNS else str(group)
    runs = load_runs(rows, out, grid, group)
    md = out / "compare.md"
    record.write_atomic(md, markdown(runs, name, label))
    pdir = out / "plots"
    pdir.mkdir(exist_ok=True)
    return [md, save(paths_figure(runs, label), pdir / "paths_by_law.png"),
            save(box_figure(runs, label), pdir / "box_by_law.png")]


def maybe_report(grid: dict[str, list], rows: Sequence[dict], out: Path, name: str = "") -> list[Path]:
    """The sweep's hook: :func:`write_report` when the grid varies :data:`GROUP_KEY`, else nothing."""
    if not varies(grid):
        return []
    return write_report(rows, out, grid, GROUP_KEY, name)
