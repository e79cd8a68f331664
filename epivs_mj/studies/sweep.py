"""Parameter sweeps: ``epivs-mj sweep SWEEP.toml --out DIR [--workers N] [--scheduler ADDRESS]``.

A sweep file names a base scenario and what varies::

    base = "../paper/fig8_noise.toml"   # relative to the sweep file, or absolute
    name = "noise"
    description = "the question the sweep answers"
    repeats = 3                         # seeds base_seed + 0, 1, 2 for every combination

    [grid]                              # every combination of these dotted keys runs
    camera.noise_px = [0.0, 0.5, 1.0]

    [random]                            # optional random starts, the same for every combination
    n = 40
    seed = 1
    x = [-1.5, 1.5]
    min_abs_x = 0.25                    # x is redrawn while |x| < min_abs_x
    z = [-4.0, -1.2]
    heading_off_deg = [-20.0, 20.0]     # phi = atan2(x, -z) + offset (0 = facing the target)

    [[starts]]                          # optional fixed starts (x, z, phi_deg jointly, which a
    name = "fig5_case1"                 # product [grid] cannot express); name is optional and
    x = 3.0                             # fills the start.name column
    z = -8.0
    phi_deg = 30.0

    [sets]                              # fixed overrides applied to every run
    controller.stop_px = 0.3

Job order: grid combinations (``itertools.product`` in file order), then starts (``[[starts]]`` in
file order, then the random ones), then repeats. Each run writes ``DIR/runs/<run_id>`` as
``epivs-mj run`` does; ``run_id`` is the job index and a short hash of the resolved scenario, so
re-running a sweep into the same DIR skips every run whose folder already has a ``metrics.json``
(resume). ``DIR/results.csv`` (one row per run, in job
order) is rewritten atomically after every completed run; ``DIR/plots`` holds summary plots.

Runs go to local worker processes (``concurrent.futures.ProcessPoolExecutor``, spawn, one per core
by default; a worker imports the package once and runs many jobs) or, with ``--scheduler``, to Dask
distributed (``--scheduler local`` starts a ``LocalCluster`` of ``--workers`` single-threaded
processes). Both take the same ``run_one(job) -> row`` through a two-method adapter. With more than
one worker ``LP_NUM_THREADS=1`` is set (unless already set) so that each worker's Mesa llvmpipe
renders on one thread instead of every worker spawning a thread per core.

A combination that the scenario rejects (e.g. a rate whose period is not a whole number of
timesteps) or a run that fails is a row with ``stop_reason = error`` and a ``message``; the sweep
goes on. Exit codes: 0 every run ran (converged or not), 1 some runs failed (``error`` rows),
2 bad sweep file or options, 130 interrupted.
"""

from __future__ import annotations

import argparse
import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from epivs_mj.config import shipped
from epivs_mj.config.scenario import Scenario, ScenarioError, check_runnable, dumps, from_dict, schema_rows
from epivs_mj.outputs import record

#: results.csv columns after the grid keys (fixed part of the contract); ``goal_reached`` and
#: ``message`` come last.
START_COLUMNS = ("seed", "start.x", "start.z", "start.phi_deg")
RESULT_COLUMNS = ("converged", "stop_reason", "position_m", "heading_deg", "sim_time_s",
                  "wall_time_s", "run_dir", "law", "path_length_m", "path_ratio", "reverse_m",
                  "min_target_matches", "max_abs_v", "max_abs_w", "route.keys_reached",
                  "route.keys_total", "route.max_deviation_m", "goal_reached", "message")

#: results.csv columns copied from metrics.json as they are (``loop._Stats.metrics``).
METRIC_COLUMNS = ("law", "path_length_m", "path_ratio", "reverse_m", "min_target_matches",
                  "max_abs_v", "max_abs_w")

#: results.csv columns of a route run (``route.*`` of metrics.json; empty for other runs).
ROUTE_COLUMNS = ("keys_reached", "keys_total", "max_deviation_m")

