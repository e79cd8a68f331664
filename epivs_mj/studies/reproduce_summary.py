"""``summary.md`` of the reproduction: each entry's run judged (``Outcome``) and the table of them,
with the Fig. 7 tracking errors."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epivs_mj.config.scenario import Scenario
from epivs_mj.studies.reproduce_entries import Entry, RunData, cm_text, criterion, judge, num_text

#: summary.md table columns, in order.
COLUMNS = ("run", "mode (sensing/plant)", "paper's statement", "criterion", "converged",
           "position error (cm)", "heading error (deg)", "sim time (s)", "statement met")


@dataclass
class Outcome:
    """An entry, its run and the verdict."""

    entry: Entry
    scn: Scenario
    run_dir: Path
    metrics: dict
    met: bool
    notes: list[str]
    log: dict[str, np.ndarray]

    @property
    def data(self) -> RunData:
        return RunData(self.scn, self.metrics, self.log)


def _read_log(run_dir: Path) -> dict[str, np.ndarray]:
    from epivs_mj.outputs.plots import read_log

    p = run_dir / "log.csv"
    return read_log(p) if p.is_file() else {}


def outcome(e: Entry, scn: Scenario, run_dir: Path, metrics: dict) -> Outcome:
    """Judge a finished run from its folder's log.csv and its metrics."""
    log = _read_log(run_dir)
    met, notes = judge(e, RunData(scn, metrics, log))
    if metrics.get("stop_reason") == "error" and metrics.get("message"):
        notes = [*notes, str(metrics["message"])]
    return Outcome(e, scn, run_dir, metrics, met, notes, log)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def tracking_mse(log: dict[str, np.ndarray]) -> tuple[float, float]:
    """Mean squared tracking error of e23 and e32 against their references over step 1 (px^2)."""
    def col(n: str) -> np.ndarray:
        a = log.get(n)
        return a.astype(float) if a is not None and a.dtype.kind in "fiu" else np.array([])

    step = col("step")
    out = []
    for name in ("e23", "e32"):
        y, ref = col(name), col(name + "_ref")
        if step.size == 0 or y.size != step.size or ref.size != step.size:
            out.append(math.nan)
            continue
        d = (y - ref)[(step == 1) & np.isfinite(y) & np.isfinite(ref)]
        out.append(float(np.mean(d ** 2)) if d.size else math.nan)
    return out[0], out[1]


def summary_markdown(outcomes: list[Outcome], figures: list[Path], wall_s: float, workers: int) -> str:
    """The text of summary.md."""
    n_met = sum(o.met for o in outcomes)
    lines = [
        "# Reproduction of Becerra, López-Nicolás and Sagüés (IEEE T-RO 2011), Section 5",
        "",
        f"{n_met} of {len(outcomes)} runs meet the paper's statement; wall time {wall_s:.1f} s "
        f"({workers} worker{'s' if workers != 1 else ''}).",
        "",
        "The paper gives no numbers for its simulations beyond the figures, so each statement is "
        "turned into the explicit criterion of its row; the real experiment's \"less than 5 cm\" is "
        "taken as written, \"practically negligible\" orientation error as below 1 deg. References are "
        "to the paper's sections and figures (the text in shared/paper has no page numbers). Errors "
        "are the final pose's distance to the target and |heading| at the end of the run.",
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "|".join("---" for _ in COLUMNS) + "|",
    ]
    for o in outcomes:
        e, m = o.entry, o.metrics
        fe = m.get("final_error") or {}
        verdict = "yes" if o.met else "**no**"
        if o.notes:
            verdict += f" ({'; '.join(o.notes)})"
        row = (f"[{e.name}]({e.name}/)", f"{o.scn.sensing}/{o.scn.plant}", f"{e.statement} ({e.ref})",
               criterion(e), "yes" if m.get("converged") else f"no ({m.get('stop_reason')})",
               cm_text(fe.get("position_m")), num_text(fe.get("heading_deg"), 3),
               num_text(m.get("sim_time_s"), 2), verdict)
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    fig7 = [o for o in outcomes if o.entry.group == "fig7"]
    if fig7:
        lines += ["", "Fig. 7 (believed f_e = 6 mm): mean squared tracking error over step 1, as the paper "
                  "plots it.", "", "| true f (mm) | MSE e23 (px^2) | MSE e32 (px^2) |", "|---|---|---|"]
        for o in sorted(fig7, key=lambda o: o.scn.camera.focal_mm):
            a, b = tracking_mse(o.log)
            lines.append(f"| {o.scn.camera.focal_mm:g} | {num_text(a, 3)} | {num_text(b, 3)} |")
    lines += ["", "Runs: scenario file and overrides.", ""]
    for o in outcomes:
        sets = "".join(f" --set {s}" for s in o.entry.overrides)
        lines.append(f"- `{o.entry.name}`: `scenarios/{o.entry.scenario}`{sets}")
    if figures:
        lines += ["", "Figures: " + ", ".join(f"[{p.name}]({p.name})" for p in figures) +
                  "; each run's own figures are in `<run>/plots/`."]
    return "\n".join(lines) + "\n"

