"""A plot worker: a process that imports matplotlib while a run goes on, then draws its figures.

Importing matplotlib costs about half a second of CPU and the figures about one second; neither
needs the control loop. ``PlotWorker`` starts a Python process that imports ``epivs_mj.outputs.plots``,
makes the empty figures and waits; ``draw(run_dir)``, once the run folder is complete, has it
draw the figures of :func:`epivs_mj.outputs.plots.make_plots` in two processes (it forks once: the
worker has no threads, its BLAS is pinned to one) that take the figures one by one from a shared
queue.

It is a plain ``subprocess`` speaking JSON lines on its stdin / stdout, not a ``multiprocessing``
process: one of those would inherit the resource tracker's pipe of a render worker started before
it, and the tracker, which the render worker stops when it closes, would then wait for this
process while this process waits for the run (a deadlock).

Robustness: the run's records are written before the worker is asked for anything, and ``draw``
never raises for the worker's sake: a worker that died, failed or timed out is stopped and
``draw`` returns None, so that the caller draws in-process (:func:`plots_of`). A figure that cannot
be written (a full disk, an I/O error, a vanished folder) is not drawn again: its file is removed,
and the worker says so in its one reply line (never a traceback on its stderr), ``draw`` raising
``record.WriteError`` as drawing in-process would (and the ``OSError`` of a run file it could not
read, ``FileNotFoundError`` where the run folder vanished). The worker ignores SIGINT (the run's own
handler decides) and leaves when its stdin closes (its parent is gone).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

from epivs_mj.outputs import record

#: Seconds ``draw`` waits for the figures (the import included) before it draws in-process.
DRAW_TIMEOUT_S = 120.0
#: Drawing processes (the worker and one fork of it).
JOBS = 2
#: Nice value of the worker while the run goes on.
NICE = 10
#: Set for the worker before it imports numpy: one BLAS thread, so that it may fork.
_ONE_THREAD = {k: "1" for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
#: The worker's command line: this package first on its path, then :func:`main`.
_BOOT = "import sys; sys.path.insert(0, sys.argv[1]); from epivs_mj.outputs.plot_worker import main; main()"


def draw_split(run_dir: Path, formats: tuple[str, ...] = ("png",), jobs: int = JOBS,
               blanks: dict | None = None) -> list[Path]:
    """``make_plots`` in ``jobs`` processes (this one and ``jobs - 1`` forks), into the figures
    of ``blanks`` (``plots.blank_figures``) while they last; the figures of a fork that failed are
    drawn here. Only for a process without threads (a fork copies one). A figure that cannot be
    written raises ``record.WriteError`` (its files removed), the figures drawn before kept."""
    from epivs_mj.outputs.plots import RunLog, draw_figure, figure_specs

    r = RunLog(Path(run_dir))
    out = r.dir / "plots"
    try:
        out.mkdir(exist_ok=True)  # not its parents: a run folder that vanished stays gone
    except OSError as exc:
        raise record.write_error(exc, out) from None
    specs = figure_specs(r)
    paths = [out / f"{s.name}.{fmt.lstrip('.')}" for s in specs for fmt in formats]
    blanks = blanks or {}

    def draw(i: int) -> None:
        pool = blanks.get((specs[i].nrows, specs[i].height))
        try:
            draw_figure(r, specs[i], formats, out, pool.pop() if pool else None)
        except OSError as exc:  # no torn figure left: its files go, the error names the first
            mine = paths[i * len(formats):(i + 1) * len(formats)]
            for p in mine:
                try:
                    p.unlink(missing_ok=True)
                except OSError:
                    pass
            raise record.write_error(exc, exc.filename or mine[0]) from None

    if jobs < 2 or not hasattr(os, "fork"):
        for i in range(len(specs)):
            draw(i)
        return paths
    rfd, wfd = os.pipe()  # the queue: one byte per figure, the ones with more axes first
    os.write(wfd, bytes(sorted(range(len(specs)), key=lambda i: -specs[i].nrows)))
    os.close(wfd)

    def share() -> list[int]:
        done = []
        while b := os.read(rfd, 1):  # a read of one byte from a pipe is atomic
            draw(b[0])
            done.append(b[0])
        return done

    kids = []
    for _ in range(jobs - 1):
        pid = os.fork()
        if pid == 0:  # pragma: no cover - runs in the fork (coverage does not follow it)
            code = 1
            try:
                share()
                code = 0
            except OSError:  # a figure not written: the worker's own attempt says why, once
                pass
            except BaseException:  # the worker draws this fork's figures again
                traceback.print_exc()
            finally:
                os._exit(code)
        kids.append(pid)
    try:
        mine = share()
    finally:
        os.close(rfd)
        failed = [pid for pid in kids if os.waitpid(pid, 0)[1] != 0]
    if failed:  # a fork died: whatever it took is drawn again here (the rest is on disk)
        for i in range(len(specs)):
            if i not in mine:
                draw(i)
    return paths


def _renice(value: int) -> None:
    """Back to the run's nice ``value`` to draw, where this process may lower its nice value
    (root, or an RLIMIT_NICE that allows it); else it draws at ``NICE``, which costs nothing
    against other users' processes where sessions or cgroups share the CPU (nice weighs within
    one of them), and nothing on an idle machine."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, value)
    except OSError:
        pass