_TOP_KEYS = ("base", "name", "description", "repeats", "grid", "random", "starts", "sets")
_RANDOM_KEYS = ("n", "seed", "x", "min_abs_x", "z", "heading_off_deg")
_STARTS_KEYS = ("name", "x", "z", "phi_deg")
_START_KEYS = ("start.x", "start.z", "start.phi_deg")


# --- the sweep file ----------------------------------------------------------------------------


@dataclass(frozen=True)
class RandomStarts:
    """``[random]``: ``n`` starts drawn from ``numpy.random.default_rng(seed)``."""

    n: int
    seed: int
    x: tuple[float, float]
    z: tuple[float, float]
    heading_off_deg: tuple[float, float] = (0.0, 0.0)
    min_abs_x: float = 0.0

    def draw(self) -> list[tuple[float, float, float]]:
        """(x, z, phi_deg) for each start; x redrawn while |x| < min_abs_x."""
        import numpy as np

        rng = np.random.default_rng(self.seed)
        out = []
        for _ in range(self.n):
            x = float(rng.uniform(*self.x))
            while abs(x) < self.min_abs_x:
                x = float(rng.uniform(*self.x))
            z = float(rng.uniform(*self.z))
            off = float(rng.uniform(*self.heading_off_deg))
            phi = math.degrees(math.atan2(x, -z)) + off
            out.append((round(x, 4), round(z, 4), round(phi, 3)))
        return out


