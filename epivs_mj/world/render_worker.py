"""A render worker: the onboard camera rendered in a second process, one frame ahead of the vision.

MuJoCo holds the GIL while it renders, so a renderer that is to run beside the vision needs its own
process. ``RenderWorker`` spawns one with its own ``MjModel`` / ``MjData`` of the scene (the same
camera intrinsics and vision settings as the plant's, ``world.World`` and ``rendering.Renderer``).
It is fed generalised positions (qpos) and writes the uint8 RGB image into one of two
shared-memory slots (``multiprocessing.shared_memory``), so that one frame can be rendered while
the previous one is being read: ``submit(qpos)`` returns at once, ``result(ticket)`` waits for that
frame. Images depend on positions only, so they are the plant's own renders, byte for byte.

Start: the process imports MuJoCo and the world before it is told which camera and scene to build
(``configure``), so a command line that names a rendered run can ``prestart`` it first thing and
let it import while the scenario is read; ``for_scenario`` then configures that one. This module
itself imports no more than the standard library, for that first call.

Shutdown: ``close`` stops the process (asked, then terminated, then killed) and unlinks the
shared memory; it runs on every exit path of its owner, and at interpreter exit as a last resort.
The process is a daemon and also leaves when its pipe closes (its parent died). A worker that
cannot render (no OpenGL backend) reports the one-line ``RenderBackendError`` of the parent side.

Death: a worker process that is gone (killed, e.g. by the OOM killer) raises ``RenderWorkerDied``
(how it ended in ``how``) from the call that finds it so: its sentinel before a send (a send into
the socket of a process that is exiting can still succeed), a broken pipe, an end of file, or its
sentinel while a frame is waited for. The frames in flight stay in flight: ``replacement`` starts
a fresh worker of the same camera and scene with the same frames asked for again under the same
tickets (``sensing.rendered`` does so and closes the dead one, which reaps it).
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import os
import secrets
import signal
import weakref
from multiprocessing import shared_memory
from multiprocessing.connection import wait
from typing import TYPE_CHECKING

from epivs_mj.world import render_process as rp

if TYPE_CHECKING:
    import numpy as np

    from epivs_mj.config.scenario import Scenario
    from epivs_mj.geometry import Camera

#: Seconds to wait for the worker to start (imports, model, GL context) and for one frame.
START_TIMEOUT_S = 60.0
FRAME_TIMEOUT_S = 30.0
SLOTS = 2


class RenderWorkerError(RuntimeError):
    """The render worker could not start or died; the message says why."""


class RenderWorkerDied(RenderWorkerError):
    """The render worker's process is gone; ``how`` says how it ended ("killed by signal 9
    (SIGKILL)", "exit code 1")."""

    def __init__(self, how: str):
        super().__init__(f"the render worker died: {how}")
        self.how = how


