"""What every measurement of ``epivs-mj bench`` shares: its scenarios, the scratch folder its runs
write into, and the description of the machine.

The runs write their records into a RAM-backed folder (/dev/shm) where there is one (``scratch``):
the fsyncs of a run's records on a shared disk are a quarter of an exact run and vary by the run.
"""

from __future__ import annotations

import os
import platform
import statistics
import tempfile
from pathlib import Path
from typing import Any

from epivs_mj.config.scenario import Scenario, from_dict

EXACT = {"name": "bench_exact", "sensing": "exact", "plant": "kinematic", "duration_s": 20.0,
         "start": {"x": 3.0, "z": -8.0, "phi_deg": 30.0}, "camera": {"rate_hz": 50.0},
         "controller": {"stop_px": 1e-9}}
POINTS = {**EXACT, "name": "bench_points", "sensing": "points"}
RENDERED = {"name": "bench_rendered", "sensing": "rendered", "plant": "mujoco", "duration_s": 6.0,
            "start": {"x": 0.8, "z": -2.5, "phi_deg": 10.0},
            "camera": {"rate_hz": 10.0, "latency_s": 0.1},
            "controller": {"d23_m": 5.0, "d12_m": 5.0, "T_s": 18.0, "stop_px": 0.5,
                           "stop_heading_px": 3.0}}
SWEEP_POINTS = {"name": "bench_sweep", "sensing": "points", "plant": "mujoco", "duration_s": 20.0,
                "start": {"x": 0.8, "z": -2.5, "phi_deg": 10.0},
                "camera": {"rate_hz": 10.0, "latency_s": 0.1}, "points": {"cloud": "paper"},
                "controller": {"d23_m": 5.0, "d12_m": 5.0, "T_s": 18.0, "stop_px": 0.5,
                               "stop_heading_px": 3.0}}


#: A RAM-backed folder for the bench's run records, where the machine has one.
SHM = Path("/dev/shm")


def scratch_root() -> str | None:
    """Where the bench's runs write their records: ``SHM`` when it is a writable folder (its
    fsync is free), else None (the system's temp folder)."""
    return str(SHM) if SHM.is_dir() and os.access(SHM, os.W_OK) else None


def scratch() -> tempfile.TemporaryDirectory:
    """A temporary folder under ``scratch_root`` for the runs of one measurement.

    Each run fsyncs scenario.toml, log.csv and timing.csv inside its timed part; on a shared disk
    those three cost 4-16 ms, a quarter of an exact run's 50 ms, and vary with the other users of
    the disk. In RAM the figures are the loop's own."""
    return tempfile.TemporaryDirectory(prefix="epivs-bench-", dir=scratch_root())


def median(xs: list[float]) -> float:
    """The median of ``xs``; NaN for none."""
    return float(statistics.median(xs)) if xs else float("nan")


def machine() -> dict[str, Any]:
    """Platform, CPU count, Python and package versions, the GL backend and renderer."""
    import importlib.metadata as md

    versions = {}
    for pkg in ("epivs-mj", "mujoco", "numpy", "opencv-contrib-python-headless", "matplotlib", "dask",
                "distributed"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    info: dict[str, Any] = {"platform": platform.platform(), "processor": platform.processor() or
                            platform.machine(), "cpu_count": os.cpu_count(),
                            "python": platform.python_version(), "versions": versions,
                            "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
                            "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS"),
                            "scratch": scratch_root() or tempfile.gettempdir()}
    try:
        from epivs_mj.world.rendering import select_backend

        info["gl_backend"] = select_backend()
        info["gl_renderer"] = _gl_renderer(info["gl_backend"])
    except Exception as exc:  # noqa: BLE001 - report, do not fail the bench
        info["gl_backend"] = None
        info["gl_error"] = f"{type(exc).__name__}: {exc}"
    return info


def _gl_renderer(backend: str) -> str | None:
    """GL_RENDERER of an off-screen context (e.g. 'llvmpipe (LLVM 15.0.7, 256 bits)'), if readable."""
    try:
        from epivs_mj.world.rendering import _context_class

        ctx = _context_class(backend)(16, 16)
        ctx.make_current()
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
        ctx.free()
        return name.decode() if isinstance(name, bytes) else str(name)
    except Exception:  # noqa: BLE001
        return None


def bench_scenario(data: dict, **top: Any) -> Scenario:
    """The scenario of one of the bench's dicts, with top-level keys ``top`` replaced."""
    return from_dict({**data, **top}, "bench")
