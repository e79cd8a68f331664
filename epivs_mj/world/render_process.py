"""The render worker's process side (``render_worker``): its main loop and how it is started and
stopped (the resource tracker's share included).

``serve`` runs in the spawned process; ``shutdown`` stops it and frees its shared memory from the
parent. Like ``render_worker``, this module imports no more than the standard library.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from multiprocessing import shared_memory
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import multiprocessing as mp

    import numpy as np


def serve(conn: Connection) -> None:
    """The worker's main loop: imports, then ('configure', camera, slot names, scene) -> ('ready',
    backend); ('render', slot, qpos) -> ('done', slot); ('stop',) or EOF ends it."""
    # One core each: llvmpipe on one thread here, the vision on one in the parent. Two parallel
    # pools on two cores wait on each other's descheduled threads (measured: slower than one
    # process rendering and tracking in turn).
    os.environ["LP_NUM_THREADS"] = "1"
    slots: list[shared_memory.SharedMemory] = []
    views: list[np.ndarray] = []
    try:
        try:
            import mujoco
            import numpy as np

            from epivs_mj.world.physics import World
            from epivs_mj.world.rendering import Renderer

            try:
                msg = conn.recv()
            except (EOFError, OSError):  # the parent is gone, or needs no worker after all
                return
            if msg[0] != "configure":
                return
            _, camera, names, scene = msg
            slots.extend(shared_memory.SharedMemory(name=n) for n in names)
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


def shutdown(proc: mp.process.BaseProcess | None, conn: Connection | None,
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
def main_not_imported() -> Iterator[None]:
    """Spawn without re-running the parent's ``__main__`` in the child (the CLI and all it
    imports: a few hundred ms of the worker's start); ``serve`` needs this package only."""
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


def tracker_started() -> None:
    """Count a live worker; note whether its start also started multiprocessing's resource tracker
    (a process that unlinks shared memory that a killed parent leaves)."""
    from multiprocessing import resource_tracker

    if _tracker["live"] == 0:
        _tracker["ours"] = getattr(resource_tracker._resource_tracker, "_fd", 0) is None
    _tracker["live"] += 1


def tracker_done() -> None:
    """With the last live worker gone, stop the resource tracker if a worker started it, so that
    no process outlives the run (it would exit, unreaped, only after this one)."""
    from multiprocessing import resource_tracker

    _tracker["live"] = max(0, _tracker["live"] - 1)
    if _tracker["live"] == 0 and _tracker["ours"]:
        _tracker["ours"] = False
        stop = getattr(resource_tracker._resource_tracker, "_stop", None)
        if stop is not None:
            stop()
