"""The runs of a sweep: its jobs, running them, and ``DIR/results.csv``.

Job order: grid combinations (``itertools.product`` in file order), then ``[[conditions]]`` (file
order), then starts (``[[starts]]`` in file order, then the random ones), then repeats. Each run
writes ``DIR/runs/<run_id>`` as ``epivs-mj run`` does; ``run_id`` is the job index and a short
hash of the resolved scenario, so re-running a sweep into the same DIR skips every run whose
folder already has a ``metrics.json`` (resume). ``DIR/results.csv`` (one row per run, in job
order) is rewritten atomically after every completed run. The runs go through
``studies.executor`` (local worker processes or Dask).

A combination that the scenario rejects (e.g. a rate whose period is not a whole number of
timesteps) or a run that fails is a row with ``stop_reason = error`` and a ``message``; the sweep
goes on. A run whose worker process died is run again on another, up to ``retries`` times; one
whose worker died on every try is a row with ``stop_reason = worker_lost`` and a message naming
the signal or exit code and the tries (``studies.executor``); it has no metrics.json, so that a
re-run runs it again.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from epivs_mj.config.scenario import Scenario, ScenarioError, check_runnable, dumps, from_dict
from epivs_mj.outputs import record
from epivs_mj.studies.executor import DEFAULT_RETRIES, fault_hook, run_all
from epivs_mj.studies.sweep_file import START_KEYS, Sweep, cell, overridden

#: results.csv columns after the grid keys (fixed part of the contract); ``goal_reached`` and
#: ``message`` come last.
START_COLUMNS = ("seed", "start.x", "start.z", "start.phi_deg")
RESULT_COLUMNS = ("converged", "stop_reason", "position_m", "heading_deg", "sim_time_s",
                  "wall_time_s", "run_dir", "law", "path_length_m", "path_ratio", "reverse_m",
                  "min_target_matches", "inlier_ratio23", "max_abs_v", "max_abs_w", "search_s",
                  "step1_s", "step2_s",
                  "settle_s", "route.keys_reached", "route.keys_total", "route.max_deviation_m",
                  "goal_reached", "message")

#: results.csv columns copied from metrics.json as they are (``run.stats.Stats.metrics``).
METRIC_COLUMNS = ("law", "path_length_m", "path_ratio", "reverse_m", "min_target_matches",
                  "inlier_ratio23",
                  "max_abs_v", "max_abs_w", "search_s", "step1_s", "step2_s", "settle_s")

#: results.csv columns of a route run (``route.*`` of metrics.json; empty for other runs).
ROUTE_COLUMNS = ("keys_reached", "keys_total", "max_deviation_m")


# --- jobs ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One run of a sweep: everything a worker needs (picklable)."""

    index: int
    run_id: str
    params: dict[str, Any]          # results.csv cells for the grid keys, seed and start
    out_dir: str                    # absolute DIR/runs/<run_id>
    scenario: Scenario | None       # None when the combination is invalid
    error: str = ""                 # why the combination is invalid


def _short_hash(text: str) -> str:
    return hashlib.sha1(text.encode()).hexdigest()[:8]


def make_jobs(sw: Sweep, out: Path) -> list[Job]:
    """Every run of ``sw`` in job order (grid combinations, starts, repeats)."""
    keys = list(sw.grid)
    combos = list(itertools.product(*(sw.grid[k] for k in keys))) if keys else [()]
    starts = sw.start_list()
    base = overridden(sw.base_data, sw.sets)
    jobs = []
    for combo, cond, start, r in itertools.product(combos, sw.condition_list(), starts,
                                                   range(sw.repeats)):
        over = dict(zip(keys, combo, strict=True))
        if cond is not None:
            over.update(cond.sets)
        if start is not None:
            over.update(zip(START_KEYS, start[:3], strict=True))
        data = overridden(base, over)
        seed0 = data.get("seed", 0)
        seed = seed0 + r if isinstance(seed0, int) and not isinstance(seed0, bool) else seed0
        data["seed"] = seed
        index = len(jobs)
        scn, error = None, ""
        try:
            scn = from_dict(data, sw.path.name)
            check_runnable(scn, sw.path.name)
            digest = _short_hash(dumps(scn))
        except ScenarioError as exc:
            scn, error = None, str(exc)
            digest = _short_hash(json.dumps(over, sort_keys=True, default=str) + f"seed={seed}")
        run_id = f"{index:04d}-{digest}"
        st = data.get("start", {})
        params = {k: cell(v) for k, v in over.items() if k not in START_KEYS
                  and (cond is None or k not in cond.sets)}
        if cond is not None:
            params["condition"] = cond.name
        params["seed"] = seed
        for k in START_KEYS:  # a route starts at the route's start: no [start] to report
            params[k] = "" if scn is not None and scn.route.active else (
                getattr(scn.start, k[6:]) if scn is not None else st.get(k[6:], ""))
        if sw.starts:
            params["start.name"] = start[3] if start is not None else ""
        jobs.append(Job(index, run_id, params, str(out / "runs" / run_id), scn, error))
    return jobs


