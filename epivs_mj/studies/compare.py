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
matplotlib only inside the plotting functions.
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

#: The grid key whose variation triggers the report; rows are grouped by it.
GROUP_KEY = "controller.law"
#: Where a row's group is looked for when no group key is given: the grid column, the metrics column.
GROUP_COLUMNS = ("controller.law", "law")

PAPER, TWO_VIEW, MARIOTTINI, PBVS = "becerra2011", "becerra2008", "mariottini2007", "pbvs"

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
    "path_length_m", "path_ratio", "reverse_m", "min_target_matches", "max_abs_v", "max_abs_w"))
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
        for k in ("position_m", "heading_deg", "sim_time_s"):
            figs[k] = num(r.get(k))
        m = _json(run_dir / "metrics.json") if run_dir else {}
        raw = num(m.get("max_abs_v_unsaturated"))
        figs["max_abs_v_unsaturated"] = raw if math.isfinite(raw) else figs["max_abs_v"]
        figs["v_max"] = _v_max(run_dir) if run_dir else math.nan
        cond = tuple((k, str(r.get(k))) for k in keys)
        runs.append(Run(r, group_of(r, group), cond, start, figs, path))
    return runs


# --- statistics -----------------------------------------------------------------------------------


def _vals(runs: Iterable[Run], key: str) -> np.ndarray:
    a = np.array([r.figs.get(key, math.nan) for r in runs], dtype=float)
    return a[np.isfinite(a)]


def median(runs: Iterable[Run], key: str) -> float:
    """Median of a figure over the runs that have it (NaN when none)."""
    a = _vals(runs, key)
    return float(np.median(a)) if a.size else math.nan


def p95(runs: Iterable[Run], key: str) -> float:
    """95th percentile (linear) of a figure over the runs that have it."""
    a = _vals(runs, key)
    return float(np.percentile(a, 95)) if a.size else math.nan


def peak(runs: Iterable[Run], key: str) -> float:
    """Largest value of a figure over the runs that have it."""
    a = _vals(runs, key)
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
    }


