"""Shared fixtures: repository paths and a CLI runner."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

#: The settings the lab scenarios carried before the robust profile became the default: the paper's
#: law with a wider band, a boundary layer and triangle distances. Tests of mechanisms (such as the
#: arrival check) that need a run known to stop short use them.
PAPER_LAB = ['controller.profile="paper"', "controller.d23_m=5.0", "controller.d12_m=5.0",
             'controller.distances="triangle"', "controller.threshold_rad=0.08",
             "controller.escape_band=1.5", "controller.boundary_px=10.0", "controller.k1=0.02",
             "controller.stop_heading_px=3.0"]

os.environ.setdefault("MUJOCO_GL", "egl")


#: A bare rendered lab scenario (the MuJoCo plant, 10 Hz, 0.1 s latency, lab_direct's start), as
#: a user writes one; tests add keys to it.
RENDERED_TOML = """\
sensing = "rendered"
plant = "mujoco"
[start]
x = 0.8
z = -2.5
phi_deg = 10.0
[camera]
rate_hz = 10.0
latency_s = 0.1
"""


def interrupt_run(scenario: Path, out: Path, rows: int) -> tuple[subprocess.Popen, str]:
    """Start ``epivs-mj run SCENARIO --out OUT`` in its own process group, send it SIGINT once
    ``log.csv`` has ``rows`` lines, and wait; returns the process and its stderr."""
    import signal
    import time

    p = subprocess.Popen([sys.executable, "-m", "epivs_mj", "run", str(scenario), "--out", str(out),
                          "--quiet", "--no-plots"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    log = out / "log.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not log.exists() or log.read_text().count("\n") < rows):
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    return p, err


def run_cli(*args: str, timeout: float = 600.0) -> subprocess.CompletedProcess:
    """Run ``python -m epivs_mj ARGS`` as a user would; returns the completed process."""
    return subprocess.run([sys.executable, "-m", "epivs_mj", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture(scope="session")
def render_backend() -> str:
    """The off-screen GL backend of this machine; skips the test where none renders."""
    from epivs_mj.world.rendering import RenderBackendError, select_backend

    try:
        return select_backend()
    except RenderBackendError as exc:  # pragma: no cover - depends on the machine
        pytest.skip(str(exc))


@pytest.fixture
def workers(monkeypatch):
    """Every RenderWorker made during the test (tests of the render worker and its faults)."""
    from epivs_mj.world import render_worker

    made = []
    init = render_worker.RenderWorker.__init__

    def record(self, *a, **k):
        init(self, *a, **k)
        made.append(self)

    monkeypatch.setattr(render_worker.RenderWorker, "__init__", record)
    return made


@pytest.fixture(scope="module")
def lab_world(render_backend: str):
    """The lab's World of the default camera and a Renderer of it (closed after the module)."""
    from epivs_mj.geometry import Camera
    from epivs_mj.world.physics import World
    from epivs_mj.world.rendering import Renderer

    world = World(Camera())
    renderer = Renderer(world.model)
    yield world, renderer
    renderer.close()
