"""One way to run many jobs, for ``sweep`` and ``reproduce``: local worker processes, Dask
distributed, or this process, with the results handed back as they complete.

:func:`run_all` takes a picklable ``fn(job) -> result`` (a module-level function) and the jobs, and
calls ``on_result(job, result)`` once per job in completion order. The pool is one of

- :class:`LocalExecutor`: spawned ``multiprocessing`` processes under a small supervisor
  (``studies.pool``): each imports the package once and takes jobs one at a time over its pipe,
  and this process waits on the result pipes and the process sentinels together;
- :class:`DaskExecutor`: Dask distributed at a scheduler address, or ``local`` for a
  ``LocalCluster`` of single-threaded worker processes;
- :class:`InProcessExecutor`: this process, one job after the other in the order given.

With more than one worker, or on Dask, ``LP_NUM_THREADS=1`` is set (unless already set) in this
process before any worker starts and in every worker before its job (:func:`worker_env`), so that
each worker's Mesa llvmpipe renders on one thread instead of every worker spawning a thread per
core. A job whose ``fn`` raised gets ``failed(job, message)`` as its result, with ``message =
"worker failed: <type>: <text>"``.

Workers that die: a local worker process that dies (any signal, e.g. the OOM killer's SIGKILL, or
exit code) is reaped and replaced, and its job runs again, up to ``retries`` times; the other jobs
and workers go on untouched. A job whose worker died on every try gets ``lost(job, message)``,
with ``message = "worker lost: killed by signal 9 (SIGKILL) on each of 3 tries"`` (the signal or
exit code of each death, and the number of tries). On Dask a job is submitted with ``retries=``,
and a worker death counts against the scheduler's ``distributed.scheduler.allowed-failures``
(``--scheduler local`` sets it to ``retries``; a remote scheduler keeps its own): a job lost on
every try (``distributed.KilledWorker``) gets the same ``lost`` result. No local worker is left
behind: an interrupted sweep stops them, and one whose parent is gone leaves (``studies.pool``).

Testing hook (a seeded fault schedule): ``EPIVS_MJ_FAULT_KILL="INDEX:SIM_S[:TRY],..."`` makes the
worker process that runs job ``INDEX`` kill itself with SIGKILL at the first control period at or
after ``SIM_S`` seconds of simulated time, on its ``TRY``-th try (1-based, default 1; ``*`` every
try). :func:`fault_hook` gives the run's ``progress`` callback for it; the tries are counted in
``.fault_tries`` in the job's run folder (only when the schedule names the job), so that it works
on any worker, Dask's included. Unset, nothing of it runs.
"""

from __future__ import annotations

import functools
import os
import signal
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from epivs_mj.config.scenario import ScenarioError
from epivs_mj.studies.pool import DEFAULT_RETRIES, LocalPool, WorkerLost

#: The environment variable of the testing hook (see the module docstring).
FAULT_ENV = "EPIVS_MJ_FAULT_KILL"
#: The file in a job's run folder that counts its tries under the testing hook.
TRIES_FILE = ".fault_tries"


def worker_env(workers: int, scheduler: str | None = None) -> dict[str, str]:
    """The environment the workers need (``LP_NUM_THREADS=1`` with several workers or on Dask),
    also set here unless already set: local workers inherit it before Mesa starts."""
    env = {"LP_NUM_THREADS": "1"} if workers > 1 or scheduler else {}
    apply_env(env)
    return env


def apply_env(env: dict[str, str]) -> None:
    """Set each of ``env`` in ``os.environ`` unless already set."""
    for k, v in env.items():
        os.environ.setdefault(k, v)


def _with_env(env: dict[str, str], fn: Callable[[Any], Any], job: Any) -> Any:
    """``fn(job)`` in a worker, after :func:`apply_env` (a remote Dask worker has its own env)."""
    apply_env(env)
    return fn(job)