@dataclass(frozen=True)
class Start:
    """One ``[[starts]]`` table: a start pose, set jointly, with an optional label."""

    x: float
    z: float
    phi_deg: float
    name: str = ""


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file."""

    path: Path
    base: Path
    base_data: dict
    name: str
    description: str = ""
    repeats: int = 1
    grid: dict[str, list] = field(default_factory=dict)
    random: RandomStarts | None = None
    sets: dict[str, Any] = field(default_factory=dict)
    starts: tuple[Start, ...] = ()

    def start_list(self) -> list[tuple[float, float, float, str] | None]:
        """(x, z, phi_deg, name) of every start: ``[[starts]]``, then random; [None] when neither."""
        fixed = [(s.x, s.z, s.phi_deg, s.name) for s in self.starts]
        drawn = [(*xzp, "") for xzp in self.random.draw()] if self.random else []
        return (fixed + drawn) or [None]


def _flatten(tree: dict, prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables to dotted keys (``camera.noise_px``); leaves are anything but a table."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _set(data: dict, dotted: str, value: Any) -> None:
    node = data
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value


def _pair(value: Any, where: str, key: str) -> tuple[float, float]:
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  for v in value))
    if not ok or value[0] > value[1]:
        raise ScenarioError(f"{where}: {key}: must be [lo, hi] with lo <= hi, got {value!r}")
    return float(value[0]), float(value[1])


def _int(value: Any, where: str, key: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ScenarioError(f"{where}: {key}: must be an integer >= {lo}, got {value!r}")
    return value


def _random(raw: Any, where: str) -> RandomStarts:
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: random: must be a table")
    for k in raw:
        if k not in _RANDOM_KEYS:
            raise ScenarioError(f"{where}: random.{k}: unknown key (known: {', '.join(_RANDOM_KEYS)})")
    for k in ("n", "x", "z"):
        if k not in raw:
            raise ScenarioError(f"{where}: random.{k}: missing")
    rs = RandomStarts(
        n=_int(raw["n"], where, "random.n", 1), seed=_int(raw.get("seed", 0), where, "random.seed", 0),
        x=_pair(raw["x"], where, "random.x"), z=_pair(raw["z"], where, "random.z"),
        heading_off_deg=_pair(raw.get("heading_off_deg", [0.0, 0.0]), where, "random.heading_off_deg"),
        min_abs_x=float(raw.get("min_abs_x", 0.0)))
    if rs.z[1] > -0.1:
        raise ScenarioError(f"{where}: random.z: starts must be behind the target (z <= -0.1, as "
                            f"start.z), got {rs.z}")
    if max(abs(rs.x[0]), abs(rs.x[1])) <= rs.min_abs_x:
        raise ScenarioError(f"{where}: random.min_abs_x: no x in {list(rs.x)} has |x| >= {rs.min_abs_x}")
    return rs


def _starts(raw: Any, where: str) -> tuple[Start, ...]:
    """``[[starts]]``: a non-empty array of tables with x, z, phi_deg (numbers) and an optional name."""
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        raise ScenarioError(f"{where}: starts: must be a non-empty array of tables ([[starts]])")
    out = []
    for i, t in enumerate(raw):
        at = f"starts[{i}]"
        for k in t:
            if k not in _STARTS_KEYS:
                raise ScenarioError(f"{where}: {at}.{k}: unknown key (known: {', '.join(_STARTS_KEYS)})")
        vals = []
        for k in ("x", "z", "phi_deg"):
            v = t.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"{where}: {at}.{k}: must be a finite number, got {v!r}")
            vals.append(float(v))
        name = t.get("name", "")
        if not isinstance(name, str):
            raise ScenarioError(f"{where}: {at}.name: must be a string, got {name!r}")
        out.append(Start(*vals, name=name))
    return tuple(out)


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file; every problem is a one-line ``ScenarioError``."""
    path = Path(path)
    where = path.name
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: TOML syntax error: {exc}") from None
    for k in raw:
        if k not in _TOP_KEYS:
            raise ScenarioError(f"{where}: {k}: unknown key (known: {', '.join(_TOP_KEYS)})")
    if "base" not in raw or not isinstance(raw["base"], str):
        raise ScenarioError(f"{where}: base: missing (the path of the base scenario)")
    for k in ("name", "description"):
        if k in raw and not isinstance(raw[k], str):
            raise ScenarioError(f"{where}: {k}: must be a string, got {raw[k]!r}")
    base = Path(raw["base"])
    base = base if base.is_absolute() else (path.parent / base)
    try:
        base_data = tomllib.loads(base.read_text())
    except OSError:
        raise ScenarioError(f"{where}: base: {raw['base']}: no such scenario file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: base: {base.name}: TOML syntax error: {exc}") from None
    known = {row[0] for row in schema_rows()}
    tables = {}
    for t in ("grid", "sets"):
        if t in raw and not isinstance(raw[t], dict):
            raise ScenarioError(f"{where}: {t}: must be a table")
        tables[t] = _flatten(raw.get(t, {}))
        for k in tables[t]:
            if k not in known:
                import difflib

                near = difflib.get_close_matches(k, known, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                raise ScenarioError(f"{where}: {t}.{k}: unknown scenario key{hint}")
    grid = tables["grid"]
    for k, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{where}: grid.{k}: must be a non-empty list of values, got {values!r}")
    rnd = _random(raw["random"], where) if "random" in raw else None
    starts = _starts(raw["starts"], where) if "starts" in raw else ()
    if rnd is not None or starts:
        clash = [k for k in _START_KEYS if k in grid or k in tables["sets"]]
        by = "[random]" if rnd is not None else "[[starts]]"
        if clash:
            raise ScenarioError(f"{where}: {clash[0]}: set by {by}; remove it from [grid]/[sets]")
    sw = Sweep(path=path, base=base, base_data=base_data, name=raw.get("name", path.stem),
               description=raw.get("description", ""),
               repeats=_int(raw.get("repeats", 1), where, "repeats", 1),
               grid=grid, random=rnd, sets=tables["sets"], starts=starts)
    # Each value alone must be a valid scenario value: a typo fails the sweep, not every run.
    base_plus_sets = _overridden(sw.base_data, sw.sets)
    from_dict(copy.deepcopy(base_plus_sets), f"{where}: {base.name} with [sets]")
    for k, values in grid.items():
        for v in values:
            from_dict(_overridden(base_plus_sets, {k: v}), f"{where}: grid {k} = {_cell(v)}")
    for i, s in enumerate(starts):
        over = dict(zip(_START_KEYS, (s.x, s.z, s.phi_deg), strict=True))
        from_dict(_overridden(base_plus_sets, over), f"{where}: starts[{i}]")
    return sw


def _overridden(data: dict, overrides: dict[str, Any]) -> dict:
    out = copy.deepcopy(data)
    for k, v in overrides.items():
        _set(out, k, v)
    return out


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
    env: dict[str, str] = field(default_factory=dict)


def _short_hash(text: str) -> str:
    return hashlib.sha1(text.encode()).hexdigest()[:8]


def make_jobs(sw: Sweep, out: Path, env: dict[str, str] | None = None) -> list[Job]:
    """Every run of ``sw`` in job order (grid combinations, starts, repeats)."""
    keys = list(sw.grid)
    combos = list(itertools.product(*(sw.grid[k] for k in keys))) if keys else [()]
    starts = sw.start_list()
    base = _overridden(sw.base_data, sw.sets)
    jobs = []
    for combo, start, r in itertools.product(combos, starts, range(sw.repeats)):
        over = dict(zip(keys, combo, strict=True))
        if start is not None:
            over.update(zip(_START_KEYS, start[:3], strict=True))
        data = _overridden(base, over)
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
        params = {k: _cell(v) for k, v in over.items() if k not in _START_KEYS}
        params["seed"] = seed
        for k in _START_KEYS:  # a route starts at the route's start: no [start] to report
            params[k] = "" if scn is not None and scn.route.active else (
                getattr(scn.start, k[6:]) if scn is not None else st.get(k[6:], ""))
        if sw.starts:
            params["start.name"] = start[3] if start is not None else ""
        jobs.append(Job(index, run_id, params, str(out / "runs" / run_id), scn, error, dict(env or {})))
    return jobs


def _cell(v: Any) -> Any:
    """A results.csv cell for a grid value (lists as TOML-like ``[5.0, 0.0]``)."""
    if isinstance(v, list):
        return "[" + ", ".join(str(x) for x in v) + "]"
    return v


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


def error_row(job: Job, message: str, wall: float = 0.0) -> dict[str, Any]:
    """The row of a run that could not run or failed outside the loop."""
    law = job.scenario.controller.law if job.scenario is not None else None
    return _row(job, converged=False, stop_reason="error", position_m=None, heading_deg=None,
                sim_time_s=None, wall_time_s=wall, goal_reached=False, message=message,
                **{k: law if k == "law" else None for k in METRIC_COLUMNS})


def finished(job: Job) -> dict[str, Any] | None:
    """The row of a run already done (its folder has a readable metrics.json), else None."""
    p = Path(job.out_dir) / "metrics.json"
    try:
        return _row_from_metrics(job, json.loads(p.read_text()))
    except (OSError, ValueError, KeyError):
        return None


def run_one(job: Job) -> dict[str, Any]:
    """Run one job in this process (a worker) and return its results.csv row; never raises."""
    for k, v in job.env.items():
        os.environ.setdefault(k, v)
    t0 = time.perf_counter()
    if job.scenario is None:
        return error_row(job, job.error)
    try:
        from epivs_mj.run.loop import run

        metrics = run(job.scenario, Path(job.out_dir))
        return _row_from_metrics(job, metrics)
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, never the end of the sweep
        return error_row(job, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)


# --- executors -----------------------------------------------------------------------------------


class Executor:
    """The two things the sweep needs from a pool: ``submit`` and ``as_completed``."""

    def submit(self, fn: Callable[[Job], dict], job: Job) -> Any:
        raise NotImplementedError

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class LocalExecutor(Executor):
    """``concurrent.futures.ProcessPoolExecutor`` (spawn): processes reused across jobs."""

    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))

    def submit(self, fn: Callable[[Job], dict], job: Job) -> Future:
        return self.pool.submit(fn, job)

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        from concurrent.futures import as_completed

        return as_completed(list(futures))

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """Dask distributed: ``local`` starts a ``LocalCluster`` of single-threaded worker processes."""

    def __init__(self, address: str, workers: int):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ScenarioError("--scheduler needs dask distributed: pip install 'epivs-mj[dask]'") from None
        import logging

        self.cluster = None
        if address == "local":
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(address, timeout=10)
            except (OSError, TimeoutError) as exc:
                raise ScenarioError(f"--scheduler {address}: cannot connect ({exc})") from None

    def submit(self, fn: Callable[[Job], dict], job: Job) -> Any:
        return self.client.submit(fn, job, pure=False, key=f"epivs-{job.run_id}-{os.getpid()}")

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        from distributed import as_completed

        return iter(as_completed(list(futures)))

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(workers: int, scheduler: str | None) -> Executor:
    """The pool the options name."""
    return DaskExecutor(scheduler, workers) if scheduler else LocalExecutor(workers)