def groups(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """Runs by group, groups in order of first appearance."""
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(r.group, []).append(r)
    return out


# --- compare.md -----------------------------------------------------------------------------------

#: Table columns: summary key, header, format (None: the success cell).
_TABLE = (
    ("runs", "runs", "{:d}"), ("success", "success", None),
    ("pos_med_cm", "position median (cm)", "{:.2f}"), ("pos_p95_cm", "position p95 (cm)", "{:.2f}"),
    ("head_med_deg", "heading median (deg)", "{:.3f}"), ("head_p95_deg", "heading p95 (deg)", "{:.3f}"),
    ("path_ratio_med", "path ratio median", "{:.3f}"), ("reverse_med_m", "reverse median (m)", "{:.3f}"),
    ("max_v", "max abs v (m/s)", "{:.3f}"), ("max_w", "max abs w (rad/s)", "{:.3f}"),
    ("time_med_s", "time median (s)", "{:.2f}"),
)


def _fmt(v: float, spec: str) -> str:
    return "n/a" if isinstance(v, float) and not math.isfinite(v) else spec.format(v)


def _cells(s: dict[str, float]) -> list[str]:
    out = []
    for key, _, spec in _TABLE:
        if spec is None:
            out.append(f"{s['converged']}/{s['runs']} ({_fmt(100 * s['success'], '{:.0f}')}%)")
        else:
            out.append(_fmt(s[key], spec))
    return out


def table(runs: Sequence[Run], by: Sequence[str] = (), label: str = "law") -> str:
    """A markdown table: one row per group (and per value of the ``by`` condition keys)."""
    head = [label, *by, *(name for _, name, _ in _TABLE)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g, rs in groups(runs).items():
        cells: dict[tuple[str, ...], list[Run]] = {}
        for r in rs:
            c = dict(r.condition)
            cells.setdefault(tuple(c.get(k, "") for k in by), []).append(r)
        for values, sub in cells.items():
            lines.append("| " + " | ".join([g or "(none)", *values, *_cells(summarize(sub))]) + " |")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims with the figures measured and a verdict."""

    key: str
    title: str
    rule: str
    verdict: str
    figures: str


def _cm(v: float) -> str:
    return _fmt(100 * v, "{:.2f} cm")


def claim_a(runs: Sequence[Run]) -> Claim:
    """(a) depth correction: becerra2011's median position error vs becerra2008's depth error."""
    title = "(a) depth correction, unlike the two-view SMC of ref. [20]"
    rule = (f"met when {PAPER}'s median final position error is below {TWO_VIEW}'s median final "
            "depth error |z| (all runs of each law)")
    law = groups(runs)
    a, b = law.get(PAPER, []), law.get(TWO_VIEW, [])
    if not _vals(a, "position_m").size or not _vals(b, "depth_m").size:
        missing = [n for n, rs in ((PAPER, a), (TWO_VIEW, b)) if not rs]
        why = f" (no {' or '.join(missing)} runs)" if missing else " (no final errors)"
        return Claim("a", title, rule, NOT_MEASURED, f"nothing to compare{why}")
    pa, za, pb, zb = (median(a, "position_m"), median(a, "depth_m"), median(b, "position_m"),
                      median(b, "depth_m"))
    fig = (f"{PAPER}: median position error {_cm(pa)}, depth |z| {_cm(za)}, success "
           f"{_pct(success(a))} ({len(a)} runs); {TWO_VIEW}: median position error {_cm(pb)}, "
           f"depth |z| {_cm(zb)}, success {_pct(success(b))} ({len(b)} runs)")
    return Claim("a", title, rule, "met" if pa < zb else "not met", fig)


def _pct(v: float) -> str:
    return _fmt(100 * v, "{:.0f}%")


def claim_b(runs: Sequence[Run]) -> Claim:
    """(b) direct path, bounded v through the singularity: becerra2011 vs mariottini2007."""
    title = ("(b) a direct path with bounded velocities through the singularity, where [7] steers "
             "away and backs in")
    rule = (f"on the starts whose heading is within {SINGULAR_DEG:g} deg of the bearing to the target: "
            f"met when {PAPER} converges in at least {CLAIM_SUCCESS:.0%} of them, its median path "
            f"ratio is below {MARIOTTINI}'s, its median reverse distance is not above {MARIOTTINI}'s, "
            "and its largest |v| before saturation is within controller.v_max")
    sing = [r for r in runs if abs(r.off_bearing_deg()) <= SINGULAR_DEG]  # False for NaN starts
    law = groups(sing)
    a, b = law.get(PAPER, []), law.get(MARIOTTINI, [])
    if not a or not b:
        missing = [n for n, rs in ((PAPER, a), (MARIOTTINI, b)) if not rs]
        why = ("no start at or near the singularity" if not sing
               else f"no {' or '.join(missing)} runs from the singular starts")
        return Claim("b", title, rule, NOT_MEASURED, why)
    ra, rb = median(a, "path_ratio"), median(b, "path_ratio")
    ba, bb = median(a, "reverse_m"), median(b, "reverse_m")
    va, vb, vraw, vmax = (peak(a, "max_abs_v"), peak(b, "max_abs_v"), peak(a, "max_abs_v_unsaturated"),
                          peak(a, "v_max"))
    starts = len({r.start for r in sing})
    fig = (f"{starts} start(s), {len(a)} {PAPER} and {len(b)} {MARIOTTINI} runs; {PAPER}: success "
           f"{_pct(success(a))}, path ratio {_fmt(ra, '{:.3f}')}, reverse {_fmt(ba, '{:.3f}')} m, max |v| "
           f"{_fmt(va, '{:.3f}')} m/s ({_fmt(vraw, '{:.3f}')} before saturation, v_max "
           f"{_fmt(vmax, '{:.2f}')}); {MARIOTTINI}: success {_pct(success(b))}, path ratio "
           f"{_fmt(rb, '{:.3f}')}, reverse {_fmt(bb, '{:.3f}')} m, max |v| {_fmt(vb, '{:.3f}')} m/s")
    ok = (success(a) >= CLAIM_SUCCESS and ra < rb and ba <= bb and math.isfinite(vraw)
          and (not math.isfinite(vmax) or vraw <= vmax))
    return Claim("b", title, rule, "met" if ok else "not met", fig)


def _per_condition(runs: Sequence[Run], keys: Sequence[str], laws: Sequence[str]) -> tuple[list, str]:
    """Runs of each law by the values of ``keys``; the figures as text, one condition a line."""
    conds: dict[tuple[str, ...], dict[str, list[Run]]] = {}
    for r in runs:
        if r.group in laws:
            c = dict(r.condition)
            conds.setdefault(tuple(c[k] for k in keys), {}).setdefault(r.group, []).append(r)
    lines = []
    for values, law in conds.items():
        label = ", ".join(f"{k} = {v}" for k, v in zip(keys, values, strict=True))
        parts = [f"{n}: success {_pct(success(law[n]))}, median position error "
                 f"{_cm(median(law[n], 'position_m'))}" for n in laws if n in law]
        lines.append(f"  - {label}: " + "; ".join(parts))
    return list(conds.values()), "per condition\n" + "\n".join(lines)


def _robust_claim(key: str, title: str, runs: Sequence[Run], keys: Sequence[str], what: str,
                  others: Sequence[str]) -> Claim:
    """(c) and (d): becerra2011's success and median error in every condition of ``keys``."""
    rule = (f"met when {PAPER} converges in at least {CLAIM_SUCCESS:.0%} of the runs of every {what} "
            f"condition with a median final position error within {CLAIM_POSITION_M * 100:g} cm")
    if not keys:
        return Claim(key, title, rule, NOT_MEASURED, f"the grid varies no {what} key")
    conds, text = _per_condition(runs, keys, [PAPER, *others])
    paper = [c[PAPER] for c in conds if PAPER in c]
    if len(paper) < 2:
        return Claim(key, title, rule, NOT_MEASURED, f"fewer than two {what} conditions with {PAPER} runs")
    ok = all(success(rs) >= CLAIM_SUCCESS and median(rs, "position_m") <= CLAIM_POSITION_M for rs in paper)
    return Claim(key, title, rule, "met" if ok else "not met", text)


def claim_c(runs: Sequence[Run]) -> Claim:
    """(c) no calibration: becerra2011 over the focal-length (principal point) conditions, pbvs beside."""
    varying = dict(runs[0].condition) if runs else {}
    keys = [k for k in CALIBRATION_KEYS if k in varying]
    return _robust_claim("c", "(c) no calibration: robust to the focal length and the principal point",
                         runs, keys, "calibration", [PBVS])


def claim_d(runs: Sequence[Run]) -> Claim:
    """(d) robustness to image noise: becerra2011 over the camera.noise_px levels."""
    levels = {num(dict(r.condition).get(NOISE_KEY)) for r in runs}
    keys = [NOISE_KEY] if len(levels) > 1 and any(v > 0 for v in levels) else []
    others = [g for g in groups(runs) if g != PAPER]
    return _robust_claim("d", "(d) robust to image noise", runs, keys, "image-noise", others)


def claims(runs: Sequence[Run]) -> list[Claim]:
    """Claims (a)-(d) of issue 12 with their verdicts."""
    return [claim_a(runs), claim_b(runs), claim_c(runs), claim_d(runs)]


def markdown(runs: Sequence[Run], name: str = "", label: str = "law") -> str:
    """The text of compare.md."""
    keys = [k for k, _ in runs[0].condition] if runs else []
    out = [f"# {name or 'sweep'}: the laws compared\n",
           f"{len(runs)} runs, {len(groups(runs))} values of `{label}`. Success: the run converged. "
           "Errors: the final state's distance and heading to the target, over the runs that have "
           "them; path ratio: path length over the start distance; reverse: distance driven "
           "backwards; max |v|, |w|: the largest over the runs; time: sim time to the stop. "
           "Rules and sources: `epivs_mj/compare.py`.\n",
           f"## By {label}\n", table(runs, label=label)]
    if keys:
        out.append("## By condition\n")
        for k in keys:
            out += [f"### {label} x {k}\n", table(runs, [k], label)]
        if len(keys) > 1:
            out += ["### Every condition\n", table(runs, keys, label)]
    out.append("## Claims\n")
    for c in claims(runs):
        out.append(f"### {c.title}\n\n- rule: {c.rule}\n- measured: {c.figures}\n- **{c.verdict}**\n")
    return "\n".join(out)


# --- plots ----------------------------------------------------------------------------------------


def _starts(runs: Sequence[Run]) -> list[tuple[float, float, float]]:
    return list(dict.fromkeys(r.start for r in runs))


def reference_runs(runs: Sequence[Run]) -> list[Run]:
    """The runs of one condition (the first run's) and its first seed: one per (start, group)."""
    if not runs:
        return []
    cond = runs[0].condition
    seen: dict[tuple, Run] = {}
    for r in runs:
        if r.condition == cond:
            seen.setdefault((r.start, r.group), r)
    return list(seen.values())


_STYLES = ("-", "--", "-.", ":")


def paths_figure(runs: Sequence[Run], label: str = "law"):
    """Fig. 5 for every law: one panel per start, each group's path in its colour, the target."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    ref = reference_runs(runs)
    starts = _starts(ref)
    names = list(groups(runs))
    cols = min(max(len(starts), 1), 4)
    rows = max(1, math.ceil(len(starts) / cols))
    fig = Figure(figsize=(3.6 * cols, 3.6 * rows + 0.6))
    for i, s in enumerate(starts):
        ax = fig.add_subplot(rows, cols, i + 1)
        x, z, phi = s
        arrow = 0.08 * max(math.hypot(x, z), 1.0)
        for r in ref:
            if r.start != s or not r.path:
                continue
            ok = np.isfinite(r.path["x"]) & np.isfinite(r.path["z"])
            j = names.index(r.group)
            px, pz = r.path["x"][ok], r.path["z"][ok]
            # earlier groups wider, so that paths on the same line stay visible
            ax.plot(px, pz, _STYLES[j % 4], lw=max(3.2 - 0.6 * j, 1.0), color=f"C{j % 10}", label=r.group,
                    zorder=2 + j)
            if px.size:
                ax.plot(px[-1:], pz[-1:], "x", color=f"C{j % 10}", ms=7, zorder=10)
        ax.plot([x], [z], "o", color="k", ms=4, zorder=11)
        ax.plot([x, x - arrow * math.sin(math.radians(phi))], [z, z + arrow * math.cos(math.radians(phi))],
                "-", color="k", lw=1, zorder=11)
        ax.plot([0.0, 0.0], [0.0, arrow], "-", color="r", lw=1.5, zorder=11)  # target heading: +z
        ax.plot([0.0], [arrow], "^", color="r", ms=6, zorder=11)
        ax.plot([0.0], [0.0], "*", color="r", ms=12, zorder=11)
        title = next((str(r.row.get("start.name")) for r in ref if r.start == s and r.row.get("start.name")),
                     "")
        ax.set_title(f"{title + ': ' if title else ''}({x:g}, {z:g}, {phi:.1f} deg)", fontsize=8)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    handles = [Line2D([], [], color=f"C{i % 10}", ls=_STYLES[i % 4], lw=2, label=n or "(none)")
               for i, n in enumerate(names)]
    cond = ", ".join(f"{k} = {v}" for k, v in (runs[0].condition if runs else ()))
    fig.legend(handles=handles, loc="upper center", ncol=min(len(names), 6), fontsize=8, title=label)
    fig.suptitle(cond, y=0.01, va="bottom", fontsize=8)
    return fig


#: Box-plot panels: figure key, axis label, scale.
BOX_PANELS = (("position_m", "final position error (m)", "log"),
              ("heading_deg", "final heading error (deg)", "log"),
              ("path_ratio", "path ratio", "linear"), ("reverse_m", "reverse distance (m)", "linear"),
              ("max_abs_v", "max |v| (m/s)", "linear"), ("max_abs_w", "max |w| (rad/s)", "linear"),
              ("sim_time_s", "sim time to stop (s)", "linear"))


def box_figure(runs: Sequence[Run], label: str = "law"):
    """Box plots of the per-run figures by group, one panel per figure."""
    from matplotlib.figure import Figure

    by = groups(runs)
    names = list(by)
    fig = Figure(figsize=(14.0, 6.4))
    for i, (key, ylabel, scale) in enumerate(BOX_PANELS):
        ax = fig.add_subplot(2, 4, i + 1)
        data = [_vals(by[n], key) for n in names]
        if scale == "log":
            data = [np.maximum(d, 1e-6) for d in data]
        pos = [j for j, d in enumerate(data) if d.size]
        if pos:
            ax.boxplot([data[j] for j in pos], positions=pos, widths=0.6)
        ax.set_xticks(range(len(names)), [n or "(none)" for n in names], rotation=30, fontsize=7)
        ax.set_xlim(-0.6, len(names) - 0.4)
        if pos:
            ax.set_yscale(scale)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"per-run figures by {label}", fontsize=10)
    return fig


def _save(fig, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.tight_layout(rect=(0, 0.03, 1, 0.93))
    fig.savefig(path, dpi=110)
    return path


# --- entry points ---------------------------------------------------------------------------------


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
    return [md, _save(paths_figure(runs, label), pdir / "paths_by_law.png"),
            _save(box_figure(runs, label), pdir / "box_by_law.png")]


def maybe_report(grid: dict[str, list], rows: Sequence[dict], out: Path, name: str = "") -> list[Path]:
    """The sweep's hook: :func:`write_report` when the grid varies :data:`GROUP_KEY`, else nothing."""
    if not varies(grid):
        return []
    return write_report(rows, out, grid, GROUP_KEY, name)