def worker_failure(exc: BaseException) -> str:
    """The message of a job whose worker failed."""
    return f"worker failed: {type(exc).__name__}: {exc}"


# --- the testing hook -------------------------------------------------------------------------------


def fault_schedule(spec: str) -> list[tuple[int, float, int | None]]:
    """``(index, sim_s, try)`` of each entry of ``EPIVS_MJ_FAULT_KILL`` (``try`` None: every try)."""
    out = []
    for entry in filter(None, (e.strip() for e in spec.split(","))):
        parts = entry.split(":")
        try:
            if len(parts) not in (2, 3):
                raise ValueError
            tr = None if parts[2:] == ["*"] else int(parts[2]) if len(parts) == 3 else 1
            out.append((int(parts[0]), float(parts[1]), tr))
        except ValueError:
            raise ValueError(f"{FAULT_ENV}: bad entry {entry!r} (want INDEX:SIM_S[:TRY])") from None
    return out


def fault_hook(index: int, folder: Path | str) -> Callable[[float], None] | None:
    """The ``progress`` callback of the testing hook for job ``index`` (run folder ``folder``):
    SIGKILL to this process once the simulated time reaches the scheduled instant of this try;
    None when the schedule is unset or names no instant for this try. Counts the try."""
    entries = [(t, tr) for i, t, tr in fault_schedule(os.environ.get(FAULT_ENV, "")) if i == index]
    if not entries:
        return None
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / TRIES_FILE, "a") as f:  # one line per try, on whichever worker runs it
        f.write(f"{os.getpid()}\n")
    tries = len((folder / TRIES_FILE).read_text().splitlines())
    at = [t for t, tr in entries if tr is None or tr == tries]
    if not at:
        return None
    when = min(at)

    def progress(sim_s: float) -> None:
        if sim_s >= when - 1e-12:
            os.kill(os.getpid(), signal.SIGKILL)

    return progress


# --- the pools ----------------------------------------------------------------------------------------


class Executor:
    """The three things a study needs from a pool: ``submit``, ``as_completed`` and ``close``;
    ``lost`` tells a job lost with its workers (its message) from one whose ``fn`` failed."""

    def submit(self, fn: Callable[[Any], Any], job: Any, key: str) -> Any:
        raise NotImplementedError

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def lost(self, exc: BaseException) -> str | None:
        """The ``worker lost`` message when ``exc`` says the job's workers died, else None."""
        return str(exc) if isinstance(exc, WorkerLost) else None


class InProcessExecutor(Executor):
    """This process: each job runs when ``as_completed`` reaches it, in the order submitted."""

    def __init__(self) -> None:
        self._calls: dict[Future, tuple[Callable[[Any], Any], Any]] = {}

    def submit(self, fn: Callable[[Any], Any], job: Any, key: str) -> Future:
        fut: Future = Future()
        self._calls[fut] = (fn, job)
        return fut

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        for fut in list(futures):
            fn, job = self._calls.pop(fut)
            try:
                fut.set_result(fn(job))
            except Exception as exc:  # noqa: BLE001 - handed back as the future's, as a pool does
                fut.set_exception(exc)
            yield fut

    def close(self) -> None:
        self._calls.clear()


class LocalExecutor(LocalPool, Executor):
    """``workers`` spawned processes under a supervisor that survives its workers
    (``studies.pool``): one that dies is replaced, and its job runs again up to ``retries`` times."""


