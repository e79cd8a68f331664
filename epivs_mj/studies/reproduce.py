"""``epivs-mj reproduce --out DIR [--only NAME ...] [--workers N] [--quiet]``: the paper's scenarios.

Runs the simulations of Section 5.1 (Fig. 5's four starts, Fig. 7's true focal length 4..10 mm
against the believed 6 mm, Fig. 8's 0.5 px image noise) in the ideal modes, the settings of the
real experiment of Section 5.2 in the ideal modes, and its analogue on the MuJoCo robot with rendered
images (``scenarios/rendered/lab_direct.toml``). Every run is judged against what the paper states
for it, with the criterion written out in the table.

``DIR`` gets one run folder per entry (``DIR/<name>/`` as ``epivs-mj run`` writes it: ``log.csv``,
``metrics.json``, ``scenario.toml``, ``timing.csv``, ``plots/``), combined figures at the top level
(``fig5_paths.png``, ``fig7_focal.png``, ``fig8_noise.png``, ``real_experiment.png``, each when its
runs ran) and ``summary.md``: one table row per run. ``--only`` takes an entry name, a group
(``fig5``, ``fig7``, ``fig8``, ``real``) or a scenario file's stem (``fig7_focal``: all seven focal
lengths), and may be repeated. Exit codes: 0 every run met its statement, 1 some did not, 2 bad
input (a one-line ``ScenarioError``).

The entries and their checks are in ``studies.reproduce_entries``, summary.md in
``studies.reproduce_summary``, the combined figures in ``studies.reproduce_figures``; the runs go
through ``studies.executor`` (this process, or ``--workers`` spawned processes).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from epivs_mj.config.scenario import Scenario, ScenarioError
from epivs_mj.outputs import record
from epivs_mj.studies.executor import run_all
from epivs_mj.studies.reproduce_entries import (
    CHECKS,
    ENTRIES,
    FIG7_FOCALS_MM,
    SCENARIOS,
    Entry,
    RunData,
    cm_text,
    criterion,
    judge,
    num_text,
    scenario_of,
)
from epivs_mj.studies.reproduce_figures import FIGURES, combined_figures
from epivs_mj.studies.reproduce_summary import COLUMNS, Outcome, outcome, summary_markdown, tracking_mse

#: Names kept importable from here (tests and users); each lives in its reproduce_* module.
__all__ = ["CHECKS", "COLUMNS", "ENTRIES", "FIG7_FOCALS_MM", "FIGURES", "SCENARIOS", "Entry", "Job",
           "Outcome", "RunData", "add_parser", "cmd_reproduce", "combined_figures", "criterion",
           "execute", "judge", "outcome", "run_job", "scenario_of", "select", "summary_markdown",
           "tracking_mse"]


def select(only: list[str] | None) -> list[Entry]:
    """The entries ``--only`` names (entry, group or scenario stem), in table order; all without it."""
    if not only:
        return list(ENTRIES)
    known = {e.name for e in ENTRIES} | {e.group for e in ENTRIES} | {e.stem for e in ENTRIES}
    for name in only:
        if name not in known:
            import difflib

            near = difflib.get_close_matches(name, sorted(known), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise ScenarioError(f"--only {name}: unknown run{hint}; known: "
                                f"{', '.join(e.name for e in ENTRIES)}, or a group fig5, fig7, fig8, real")
    want = set(only)
    return [e for e in ENTRIES if {e.name, e.group, e.stem} & want]


# --- running -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One run for a worker (picklable)."""

    name: str
    scenario: Scenario
    out_dir: str


def run_job(job: Job) -> dict:
    """Run one entry in this process and write its plots; returns metrics.json's dict. Never raises."""
    t0 = time.perf_counter()
    try:
        from epivs_mj.run.loop import run

        metrics = run(job.scenario, Path(job.out_dir))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row of the table
        return {"name": job.name, "converged": False, "stop_reason": "error",
                "message": f"{type(exc).__name__}: {exc}", "final_error": {},
                "sim_time_s": None, "wall_time_s": time.perf_counter() - t0, "steps": 0}
    if metrics.get("steps", 0) > 0:
        try:
            from epivs_mj.outputs.plots import make_plots

            make_plots(Path(job.out_dir), ("png",))
        except Exception as exc:  # noqa: BLE001 - the run stands without its plots
            metrics["plot_error"] = f"{type(exc).__name__}: {exc}"
    return metrics


