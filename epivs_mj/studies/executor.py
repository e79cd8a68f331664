"""One way to run many jobs, for ``sweep`` and ``reproduce``: local worker processes, Dask
distributed, or this process, with the results handed back as they complete.

:func:`run_all` takes a picklable ``fn(job) -> result`` (a module-level function) and the jobs, and
calls ``on_result(job, result)`` once per job in completion order. The pool is one of

- :class:`LocalExecutor`: ``concurrent.futures.ProcessPoolExecutor`` (spawn; a worker imports the
  package once and runs many jobs);
- :class:`DaskExecutor`: Dask distributed at a scheduler address, or ``local`` for a
  ``LocalCluster`` of single-threaded worker processes;
- :class:`InProcessExecutor`: this process, one job after the other in the order given.

With more than one worker, or on Dask, ``LP_NUM_THREADS=1`` is set (unless already set) in this
process before any worker starts and in every worker before its job (:func:`worker_env`), so that
each worker's Mesa llvmpipe renders on one thread instead of every worker spawning a thread per
core. A job whose worker fails (e.g. a process that died) gets ``failed(job, message)`` as its
result, with ``message = "worker failed: <type>: <text>"``.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future
from typing import Any

from epivs_mj.config.scenario import ScenarioError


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


class Executor:
    """The three things a study needs from a pool: ``submit``, ``as_completed`` and ``close``."""

    def submit(self, fn: Callable[[Any], Any], job: Any, key: str) -> Any:
        raise NotImplementedError

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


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


class LocalExecutor(Executor):
    """``concurrent.futures.ProcessPoolExecutor`` (spawn): processes reused across jobs."""

    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))

    def submit(self, fn: Callable[[Any], Any], job: Any, key: str) -> Future:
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

    def submit(self, fn: Callable[[Any], Any], job: Any, key: str) -> Any:
        return self.client.submit(fn, job, pure=False, key=f"epivs-{key}-{os.getpid()}")

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        from distributed import as_completed

        return iter(as_completed(list(futures)))

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(workers: int, scheduler: str | None = None, in_process: bool = False) -> Executor:
    """The pool the options name: Dask at ``scheduler``, this process, or ``workers`` processes."""
    if scheduler:
        return DaskExecutor(scheduler, workers)
    return InProcessExecutor() if in_process else LocalExecutor(workers)


def run_all(fn: Callable[[Any], Any], jobs: Sequence[Any], on_result: Callable[[Any, Any], None], *,
            workers: int, failed: Callable[[Any, str], Any], key: Callable[[Any], str],
            scheduler: str | None = None, in_process: bool = False) -> None:
    """Run ``fn`` on every job of ``jobs`` and call ``on_result(job, result)`` as each completes.

    ``workers`` processes, no more than there are jobs (or Dask at ``scheduler``, or this process
    with ``in_process``); the environment of :func:`worker_env` for ``workers``. ``key(job)``: the
    job's name on Dask; ``failed(job, message)``: the result of a job whose worker failed. The pool
    is closed when every job is done or ``on_result`` raises.
    """
    if not jobs:
        return
    env = worker_env(workers, scheduler)
    task = functools.partial(_with_env, env, fn)
    ex = make_executor(min(workers, len(jobs)), scheduler, in_process)
    try:
        futures = {ex.submit(task, j, key(j)): j for j in jobs}
        for fut in ex.as_completed(futures):
            job = futures[fut]
            try:
                result = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. a worker process that died
                result = failed(job, worker_failure(exc))
            on_result(job, result)
    finally:
        ex.close()