class DaskExecutor(Executor):
    """Dask distributed: ``local`` starts a ``LocalCluster`` of single-threaded worker processes
    whose scheduler allows ``retries`` worker deaths per job; jobs are submitted with ``retries``.

    No more jobs are in flight than the cluster has threads (at least ``workers``), so that a
    worker holds the job it runs and no other: one whose worker dies counts against none but it."""

    def __init__(self, address: str, workers: int, retries: int = DEFAULT_RETRIES):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ScenarioError("--scheduler needs dask distributed: pip install 'epivs-mj[dask]'") from None
        import logging

        self.retries, self.workers = retries, workers
        self._queue: deque[tuple[Callable[[Any], Any], Any, str, Future]] = deque()
        self.cluster = None
        if address == "local":  # a worker that dies is a row, not a log line
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None, silence_logs=logging.CRITICAL,
                                        scheduler_kwargs={"allowed_failures": retries})
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(address, timeout=10)
            except (OSError, TimeoutError) as exc:
                raise ScenarioError(f"--scheduler {address}: cannot connect ({exc})") from None

    def submit(self, fn: Callable[[Any], Any], job: Any, key: str) -> Future:
        fut: Future = Future()
        self._queue.append((fn, job, key, fut))
        return fut

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        from distributed import as_completed

        slots = max(sum(self.client.nthreads().values()), self.workers, 1)
        flying: dict[Any, Future] = {}
        done = as_completed()

        def feed() -> None:
            while self._queue and len(flying) < slots:
                fn, job, key, fut = self._queue.popleft()
                remote = self.client.submit(fn, job, pure=False, key=f"epivs-{key}-{os.getpid()}",
                                            retries=self.retries)
                flying[remote] = fut
                done.add(remote)

        feed()
        for remote in done:
            fut = flying.pop(remote)
            try:
                fut.set_result(remote.result())
            except Exception as exc:  # noqa: BLE001 - handed back as the job's (KilledWorker too)
                fut.set_exception(exc)
            remote.release()  # else a worker that dies holding the result would run it again
            feed()
            yield fut

    def lost(self, exc: BaseException) -> str | None:
        """``distributed.KilledWorker``: every worker that ran the job died."""
        if type(exc).__name__ != "KilledWorker":
            return None
        allowed = getattr(exc, "allowed_failures", None)
        tries = f"on each of {allowed + 1} tries" if isinstance(allowed, int) else "on every try"
        return f"worker lost: the Dask worker died {tries} (KilledWorker)"

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(workers: int, scheduler: str | None = None, in_process: bool = False,
                  retries: int = DEFAULT_RETRIES) -> Executor:
    """The pool the options name: Dask at ``scheduler``, this process, or ``workers`` processes."""
    if scheduler:
        return DaskExecutor(scheduler, workers, retries)
    return InProcessExecutor() if in_process else LocalExecutor(workers, retries)


def run_all(fn: Callable[[Any], Any], jobs: Sequence[Any], on_result: Callable[[Any, Any], None], *,
            workers: int, failed: Callable[[Any, str], Any], key: Callable[[Any], str],
            scheduler: str | None = None, in_process: bool = False, retries: int = DEFAULT_RETRIES,
            lost: Callable[[Any, str], Any] | None = None) -> None:
    """Run ``fn`` on every job of ``jobs`` and call ``on_result(job, result)`` as each completes.

    ``workers`` processes, no more than there are jobs (or Dask at ``scheduler``, or this process
    with ``in_process``); the environment of :func:`worker_env` for ``workers``. ``key(job)``: the
    job's name on Dask; ``failed(job, message)``: the result of a job whose ``fn`` raised;
    ``lost(job, message)`` (``failed`` when None): of a job whose worker died on each of
    ``1 + retries`` tries. The pool is closed when every job is done or ``on_result`` raises.
    """
    if not jobs:
        return
    if retries < 0:
        raise ScenarioError(f"--retries: must be >= 0, got {retries}")
    env = worker_env(workers, scheduler)
    task = functools.partial(_with_env, env, fn)
    ex = make_executor(min(workers, len(jobs)), scheduler, in_process, retries)
    try:
        futures = {ex.submit(task, j, key(j)): j for j in jobs}
        for fut in ex.as_completed(futures):
            job = futures[fut]
            try:
                result = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. a worker process that died
                why = ex.lost(exc)
                result = failed(job, worker_failure(exc)) if why is None else (lost or failed)(job, why)
            on_result(job, result)
    finally:
        ex.close()
