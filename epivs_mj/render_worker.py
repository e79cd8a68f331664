"""A render worker: the onboard camera rendered in a second process, one frame ahead of the vision.

MuJoCo holds the GIL while it renders, so a renderer that is to run beside the vision needs its own
process. ``RenderWorker`` spawns one with its own ``MjModel`` / ``MjData`` of the scene (the same
camera intrinsics and vision settings as the plant's, ``world.World`` and ``rendering.Renderer``).
It is fed generalised positions (qpos) and writes the uint8 RGB image into one of two
shared-memory slots (``multiprocessing.shared_memory``), so that one frame can be rendered while
the previous one is being read: ``submit(qpos)`` returns at once, ``result(ticket)`` waits for that
frame. Images depend on positions only, so they are the plant's own renders, byte for byte.

Shutdown: ``close`` stops the process (asked, then terminated, then killed) and unlinks the
shared memory; it runs on every exit path of its owner, and at interpreter exit as a last resort.
The process is a daemon and also leaves when its pipe closes (its parent died). A worker that
cannot render (no OpenGL backend) reports the one-line ``RenderBackendError`` of the parent side.
"""

from __future__ import annotations

import atexit
import contextlib
import multiprocessing as mp
import os
import secrets
import sys
import weakref
from collections.abc import Iterator
from multiprocessing import shared_memory
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING

import numpy as np

from .geometry import Camera

if TYPE_CHECKING:
    from .scenario import Scenario

#: Seconds to wait for the worker to start (imports, model, GL context) and for one frame.
START_TIMEOUT_S = 60.0
FRAME_TIMEOUT_S = 30.0
SLOTS = 2


class RenderWorkerError(RuntimeError):
    """The render worker could not start or died; the message says why."""


def _serve(conn: Connection, camera: Camera, names: list[str], scene: str = "lab") -> None:
    """The worker's main loop: ('render', slot, qpos) -> ('done', slot); ('stop',) or EOF ends it."""
    # One core each: llvmpipe on one thread here, the vision on one in the parent. Two parallel
    # pools on two cores wait on each other's descheduled threads (measured: slower than one
    # process rendering and tracking in turn).
    os.environ["LP_NUM_THREADS"] = "1"
    slots = [shared_memory.SharedMemory(name=n) for n in names]
    views: list[np.ndarray] = []
    try:
        try:
            import mujoco

            from .rendering import Renderer
            from .world import World

            world = World(camera, scene=scene)
            renderer = Renderer(world.model)
            model, data = world.model, world.data
            shape = (camera.height, camera.width, 3)
            views.extend(np.ndarray(shape, np.uint8, buffer=s.buf) for s in slots)
            renderer.render(data, "onboard")  # the GL context and its first frame, before 'ready'
        except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
            conn.send(("error", type(exc).__name__, str(exc)))
            return
        conn.send(("ready", renderer.backend))
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):  # the parent is gone
                return
            if msg[0] != "render":
                return
            _, slot, qpos = msg
            try:
                data.qpos[:] = qpos
                mujoco.mj_kinematics(model, data)
                mujoco.mj_camlight(model, data)
                views[slot][...] = renderer.render(data, "onboard")
            except Exception as exc:  # noqa: BLE001
                conn.send(("error", type(exc).__name__, str(exc)))
                return
            conn.send(("done", slot))
    finally:
        views.clear()
        for s in slots:
            try:
                s.close()
            except BufferError:
                pass
        # Nothing of this process is left to flush (its answers are sent, its shared memory is
        # the parent's): leave without the interpreter's teardown and the GL context's, which
        # the parent's close waited 0.12-0.14 s for at the end of every run.
        conn.close()
        os._exit(0)


