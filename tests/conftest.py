"""Shared fixtures: repository paths and a CLI runner."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

os.environ.setdefault("MUJOCO_GL", "egl")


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
    from epivs_mj.rendering import RenderBackendError, select_backend

    try:
        return select_backend()
    except RenderBackendError as exc:  # pragma: no cover - depends on the machine
        pytest.skip(str(exc))
