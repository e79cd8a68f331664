"""Parameter sweeps: ``epivs-mj sweep SWEEP.toml --out DIR [--workers N] [--scheduler ADDRESS]``.

A sweep is a base scenario and what varies (``[grid]``, ``[[conditions]]``, ``[random]`` starts,
``[[starts]]``, ``[sets]``, ``repeats``): ``studies.sweep_file`` reads the file (its docstring
shows one). The runs (``studies.sweep_runs``) go to ``DIR/runs/<run_id>``, one row each in
``DIR/results.csv``, in job order (grid combinations, conditions, starts, repeats); re-running
into the same DIR resumes. ``DIR/plots`` holds the summary plots (``studies.sweep_plots``); when
the grid varies ``controller.law``, ``DIR/compare.md`` compares the laws (``studies.compare``);
when the grid or the conditions vary a real camera's key, ``DIR/camera_realism.md`` reports each
condition (``studies.camera_report``); when they vary ``vision.features`` or ``scene``,
``DIR/features.md`` (``studies.features_report``).

Runs go to local worker processes (spawned, one per core by default; a worker imports the package
once and runs many jobs; one that dies is replaced and its run tried again, up to ``--retries``
times, default 2) or, with ``--scheduler``, to Dask
distributed (``--scheduler local`` starts a ``LocalCluster`` of ``--workers`` single-threaded
processes), both through ``studies.executor``. With more than one worker ``LP_NUM_THREADS=1`` is
set (unless already set) so that each worker's Mesa llvmpipe renders on one thread instead of every
worker spawning a thread per core.

A combination that the scenario rejects (e.g. a rate whose period is not a whole number of
timesteps) or a run that fails is a row with ``stop_reason = error`` and a ``message``; the sweep
goes on; a run whose worker died on every try is a ``worker_lost`` row. Exit codes: 0 every run
ran (converged or not), 1 some runs failed (``error`` or ``worker_lost`` rows), 2 bad sweep file or
options, 130 interrupted.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

from epivs_mj.config import shipped
from epivs_mj.config.scenario import ScenarioError
from epivs_mj.outputs import record
from epivs_mj.studies.executor import DEFAULT_RETRIES
from epivs_mj.studies.sweep_file import RandomStarts, Start, Sweep, load_sweep, tomllib
from epivs_mj.studies.sweep_plots import plot
from epivs_mj.studies.sweep_runs import Job, execute, make_jobs, number, run_one

#: The stop reasons of a run that failed (exit 1): it did not run, or its workers died.
FAILED = ("error", "worker_lost")

#: Names kept importable from here (tests, ``api``, ``bench``); the rest live in the sweep_* modules.
__all__ = ["Job", "RandomStarts", "Start", "Sweep", "add_parser", "cmd_sweep", "execute", "load_sweep",
           "make_jobs", "plot", "run_one", "summary", "tomllib"]


def summary(rows: list[dict], wall: float, resumed: int) -> str:
    """One line: runs, converged, failed, median final error, wall time."""
    import statistics

    conv = sum(bool(r.get("converged")) for r in rows)
    failed = sum(r.get("stop_reason") in FAILED for r in rows)
    errs = [number(r.get("position_m")) for r in rows]
    errs = [e for e in errs if e is not None]
    med = f"{statistics.median(errs) * 100:.2f} cm" if errs else "n/a"
    extra = f", {resumed} resumed" if resumed else ""
    return (f"{len(rows)} runs, {conv} converged, {failed} failed{extra}, median position error {med}, "
            f"wall {wall:.1f} s")


def cmd_sweep(args: argparse.Namespace) -> int:
    """``epivs-mj sweep``: run a sweep file; exit 0 all ran, 1 some failed (or lost), 2 bad input."""
    path = shipped.resolve(args.sweep, "sweep")
    sw = load_sweep(path)
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
    if args.retries < 0:
        raise ScenarioError(f"--retries: must be >= 0, got {args.retries}")
    workers = args.workers or os.cpu_count() or 1
    out = record.prepare_out(args.out, "runs")
    record.write_atomic(out / "sweep.toml", path.read_text())
    n_jobs = (math.prod(len(v) for v in sw.grid.values()) * len(sw.condition_list())
              * len(sw.start_list()) * sw.repeats)
    from tqdm import tqdm

    bar = tqdm(total=n_jobs, unit="run", disable=True if args.quiet else None, file=sys.stderr,
               leave=False)
    resumed = 0

    def on_done(row: dict, was_resumed: bool) -> None:
        nonlocal resumed
        resumed += was_resumed
        bar.update(1)

    t0 = time.perf_counter()
    try:
        rows = execute(sw, out, workers, args.scheduler, on_done, args.retries)
    finally:
        bar.close()
    plot(sw, rows, out)
    from epivs_mj.studies import camera_report, compare, features_report

    compare.maybe_report(sw.grid, rows, out, sw.name)  # compare.md and plots when the law varies
    camera_report.maybe_report(sw, rows, out)  # camera_realism.md when a real camera's key varies
    features_report.maybe_report(sw, rows, out)  # features.md when the features or scene vary
    if not args.quiet:
        print(f"{sw.name}: {summary(rows, time.perf_counter() - t0, resumed)} -> {out / 'results.csv'}")
    return 1 if any(r.get("stop_reason") in FAILED for r in rows) else 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``sweep`` on the CLI's subparsers."""
    p = subparsers.add_parser("sweep", help="run a parameter sweep (grid, random starts, repeats)",
                              description="Run every combination of a sweep file; results.csv, "
                              "runs/<run_id>/ and plots/ in --out. Re-running resumes.")
    p.add_argument("sweep", help="sweep TOML file (base, [grid], [random], [[starts]], "
                   "[[conditions]], [sets], repeats), or a shipped sweep's name (studies/noise)")
    p.add_argument("--out", required=True, help="sweep folder")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address, or 'local' for a LocalCluster of --workers processes")
    p.add_argument("--retries", type=int, default=DEFAULT_RETRIES, metavar="N",
                   help=f"run a run again up to N times when its worker process dies (default "
                   f"{DEFAULT_RETRIES}); "
                   "one that dies every time is a worker_lost row")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary line")
    p.set_defaults(func=cmd_sweep)
    return p
