"""A pool of local worker processes that survives its workers: ``studies.executor``'s
``LocalExecutor``.

``workers`` spawned ``multiprocessing`` processes (no inherited GL, OpenCV or thread state), each
importing the package once and taking jobs one at a time over its pipe: ``(fn, job)`` in,
``("ok", result)`` or ``("err", exception)`` out. This process waits on the result pipes and the
process sentinels together (``multiprocessing.connection.wait``). A worker that dies (any signal,
e.g. the OOM killer's SIGKILL, or an exit code) is reaped (joined: no zombie) and replaced, and
its job runs again, before the jobs not started yet, up to ``retries`` times; the other jobs and
workers are not touched. A job whose worker died on every try ends with :class:`WorkerLost`,
whose message names each death and the number of tries (:func:`lost_message`).

A worker ignores SIGINT (Ctrl-C in a terminal reaches the whole process group, and ``close``
stops the workers: the idle ones asked, the busy ones terminated), leaves on SIGTERM through its
run's cleanup (``SystemExit``: a rendered run closes its render worker), and terminates itself
once its parent is gone (a thread waits on the parent's sentinel), so that none is left behind.
"""

from __future__ import annotations

import os
import signal
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

#: Seconds a worker has to leave once asked (or terminated) before it is killed.
STOP_WAIT_S = 10.0
#: How often a job runs again after its worker died (``--retries``).
DEFAULT_RETRIES = 2
#: The shared memory of a worker's render worker is named after the worker
#: (``world.render_worker``: ``epivs_<pid>_<hex>``), in this folder on Linux.
SHM_DIR, SHM_PREFIX = Path("/dev/shm"), "epivs_"


class WorkerLost(RuntimeError):
    """A job whose worker process died on every try; the message says how (:func:`lost_message`)."""


def death(exitcode: int | None) -> str:
    """How a worker process ended: ``killed by signal 9 (SIGKILL)`` or ``exit code 1``."""
    if exitcode is not None and exitcode < 0:
        try:
            name = f" ({signal.Signals(-exitcode).name})"
        except ValueError:
            name = ""
        return f"killed by signal {-exitcode}{name}"
    return f"exit code {exitcode}"


def lost_message(deaths: Sequence[str]) -> str:
    """The message of a job lost with every try: each distinct death and the number of tries."""
    n = len(deaths)
    tries = f"on each of {n} tries" if n > 1 else "on its only try"
    return f"worker lost: {', '.join(dict.fromkeys(deaths))} {tries}"


def free_shared_memory(pid: int) -> None:
    """Unlink the shared memory that the dead worker ``pid`` left (its render worker's image slots)
    and drop it from multiprocessing's resource tracker, which would warn of it at exit."""
    from multiprocessing import resource_tracker

    for p in SHM_DIR.glob(f"{SHM_PREFIX}{pid}_*"):
        try:
            p.unlink()
        except OSError:
            continue
        resource_tracker.unregister("/" + p.name, "shared_memory")


# --- the worker side ----------------------------------------------------------------------------


def _leave(signum: int, frame: Any) -> None:
    """A worker's SIGTERM: leave through the run's cleanup (its render worker, its files)."""
    raise SystemExit(128 + signum)


def _watch_parent() -> None:
    """SIGTERM to this worker once its parent is gone (a parent killed mid-sweep)."""
    import multiprocessing
    import threading
    from multiprocessing.connection import wait

    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def watch() -> None:
        wait([parent.sentinel])
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="epivs-parent-watch", daemon=True).start()


