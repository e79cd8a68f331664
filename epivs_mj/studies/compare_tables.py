"""The text of ``compare.md``: a table per law (and per condition) and the claims with their
verdicts."""

from __future__ import annotations

from collections.abc import Sequence

from epivs_mj.studies.compare_claims import claims, fmt
from epivs_mj.studies.compare_runs import Run, groups, summarize

#: Table columns: summary key, header, format (None: the success cell).
_TABLE = (
    ("runs", "runs", "{:d}"), ("success", "success", None),
    ("pos_med_cm", "position median (cm)", "{:.2f}"), ("pos_p95_cm", "position p95 (cm)", "{:.2f}"),
    ("head_med_deg", "heading median (deg)", "{:.3f}"), ("head_p95_deg", "heading p95 (deg)", "{:.3f}"),
    ("path_ratio_med", "path ratio median", "{:.3f}"), ("reverse_med_m", "reverse median (m)", "{:.3f}"),
    ("max_v", "max abs v (m/s)", "{:.3f}"), ("max_w", "max abs w (rad/s)", "{:.3f}"),
    ("time_med_s", "time median (s)", "{:.2f}"),
    ("step1_med_s", "step 1 median (s)", "{:.2f}"), ("step2_med_s", "step 2 median (s)", "{:.2f}"),
    ("settle_med_s", "settle median (s)", "{:.2f}"), ("settle_max_s", "settle max (s)", "{:.2f}"),
)




def _cells(s: dict[str, float]) -> list[str]:
    out = []
    for key, _, spec in _TABLE:
        if spec is None:
            out.append(f"{s['converged']}/{s['runs']} ({fmt(100 * s['success'], '{:.0f}')}%)")
        else:
            out.append(fmt(s[key], spec))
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



def markdown(runs: Sequence[Run], name: str = "", label: str = "law") -> str:
    """The text of compare.md."""
    keys = [k for k, _ in runs[0].condition] if runs else []
    out = [f"# {name or 'sweep'}: the laws compared\n",
           f"{len(runs)} runs, {len(groups(runs))} values of `{label}`. Success: the run converged. "
           "Errors: the final state's distance and heading to the target, over the runs that have "
           "them; path ratio: path length over the start distance; reverse: distance driven "
           "backwards; max |v|, |w|: the largest over the runs; time: sim time to the stop; step 1, "
           "step 2: their durations, settle: the time to the stop of the runs that converged "
           "(metrics.json step1_s, step2_s, settle_s). "
           "Rules and sources: `epivs_mj/studies/compare.py`.\n",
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