def main() -> None:
    """The worker: import matplotlib, then one JSON line ``{"draw": DIR, "formats": [...]}`` in,
    one line ``{"done": [paths]}``, ``{"error": "Kind: text"}`` or, for a file that could not be
    written or read, ``{"error": ..., "os": [errno, strerror, path, written]}`` out, until stdin
    closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    base = os.getpriority(os.PRIO_PROCESS, 0)
    os.nice(NICE)  # the run comes first; the import takes the time its processes leave
    reply = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)  # whatever else prints goes to stderr, not into the replies
    error = ""
    blanks = None
    try:  # what overlaps the run: the import, and the figures before anything is drawn
        from epivs_mj.outputs import plots

        blanks = plots.blank_figures()
    except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
        error = f"{type(exc).__name__}: {exc}"
    for line in sys.stdin:
        try:
            if error:
                raise RuntimeError(error)
            msg = json.loads(line)
            _renice(base)
            paths = draw_split(Path(msg["draw"]), tuple(msg["formats"]), blanks=blanks)
            answer = {"done": [str(p) for p in paths]}
        except OSError as exc:  # a figure not written, or a run file not read: no second try
            answer = {"error": str(exc), "os": [exc.errno, exc.strerror or str(exc), exc.filename,
                                               isinstance(exc, record.WriteError)]}
        except Exception as exc:  # noqa: BLE001
            answer = {"error": f"{type(exc).__name__}: {exc}"}
        reply.write(json.dumps(answer) + "\n")
        reply.flush()
    sys.stderr.flush()
    os._exit(0)  # no interpreter teardown (matplotlib's is slow)


class PlotWorker:
    """A process that imports ``epivs_mj.outputs.plots`` now and draws a run's figures later."""

    def __init__(self) -> None:
        root = str(Path(__file__).resolve().parents[1])
        self._proc = subprocess.Popen([sys.executable, "-c", _BOOT, root], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, env={**os.environ, **_ONE_THREAD})

    @property
    def pid(self) -> int:
        return self._proc.pid

    def draw(self, run_dir: Path, formats: tuple[str, ...] = ("png",),
             timeout: float = DRAW_TIMEOUT_S) -> list[Path] | None:
        """The figures of ``run_dir`` drawn by the worker; None (worker stopped) when it could not;
        ``record.WriteError`` (worker stopped) when a figure could not be written, an ``OSError``
        when a file of the run could not be read."""
        try:
            self._proc.stdin.write(json.dumps({"draw": str(run_dir), "formats": list(formats)}).encode()
                                   + b"\n")
            self._proc.stdin.flush()
            deadline = time.monotonic() + timeout
            while not select.select([self._proc.stdout], [], [], 0.2)[0]:
                if self._proc.poll() is not None or time.monotonic() > deadline:
                    raise OSError("died" if self._proc.poll() is not None else "timed out")
            answer = json.loads(self._proc.stdout.readline() or b'{"error": "died"}')
        except (OSError, ValueError) as exc:
            answer = {"error": str(exc)}
        if "os" in answer:  # drawing again here would fail as it did
            self.close()
            code, text, path, written = answer["os"]
            raise (record.WriteError if written else OSError)(code, text, path)
        if "done" not in answer:
            print(f"epivs-mj: plot worker: {answer['error']}; drawing in this process", file=sys.stderr)
            self.close()
            return None
        return [Path(p) for p in answer["done"]]

    def close(self, wait_s: float = 1.0) -> None:
        """Stop the worker: its stdin closed, ``wait_s`` for it to leave, then killed (an unused
        worker may still be importing); safe to call more than once."""
        try:
            self._proc.stdin.close()
        except OSError:
            pass
        try:
            self._proc.wait(wait_s)
        except subprocess.TimeoutExpired:  # still importing, or stuck
            self._proc.kill()
            self._proc.wait()
        self._proc.stdout.close()


def available() -> bool:
    """Whether to start a plot worker: on POSIX, not where ``EPIVS_MJ_PLOT_WORKER=0``, and not
    when ``epivs_mj.outputs.plots`` is imported already (drawing in this process then costs no import)."""
    return (os.name == "posix" and os.environ.get("EPIVS_MJ_PLOT_WORKER", "1") != "0"
            and "epivs_mj.outputs.plots" not in sys.modules)


def start() -> PlotWorker | None:
    """A plot worker, or None where none is to be or can be started (:func:`available`)."""
    if not available():
        return None
    try:
        return PlotWorker()
    except OSError:
        return None


def plots_of(run_dir: Path, formats: tuple[str, ...], worker: PlotWorker | None) -> list[Path]:
    """The run's figures: by ``worker`` when there is one and it can, else in this process. The
    worker is stopped either way. ``record.WriteError`` when a figure cannot be written."""
    if worker is not None:
        try:
            paths = worker.draw(run_dir, formats)
        finally:
            worker.close()
        if paths is not None:
            return paths
    return draw_split(run_dir, formats, jobs=1)  # make_plots, its write failures named