def _serve(conn: Connection) -> None:
    """A local worker: ``(fn, job)`` -> ``("ok", fn(job))`` or ``("err", exception)``, one job at a
    time; None or EOF (the parent is gone) ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops its workers on Ctrl-C
    signal.signal(signal.SIGTERM, _leave)
    _watch_parent()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        try:
            fn, job = msg
            out = ("ok", fn(job))
        except Exception as exc:  # noqa: BLE001 - handed back as the job's, as a pool does
            out = ("err", exc)
        try:
            conn.send(out)
        except (OSError, ValueError):  # the parent is gone
            return
        except Exception as exc:  # noqa: BLE001 - a result or exception that does not pickle
            conn.send(("err", RuntimeError(f"{type(exc).__name__}: {exc}")))


@dataclass
class _Task:
    """A job of a :class:`LocalPool`, with the deaths of the workers that ran it."""

    fn: Callable[[Any], Any]
    job: Any
    fut: Future
    deaths: list[str] = field(default_factory=list)


@dataclass
class _Worker:
    """A worker process of a :class:`LocalPool`, its pipe and the task it runs (None: idle)."""

    proc: Any
    conn: Connection
    task: _Task | None = None


class LocalPool:
    """``workers`` spawned processes under a supervisor (see the module): one that dies is reaped
    and replaced, and its job runs again on the next free worker, up to ``retries`` times."""

    def __init__(self, workers: int, retries: int = DEFAULT_RETRIES):
        import multiprocessing

        self.size, self.retries = max(1, workers), retries
        self._ctx = multiprocessing.get_context("spawn")
        self._queue: deque[_Task] = deque()
        self._workers: list[_Worker] = []
        self._done: deque[Future] = deque()  # finished outside a worker (e.g. none could start)

    def submit(self, fn: Callable[[Any], Any], job: Any, key: str) -> Future:
        fut: Future = Future()
        self._queue.append(_Task(fn, job, fut))
        return fut

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        from multiprocessing.connection import wait

        want = set(futures)
        while want:
            self._assign()
            while self._done:
                fut = self._done.popleft()
                want.discard(fut)
                yield fut
            if not want:
                return
            ready = set(wait([w.conn for w in self._workers] + [w.proc.sentinel for w in self._workers]))
            for w in list(self._workers):
                if w.conn in ready or w.proc.sentinel in ready:
                    fut = self._collect(w)
                    if fut is not None:
                        want.discard(fut)
                        yield fut

    def _start(self) -> _Worker | None:
        """A new worker process; None (and the first queued job lost, with no worker left to run
        it) when none can be started."""
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_serve, args=(child,), name="epivs-sweep-worker")
        try:
            proc.start()
        except OSError as exc:
            parent.close()
            child.close()
            if not self._workers:
                task = self._queue.popleft()
                task.fut.set_exception(WorkerLost(f"worker lost: cannot start a worker process ({exc})"))
                self._done.append(task.fut)
            return None
        child.close()
        w = _Worker(proc, parent)
        self._workers.append(w)
        return w

    def _assign(self) -> None:
        """Hand the queued jobs to idle workers, starting workers up to ``workers``."""
        while self._queue:
            w = next((w for w in self._workers if w.task is None), None)
            if w is None:
                if len(self._workers) >= self.size:
                    return
                w = self._start()
                if w is None:
                    if self._workers:
                        return  # wait for those
                    continue  # the first queued job is lost: on with the next
            task = self._queue.popleft()
            w.task = task
            try:
                w.conn.send((task.fn, task.job))
            except OSError:  # the worker died: its sentinel says so
                pass
            except Exception as exc:  # noqa: BLE001 - a job that does not pickle fails alone
                w.task = None
                task.fut.set_exception(exc)
                self._done.append(task.fut)

    def _collect(self, w: _Worker) -> Future | None:
        """The finished future of worker ``w``'s answer, or of its task lost with every try; None
        when ``w`` died and its task is queued again (or it was idle)."""
        task = w.task
        if task is not None and w.conn.poll():
            try:
                answer = w.conn.recv()
            except (EOFError, OSError):
                answer = None  # it died before answering
            except Exception as exc:  # noqa: BLE001 - an answer that does not unpickle
                answer = ("err", exc)
            if answer is not None:
                w.task = None
                status, value = answer
                if status == "ok":
                    task.fut.set_result(value)
                else:
                    task.fut.set_exception(value)
                return task.fut
        self._reap(w)
        if task is None:
            return None
        task.deaths.append(death(w.proc.exitcode))
        if len(task.deaths) > self.retries:
            task.fut.set_exception(WorkerLost(lost_message(task.deaths)))
            return task.fut
        self._queue.appendleft(task)  # again, before the jobs not started yet
        return None

    def _reap(self, w: _Worker) -> None:
        """Wait for ``w`` to end (killed if it does not) and forget it."""
        w.proc.join(STOP_WAIT_S)
        if w.proc.is_alive():
            w.proc.kill()
            w.proc.join()
        w.conn.close()
        self._workers.remove(w)
        if w.proc.exitcode:
            free_shared_memory(w.proc.pid)

    def close(self) -> None:
        """Stop every worker: the idle ones asked, the busy ones (an interrupted sweep) terminated."""
        for w in self._workers:
            try:
                if w.task is None:
                    w.conn.send(None)
                else:
                    w.proc.terminate()
            except (OSError, ValueError):
                pass
        for w in list(self._workers):
            self._reap(w)
        self._queue.clear()