class RenderWorker:
    """The onboard camera of ``camera`` in the world ``scene`` (``world.scene_path``) rendered in a
    second process (see the module).

    Raises ``RenderWorkerError`` when no process can be started here (e.g. inside a daemonic
    pool worker) and ``rendering.RenderBackendError`` when the worker cannot render.
    """

    def __init__(self, camera: Camera | None = None, scene: str = "lab"):
        self.scene = scene
        self.shape: tuple[int, int, int] | None = None
        self._slots: list[shared_memory.SharedMemory] = []
        self._views: list[np.ndarray] = []
        self._proc = None
        self._conn = None
        self.cpu_s: float | None = None  # the worker's CPU seconds, once closed (``close``)
        rp.tracker_started()
        self._finalizer = weakref.finalize(self, rp.shutdown, None, None, self._slots)
        try:
            ctx = mp.get_context("spawn")  # no inherited GL, OpenCV or thread state
            self._conn, child = ctx.Pipe()
            self._proc = ctx.Process(target=rp.serve, name="epivs-render", args=(child,), daemon=True)
            with rp.main_not_imported():
                self._proc.start()
            child.close()
        except (AssertionError, OSError, RuntimeError) as exc:  # e.g. a daemonic parent
            self.close()
            raise RenderWorkerError(f"cannot start a render worker: {exc}") from exc
        self._finalizer.detach()
        self._finalizer = weakref.finalize(self, rp.shutdown, self._proc, self._conn, self._slots)
        atexit.register(self._finalizer)
        self._ready = False
        self._next = 0  # the slot of the next submit
        self._out: list[int] = []  # slots in flight, oldest first
        self._sent: dict[int, np.ndarray] = {}  # the qpos of each slot in flight (``replacement``)
        if camera is not None:
            self.configure(camera, scene)

    def configure(self, camera: Camera, scene: str = "lab") -> None:
        """Have the process build the world ``scene`` with ``camera`` (once): the shared-memory
        slots of its images, its model and its GL context; ``wait_ready`` waits for that."""
        import numpy as np

        if self.shape is not None:
            raise RenderWorkerError("this render worker is configured already")
        self.scene, self.shape, self.camera = scene, (camera.height, camera.width, 3), camera
        nbytes = camera.height * camera.width * 3
        try:
            for _ in range(SLOTS):  # named after this process: whose segment it is shows
                name = f"epivs_{os.getpid()}_{secrets.token_hex(4)}"
                self._slots.append(shared_memory.SharedMemory(name=name, create=True, size=nbytes))
        except OSError as exc:
            raise RenderWorkerError(f"cannot start a render worker: {exc}") from exc
        self._views = [np.ndarray(self.shape, np.uint8, buffer=s.buf) for s in self._slots]
        self._send(("configure", camera, [s.name for s in self._slots], scene))

    def _send(self, msg: tuple) -> None:
        if wait([self._proc.sentinel], 0) and self._exit_code() != 0:  # killed or crashed: a send
            raise RenderWorkerDied(self._ended())  # may "succeed" while its socket is not yet closed
        try:
            self._conn.send(msg)
        except OSError as exc:  # BrokenPipeError: the worker has exited, maybe with its reason
            if not self._ready and self.shape is not None:
                self.wait_ready()  # raises the worker's own error (e.g. RenderBackendError)
            raise RenderWorkerDied(self._ended()) from exc

    def _exit_code(self) -> int | None:
        """The exit code of the (dead) process, once reaped (it may take a moment to exit)."""
        self._proc.join(2.0)
        return self._proc.exitcode

    def _ended(self) -> str:
        """How the (dead) process ended."""
        code = self._exit_code()
        if code is None:
            return "its pipe closed, the process still running"
        if code < 0:
            try:
                return f"killed by signal {-code} ({signal.Signals(-code).name})"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exit code {code}"

    def _recv(self, timeout: float) -> tuple:
        ready = wait([self._conn, self._proc.sentinel], timeout)
        if not ready:
            raise RenderWorkerError(f"the render worker gave no answer in {timeout:g} s")
        if self._conn not in ready and not self._conn.poll(0):  # gone, its last words read
            raise RenderWorkerDied(self._ended())
        try:
            msg = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise RenderWorkerDied(self._ended()) from exc
        if msg[0] == "error":
            _, kind, text = msg
            if kind == "RenderBackendError":
                from epivs_mj.world.rendering import RenderBackendError

                raise RenderBackendError(text)
            raise RenderWorkerError(f"render worker: {kind}: {text}")
        return msg

    def wait_ready(self) -> str:
        """Wait for the worker's first frame; return its GL backend."""
        if self.shape is None:
            raise RenderWorkerError("the render worker is not configured")
        if not self._ready:
            msg = self._recv(START_TIMEOUT_S)
            self._ready = True
            self.backend = msg[1]
        return self.backend

    def submit(self, qpos: np.ndarray) -> int:
        """Start rendering the frame at ``qpos``; returns its ticket (for ``result``)."""
        if len(self._out) >= SLOTS:
            raise RenderWorkerError("both render slots are in flight")
        import numpy as np

        if self.shape is None:
            raise RenderWorkerError("the render worker is not configured")
        slot = self._next
        qpos = np.array(qpos, dtype=float)
        self._send(("render", slot, qpos))
        self._next = (slot + 1) % SLOTS
        self._out.append(slot)
        self._sent[slot] = qpos
        return slot

    def result(self, ticket: int) -> np.ndarray:
        """The image (H, W, 3) uint8 (a copy) of the frame ``ticket``; older frames are dropped."""
        self.wait_ready()
        if ticket not in self._out:
            raise RenderWorkerError(f"frame {ticket} is not in flight")
        while self._out:
            slot = self._out[0]
            msg = self._recv(FRAME_TIMEOUT_S)  # a death leaves the frame in flight (``replacement``)
            assert msg == ("done", slot), msg
            self._out.pop(0)
            del self._sent[slot]
            if slot == ticket:
                return self._views[slot].copy()
        raise AssertionError("unreachable")

    def render(self, qpos: np.ndarray) -> np.ndarray:
        """The image at ``qpos``, rendered now (waits for any frame in flight first)."""
        return self.result(self.submit(qpos))

    def replacement(self) -> RenderWorker:
        """A fresh worker of this one's camera and scene, ready, with this one's frames in flight
        asked for again (the same qpos, so the same pixels) under the same tickets; this one is
        left to ``close``. Raises ``RenderWorkerError`` (``rendering.RenderBackendError``) when
        none can start (render)."""
        if self.shape is None:
            raise RenderWorkerError("the render worker is not configured")
        new = RenderWorker(self.camera, self.scene)
        try:
            new.wait_ready()
            new._next = self._out[0] if self._out else self._next
            for slot in self._out:
                new.submit(self._sent[slot])
        except BaseException:
            new.close()
            raise
        return new

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def close(self) -> None:
        """Stop the worker and free its shared memory; safe to call more than once. The CPU
        seconds the worker process used are kept in ``cpu_s`` (``process_cpu_s``, read just before
        it stops; None where it cannot be read)."""
        self._views = []
        if self._finalizer.alive:
            pid = self.pid
            self.cpu_s = process_cpu_s(pid) if pid is not None else None
            self._finalizer()
            rp.tracker_done()
        atexit.unregister(self._finalizer)