# --- results ---------------------------------------------------------------------------------------


def columns(sw: Sweep) -> list[str]:
    """results.csv header: grid keys (file order), seed and start (``start.name`` with
    ``[[starts]]``), then the result columns."""
    grid = [k for k in sw.grid if k not in START_COLUMNS]
    named = ["start.name"] if sw.starts else []
    return grid + list(START_COLUMNS) + named + list(RESULT_COLUMNS)


def results_csv(cols: list[str], rows: list[dict]) -> str:
    """CSV text of ``rows`` (floats repr-exact, None/NaN empty)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([record.fmt(r.get(c)) for c in cols])
    return buf.getvalue()


def execute(sw: Sweep, out: Path, workers: int, scheduler: str | None = None,
            on_done: Callable[[dict, bool], None] | None = None) -> list[dict]:
    """Run every job of ``sw`` not already finished in ``out``; returns the rows in job order.

    ``on_done(row, resumed)`` is called once per job as it completes (or is found finished).
    """
    env = {"LP_NUM_THREADS": "1"} if workers > 1 or scheduler else {}
    for k, v in env.items():
        os.environ.setdefault(k, v)  # local workers inherit it before Mesa starts
    (out / "runs").mkdir(parents=True, exist_ok=True)
    jobs = make_jobs(sw, out, env)
    cols = columns(sw)
    rows: dict[int, dict] = {}

    def done(job: Job, row: dict, resumed: bool) -> None:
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
    if todo:
        ex = make_executor(workers, scheduler)
        try:
            futures = {ex.submit(run_one, j): j for j in todo}
            for fut in ex.as_completed(futures):
                job = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. a worker process that died
                    row = error_row(job, f"worker failed: {type(exc).__name__}: {exc}")
                done(job, row, False)
        finally:
            ex.close()
    record.write_atomic(out / "results.csv", results_csv(cols, [rows[i] for i in sorted(rows)]))
    return [rows[i] for i in sorted(rows)]


# --- plots -----------------------------------------------------------------------------------------


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def plot(sw: Sweep, rows: list[dict], out: Path) -> list[Path]:
    """Summary plots in ``out/plots``: start map (when starts vary), final error vs each grid key."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    pdir = out / "plots"
    pdir.mkdir(exist_ok=True)
    written = []
    ok = [r for r in rows if _num(r.get("position_m")) is not None]
    if not ok:
        return written
    err = [max(_num(r["position_m"]), 1e-5) for r in ok]

    def save(fig: Figure, name: str) -> None:
        FigureCanvasAgg(fig)
        fig.tight_layout()
        p = pdir / name
        fig.savefig(p, dpi=110)
        written.append(p)

    xs = [_num(r["start.x"]) for r in ok]
    zs = [_num(r["start.z"]) for r in ok]
    if sw.random is not None or sw.starts or "start.x" in sw.grid or "start.z" in sw.grid:
        fig = Figure(figsize=(6.4, 4.8))
        ax = fig.add_subplot()
        norm = LogNorm(vmin=min(err), vmax=max(max(err), min(err) * 10))
        conv = [bool(r["converged"]) for r in ok]
        sc = None
        for flag, marker, label in ((True, "o", "converged"), (False, "X", "not converged")):
            sel = [i for i, c in enumerate(conv) if c == flag]
            if sel:
                sc = ax.scatter([xs[i] for i in sel], [zs[i] for i in sel], c=[err[i] for i in sel],
                                norm=norm, cmap="viridis", marker=marker, s=60 if flag else 90,
                                edgecolors="k", linewidths=0.5, label=label)
        for r in ok:  # initial heading as a short arrow
            phi = math.radians(_num(r["start.phi_deg"]) or 0.0)
            x0, z0 = _num(r["start.x"]), _num(r["start.z"])
            ax.plot([x0, x0 - 0.15 * math.sin(phi)], [z0, z0 + 0.15 * math.cos(phi)], color="0.4", lw=0.8)
        ax.plot([0], [0], marker="*", color="r", ms=14, ls="", label="target")
        ax.set_xlabel("start x (m)")
        ax.set_ylabel("start z (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="best", fontsize=8)
        if sc is not None:
            fig.colorbar(sc, ax=ax, label="final position error (m)")
        ax.set_title(f"{sw.name}: starts")
        save(fig, "start_map.png")
    for key in sw.grid:
        if key in ("start.x", "start.z"):
            continue
        vals = [r.get(key) for r in ok]
        nums = [_num(v) for v in vals]
        fig = Figure(figsize=(6.0, 4.0))
        ax = fig.add_subplot()
        if all(n is not None for n in nums):
            xv = nums
        else:  # categorical (strings, lists)
            cats = list(dict.fromkeys(str(v) for v in vals))
            xv = [cats.index(str(v)) for v in vals]
            ax.set_xticks(range(len(cats)), cats)
        conv = [bool(r["converged"]) for r in ok]
        for flag, marker, label in ((True, "o", "converged"), (False, "X", "not converged")):
            sel = [i for i, c in enumerate(conv) if c == flag]
            if sel:
                ax.scatter([xv[i] for i in sel], [err[i] for i in sel], marker=marker, label=label,
                           alpha=0.7)
        ax.set_yscale("log")
        ax.set_xlabel(key)
        ax.set_ylabel("final position error (m)")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(f"{sw.name}: final error vs {key}")
        save(fig, f"error_vs_{key}.png")
    return written


# --- command line ----------------------------------------------------------------------------------


def summary(rows: list[dict], wall: float, resumed: int) -> str:
    """One line: runs, converged, failed, median final error, wall time."""
    import statistics

    conv = sum(bool(r.get("converged")) for r in rows)
    failed = sum(r.get("stop_reason") == "error" for r in rows)
    errs = [_num(r.get("position_m")) for r in rows]
    errs = [e for e in errs if e is not None]
    med = f"{statistics.median(errs) * 100:.2f} cm" if errs else "n/a"
    extra = f", {resumed} resumed" if resumed else ""
    return (f"{len(rows)} runs, {conv} converged, {failed} failed{extra}, median position error {med}, "
            f"wall {wall:.1f} s")


def cmd_sweep(args: argparse.Namespace) -> int:
    """``epivs-mj sweep``: run a sweep file; exit 0 all ran, 1 some failed, 2 bad input."""
    path = shipped.resolve(args.sweep, "sweep")
    sw = load_sweep(path)
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
    workers = args.workers or os.cpu_count() or 1
    out = record.prepare_out(args.out, "runs")
    record.write_atomic(out / "sweep.toml", path.read_text())
    n_jobs = math.prod(len(v) for v in sw.grid.values()) * len(sw.start_list()) * sw.repeats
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
        rows = execute(sw, out, workers, args.scheduler, on_done)
    finally:
        bar.close()
    plot(sw, rows, out)
    from epivs_mj.studies import compare

    compare.maybe_report(sw.grid, rows, out, sw.name)  # compare.md and plots when the law varies
    if not args.quiet:
        print(f"{sw.name}: {summary(rows, time.perf_counter() - t0, resumed)} -> {out / 'results.csv'}")
    return 1 if any(r.get("stop_reason") == "error" for r in rows) else 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``sweep`` on the CLI's subparsers."""
    p = subparsers.add_parser("sweep", help="run a parameter sweep (grid, random starts, repeats)",
                              description="Run every combination of a sweep file; results.csv, "
                              "runs/<run_id>/ and plots/ in --out. Re-running resumes.")
    p.add_argument("sweep", help="sweep TOML file (base, [grid], [random], [[starts]], [sets], "
                   "repeats), or a shipped sweep's name (studies/noise)")
    p.add_argument("--out", required=True, help="sweep folder")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address, or 'local' for a LocalCluster of --workers processes")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary line")
    p.set_defaults(func=cmd_sweep)
    return p