def _worker_failed(job: Job, message: str, reason: str = "error") -> dict:
    """The metrics of a job whose worker failed (``worker_lost``: its process died on every try)."""
    return {"name": job.name, "converged": False, "stop_reason": reason, "message": message,
            "final_error": {}, "steps": 0}


def _worker_lost(job: Job, message: str) -> dict:
    """The metrics of a job whose worker process died on every try."""
    return _worker_failed(job, message, "worker_lost")


def execute(jobs: list[Job], workers: int, on_done: Callable[[str, dict], None] | None = None
            ) -> dict[str, dict]:
    """Run ``jobs`` (in this process, or ``workers`` spawned processes); metrics by run name."""
    results: dict[str, dict] = {}

    def done(job: Job, m: dict) -> None:
        results[job.name] = m
        if on_done is not None:
            on_done(job.name, m)

    # the rendered runs are the long ones: start them first so that the pool ends together
    order = sorted(jobs, key=lambda j: j.scenario.sensing != "rendered")
    run_all(run_job, order, done, workers=workers, failed=_worker_failed, lost=_worker_lost,
            key=lambda j: j.name, in_process=workers <= 1 or len(order) <= 1)
    return results


# --- command line --------------------------------------------------------------------------------


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``epivs-mj reproduce``: 0 every run met its statement, 1 otherwise; bad input raises ScenarioError."""
    workers = getattr(args, "workers", None)
    workers = 1 if workers is None else workers
    if workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {workers}")
    entries = select(getattr(args, "only", None))
    scns = {e.name: scenario_of(e) for e in entries}
    out = record.prepare_out(args.out)
    quiet = bool(getattr(args, "quiet", False))
    jobs = [Job(e.name, scns[e.name], str((out / e.name).resolve())) for e in entries]

    from tqdm import tqdm

    bar = tqdm(total=len(jobs), unit="run", disable=True if quiet else None, file=sys.stderr, leave=False)

    def on_done(name: str, m: dict) -> None:
        bar.set_postfix_str(name, refresh=False)
        bar.update(1)

    t0 = time.perf_counter()
    try:
        results = execute(jobs, workers, on_done)
    finally:
        bar.close()
    outcomes = [outcome(e, scns[e.name], out / e.name, results[e.name]) for e in entries]
    figures = combined_figures(outcomes, out)
    wall = time.perf_counter() - t0
    record.write_atomic(out / "summary.md", summary_markdown(outcomes, figures, wall, workers))
    if not quiet:
        for o in outcomes:
            fe = o.metrics.get("final_error") or {}
            print(f"{o.entry.name}: {'met' if o.met else 'NOT met'} ({o.metrics.get('stop_reason')}, "
                  f"{cm_text(fe.get('position_m'))} cm, {num_text(fe.get('heading_deg'), 3)} deg)")
        n_met = sum(o.met for o in outcomes)
        print(f"reproduce: {n_met} of {len(outcomes)} statements met, wall {wall:.1f} s -> "
              f"{out / 'summary.md'}")
    return 0 if all(o.met for o in outcomes) else 1


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``reproduce`` on the CLI's subparsers."""
    p = subparsers.add_parser(
        "reproduce", help="run the paper's scenarios (Figs. 5, 7, 8, real experiment) and check them",
        description="Run the paper's Section 5 scenarios, write their figures and DIR/summary.md (final "
        "errors against the paper's statements). Exit 0 when every run meets its statement, 1 otherwise.")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (one run folder per entry)")
    p.add_argument("--only", action="append", default=None, metavar="NAME",
                   help="run only this entry, group (fig5, fig7, fig8, real) or scenario stem "
                   "(repeatable)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="worker processes (default 1: in this process)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary lines")
    p.set_defaults(func=cmd_reproduce)
    return p