def _row(job: Job, **result: Any) -> dict[str, Any]:
    row = dict(job.params)
    row["run_dir"] = f"runs/{job.run_id}"
    row.update(result)
    return row


def _row_from_metrics(job: Job, m: dict) -> dict[str, Any]:
    fe = m.get("final_error", {})
    return _row(job, converged=m["converged"], stop_reason=m["stop_reason"],
                position_m=fe.get("position_m"), heading_deg=fe.get("heading_deg"),
                sim_time_s=m.get("sim_time_s"), wall_time_s=m.get("wall_time_s"),
                goal_reached=m.get("goal_reached"), message=m.get("message", ""),
                **{k: m.get(k) for k in METRIC_COLUMNS},
                **{f"route.{k}": (m.get("route") or {}).get(k) for k in ROUTE_COLUMNS})


def error_row(job: Job, message: str, wall: float = 0.0, reason: str = "error") -> dict[str, Any]:
    """The row of a run that could not run or failed outside the loop (``reason``: its stop_reason)."""
    law = job.scenario.controller.law if job.scenario is not None else None
    return _row(job, converged=False, stop_reason=reason, position_m=None, heading_deg=None,
                sim_time_s=None, wall_time_s=wall, goal_reached=False, message=message,
                **{k: law if k == "law" else None for k in METRIC_COLUMNS})


def lost_row(job: Job, message: str) -> dict[str, Any]:
    """The row of a run whose worker process died on every try (``stop_reason = worker_lost``)."""
    return error_row(job, message, reason="worker_lost")


def finished(job: Job) -> dict[str, Any] | None:
    """The row of a run already done (its folder has a readable metrics.json), else None."""
    p = Path(job.out_dir) / "metrics.json"
    try:
        return _row_from_metrics(job, json.loads(p.read_text()))
    except (OSError, ValueError, KeyError):
        return None


def run_one(job: Job) -> dict[str, Any]:
    """Run one job in this process (a worker) and return its results.csv row; never raises."""
    t0 = time.perf_counter()
    if job.scenario is None:
        return error_row(job, job.error)
    try:
        from epivs_mj.run.loop import run

        metrics = run(job.scenario, Path(job.out_dir), progress=fault_hook(job.index, job.out_dir))
        return _row_from_metrics(job, metrics)
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, never the end of the sweep
        return error_row(job, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)


# --- results ---------------------------------------------------------------------------------------


def number(v: Any) -> float | None:
    """A results.csv cell as a finite float; None for empty, text or non-finite cells."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def columns(sw: Sweep) -> list[str]:
    """results.csv header: grid keys (file order), seed and start (``start.name`` with
    ``[[starts]]``), then the result columns."""
    grid = [k for k in sw.grid if k not in START_COLUMNS]
    cond = ["condition"] if sw.conditions else []
    named = ["start.name"] if sw.starts else []
    return grid + cond + list(START_COLUMNS) + named + list(RESULT_COLUMNS)


def results_csv(cols: list[str], rows: list[dict]) -> str:
    """CSV text of ``rows`` (floats repr-exact, None/NaN empty)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([record.fmt(r.get(c)) for c in cols])
    return buf.getvalue()


def execute(sw: Sweep, out: Path, workers: int, scheduler: str | None = None,
            on_done: Callable[[dict, bool], None] | None = None, retries: int = DEFAULT_RETRIES
            ) -> list[dict]:
    """Run every job of ``sw`` not already finished in ``out``; returns the rows in job order.

    ``on_done(row, resumed)`` is called once per job as it completes (or is found finished); a run
    whose worker died runs again up to ``retries`` times.
    """
    (out / "runs").mkdir(parents=True, exist_ok=True)
    jobs = make_jobs(sw, out)
    cols = columns(sw)
    rows: dict[int, dict] = {}

    def done(job: Job, row: dict, resumed: bool = False) -> None:
        rows[job.index] = row
        record.write_atomic(out / "results.csv", results_csv(cols, [rows[i] for i in sorted(rows)]))
        if on_done is not None:
            on_done(row, resumed)

    todo = []
    for job in jobs:
        row = finished(job) if job.scenario is not None else None
        if row is not None:
            done(job, row, True)
        elif job.scenario is None:
            done(job, error_row(job, job.error), False)
        else:
            todo.append(job)
    run_all(run_one, todo, done, workers=workers, scheduler=scheduler, failed=error_row,
            key=lambda j: j.run_id, retries=retries, lost=lost_row)
    record.write_atomic(out / "results.csv", results_csv(cols, [rows[i] for i in sorted(rows)]))
    return [rows[i] for i in sorted(rows)]