def _shutdown(proc: mp.process.BaseProcess | None, conn: Connection | None,
              slots: list[shared_memory.SharedMemory]) -> None:
    """Stop the process and free the shared memory (idempotent)."""
    if conn is not None:
        try:
            conn.send(("stop",))
        except (OSError, ValueError):
            pass
    if proc is not None:
        proc.join(2.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(2.0)
        if proc.is_alive():
            proc.kill()
            proc.join(2.0)
    if conn is not None:
        conn.close()
    for s in slots:
        try:
            s.unlink()
        except FileNotFoundError:
            pass
        try:
            s.close()
        except BufferError:  # a view of it is still alive; the memory goes with the process
            pass


@contextlib.contextmanager
def _main_not_imported() -> Iterator[None]:
    """Spawn without re-running the parent's ``__main__`` in the child (the CLI and all it
    imports: a few hundred ms of the worker's start); ``_serve`` needs this package only."""
    main = sys.modules.get("__main__")
    saved = {k: getattr(main, k) for k in ("__spec__", "__file__") if hasattr(main, k)}
    try:
        if main is not None:
            main.__spec__ = None
            if hasattr(main, "__file__"):
                del main.__file__
        yield
    finally:
        for k, v in saved.items():
            setattr(main, k, v)


_tracker = {"live": 0, "ours": False}


def _tracker_started() -> None:
    """Count a live worker; note whether its start also started multiprocessing's resource tracker
    (a process that unlinks shared memory that a killed parent leaves)."""
    from multiprocessing import resource_tracker

    if _tracker["live"] == 0:
        _tracker["ours"] = getattr(resource_tracker._resource_tracker, "_fd", 0) is None
    _tracker["live"] += 1


def _tracker_done() -> None:
    """With the last live worker gone, stop the resource tracker if a worker started it, so that
    no process outlives the run (it would exit, unreaped, only after this one)."""
    from multiprocessing import resource_tracker

    _tracker["live"] = max(0, _tracker["live"] - 1)
    if _tracker["live"] == 0 and _tracker["ours"]:
        _tracker["ours"] = False
        stop = getattr(resource_tracker._resource_tracker, "_stop", None)
        if stop is not None:
            stop()


class RenderWorker:
    """The onboard camera of ``camera`` in the world ``scene`` (``world.scene_path``) rendered in a
    second process (see the module).

    Raises ``RenderWorkerError`` when no process can be started here (e.g. inside a daemonic
    pool worker) and ``rendering.RenderBackendError`` when the worker cannot render.
    """

    def __init__(self, camera: Camera, scene: str = "lab"):
        self.scene = scene
        self.shape = (camera.height, camera.width, 3)
        nbytes = int(np.prod(self.shape))
        self._slots: list[shared_memory.SharedMemory] = []
        self._proc = None
        self._conn = None
        _tracker_started()
        self._finalizer = weakref.finalize(self, _shutdown, None, None, self._slots)
        try:
            for _ in range(SLOTS):  # named after this process: whose segment it is shows
                name = f"epivs_{os.getpid()}_{secrets.token_hex(4)}"
                self._slots.append(shared_memory.SharedMemory(name=name, create=True, size=nbytes))
            ctx = mp.get_context("spawn")  # no inherited GL, OpenCV or thread state
            self._conn, child = ctx.Pipe()
            self._proc = ctx.Process(target=_serve, name="epivs-render",
                                     args=(child, camera, [s.name for s in self._slots], scene),
                                     daemon=True)
            with _main_not_imported():
                self._proc.start()
            child.close()
        except (AssertionError, OSError, RuntimeError) as exc:  # e.g. a daemonic parent
            self.close()
            raise RenderWorkerError(f"cannot start a render worker: {exc}") from exc
        self._finalizer.detach()
        self._finalizer = weakref.finalize(self, _shutdown, self._proc, self._conn, self._slots)
        atexit.register(self._finalizer)
        self._views = [np.ndarray(self.shape, np.uint8, buffer=s.buf) for s in self._slots]
        self._ready = False
        self._next = 0  # the slot of the next submit
        self._out: list[int] = []  # slots in flight, oldest first

    def _recv(self, timeout: float) -> tuple:
        if not self._conn.poll(timeout):
            raise RenderWorkerError(f"the render worker gave no answer in {timeout:g} s")
        try:
            msg = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise RenderWorkerError("the render worker died") from exc
        if msg[0] == "error":
            _, kind, text = msg
            if kind == "RenderBackendError":
                from .rendering import RenderBackendError

                raise RenderBackendError(text)
            raise RenderWorkerError(f"render worker: {kind}: {text}")
        return msg

    def wait_ready(self) -> str:
        """Wait for the worker's first frame; return its GL backend."""
        if not self._ready:
            msg = self._recv(START_TIMEOUT_S)
            self._ready = True
            self.backend = msg[1]
        return self.backend

    def submit(self, qpos: np.ndarray) -> int:
        """Start rendering the frame at ``qpos``; returns its ticket (for ``result``)."""
        if len(self._out) >= SLOTS:
            raise RenderWorkerError("both render slots are in flight")
        slot = self._next
        self._next = (slot + 1) % SLOTS
        try:
            self._conn.send(("render", slot, np.array(qpos, dtype=float)))
        except OSError as exc:  # BrokenPipeError: the worker has exited, maybe with its reason
            if not self._ready:
                self.wait_ready()  # raises the worker's own error (e.g. RenderBackendError)
            raise RenderWorkerError("the render worker died") from exc
        self._out.append(slot)
        return slot

    def result(self, ticket: int) -> np.ndarray:
        """The image (H, W, 3) uint8 (a copy) of the frame ``ticket``; older frames are dropped."""
        self.wait_ready()
        if ticket not in self._out:
            raise RenderWorkerError(f"frame {ticket} is not in flight")
        while self._out:
            slot = self._out.pop(0)
            msg = self._recv(FRAME_TIMEOUT_S)
            assert msg == ("done", slot), msg
            if slot == ticket:
                return self._views[slot].copy()
        raise AssertionError("unreachable")

    def render(self, qpos: np.ndarray) -> np.ndarray:
        """The image at ``qpos``, rendered now (waits for any frame in flight first)."""
        return self.result(self.submit(qpos))

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def close(self) -> None:
        """Stop the worker and free its shared memory; safe to call more than once."""
        self._views = []
        if self._finalizer.alive:
            self._finalizer()
            _tracker_done()
        atexit.unregister(self._finalizer)


def for_scenario(scn: Scenario, timestep: float) -> RenderWorker | None:
    """A render worker for a rendered run when the loop can render one frame ahead (latency at
    least one control period, in whole plant steps of ``timestep``) and this process may start
    one; None to render in-process. It renders the scenario's ``scene``. Started early, it gets
    ready while the caller imports on."""
    cam = scn.camera
    if round(cam.latency_s / timestep) < round(1.0 / (cam.rate_hz * timestep)) or not available():
        return None
    try:
        return RenderWorker(cam.camera, scn.scene)
    except RenderWorkerError:
        return None


def available() -> bool:
    """Whether this process may start a render worker (daemonic processes may not have children)."""
    return not mp.current_process().daemon and os.environ.get("EPIVS_MJ_RENDER_WORKER", "1") != "0"