def process_cpu_s(pid: int) -> float | None:
    """CPU seconds (user + system) that process ``pid`` has used so far, from /proc (Linux); None
    where there is no /proc entry to read."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


#: The worker ``prestart`` started, until ``for_scenario`` takes it.
_early: list[RenderWorker] = []


def prestart(scenario: str, overrides: list[str] | tuple[str, ...] = ()) -> None:
    """Start the render worker of the run a command line names (``epivs-mj run SCENARIO --set
    ...``) before anything else is imported, when its file says ``sensing = "rendered"``: the
    worker's imports (about half of its start) then go on while this process reads the scenario.
    ``for_scenario`` takes it; a guess that proves wrong costs a process that is stopped."""
    if _early or not available() or not _says_rendered(scenario, overrides):
        return
    try:
        _early.append(RenderWorker())
    except RenderWorkerError:
        pass


def drop_prestarted() -> None:
    """Stop the ``prestart`` worker if no run took it (the command failed before its run)."""
    while _early:
        _early.pop().close()


def _says_rendered(scenario: str, overrides: list[str] | tuple[str, ...]) -> bool:
    """Whether the scenario file (a path, or a shipped name) and the ``--set`` overrides give
    ``sensing = "rendered"`` (a guess: any error in them is left to the scenario's own reading)."""
    from pathlib import Path

    from epivs_mj.config.shipped import resolve, tomllib

    sensing = None
    for item in overrides:
        key, _, value = item.partition("=")
        if key.strip() == "sensing":
            sensing = value.strip().strip("'\"")
    if sensing is None:
        try:
            path = Path(scenario) if Path(scenario).is_file() else resolve(scenario)
            sensing = tomllib.loads(path.read_text()).get("sensing")
        except Exception:  # noqa: BLE001 - the scenario's own reading reports it
            return False
    return sensing == "rendered"


def for_scenario(scn: Scenario, timestep: float) -> RenderWorker | None:
    """A render worker for a rendered run when the loop can render one frame ahead (latency at
    least one control period, in whole plant steps of ``timestep``) and this process may start
    one; None to render in-process. It renders the scenario's ``scene``; it is the ``prestart``
    one if there is one. Started early, it gets ready while the caller imports on."""
    early = _early.pop() if _early else None
    cam = scn.camera
    from epivs_mj.config.runnable import real_camera_keys

    real = bool(real_camera_keys(scn))  # a real camera's frames are made in-process
    if (round(cam.latency_s / timestep) < round(1.0 / (cam.rate_hz * timestep)) or real
            or not available()):
        if early is not None:
            early.close()
        return None
    try:
        if early is not None:
            early.configure(cam.camera, scn.scene)
            return early
        return RenderWorker(cam.camera, scn.scene)
    except RenderWorkerError:
        if early is not None:
            early.close()
        return None


def available() -> bool:
    """Whether this process may start a render worker (daemonic processes may not have children)."""
    return not mp.current_process().daemon and os.environ.get("EPIVS_MJ_RENDER_WORKER", "1") != "0"
