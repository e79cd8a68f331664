"""A render worker that dies mid-run (SIGKILL, as the OOM killer sends) is replaced: the run goes
on with a fresh worker, or rendering in-process, and its log.csv is byte-identical to the run whose
worker did not die; metrics.json's ``faults`` says what happened, and nothing is left behind."""

import json
import multiprocessing
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS

from epivs_mj.config import scenario
from epivs_mj.run import loop
from epivs_mj.world import render_worker

LAB = SCENARIOS / "rendered" / "lab_direct.toml"
SHORT = ["duration_s=4"]

pytestmark = pytest.mark.usefixtures("render_backend")


def _instants(n: int, seed: int = 27) -> list[float]:
    """``n`` seeded sim times (whole 0.1 s periods of the 4 s run) at which to kill the worker."""
    periods = np.round(np.arange(1, 39) * 0.1, 1)
    return sorted(float(t) for t in np.random.default_rng(seed).choice(periods, n, replace=False))


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory) -> tuple[bytes, dict]:
    """log.csv and metrics of the shortened lab_direct whose render worker lives."""
    out = tmp_path_factory.mktemp("undisturbed")
    m = loop.run(scenario.load(LAB, SHORT), out)
    assert m["faults"] == {"worker_restarts": 0, "incidents": []}
    return (out / "log.csv").read_bytes(), m


def _gone(worker) -> bool:
    """The worker's process has exited and been reaped, and its shared memory is unlinked."""
    return (worker._proc is not None and worker._proc.exitcode is not None
            and not any(Path("/dev/shm", s.name).exists() for s in worker._slots))


def _kill(worker, wait: bool) -> None:
    """SIGKILL the worker's process; ``wait``: until it is gone (the next call finds a broken pipe)."""
    os.kill(worker.pid, signal.SIGKILL)
    if wait:
        multiprocessing.connection.wait([worker._proc.sentinel], 10.0)


def _killed_run(tmp_path: Path, at: list[float], wait: bool = True,
                over: list[str] = SHORT) -> tuple[bytes, dict]:
    """The run whose current render worker (the sensing's) is killed at each sim time of ``at``
    (from the progress callback, once per period)."""
    scn = scenario.load(LAB, over)
    first = render_worker.for_scenario(scn, scn.sim.timestep_s)
    assert first is not None
    due = list(at)
    run = None

    def progress(t: float) -> None:
        if due and t >= due[0] - 1e-9:
            due.pop(0)
            if run.sensing.worker is not None:  # none once frames are rendered in-process
                _kill(run.sensing.worker, wait)

    run = loop.Run(scn, tmp_path, progress=progress, render_worker=first)
    m = run.execute()
    assert due == [], "the run ended before every kill"
    return (tmp_path / "log.csv").read_bytes(), m


def _check_clean(workers) -> None:
    assert workers and all(_gone(w) for w in workers)
    assert multiprocessing.active_children() == []
    assert not [n for n in os.listdir("/dev/shm") if n.startswith(f"epivs_{os.getpid()}_")]


def test_a_killed_worker_is_replaced_and_the_log_is_byte_identical(tmp_path, undisturbed, workers):
    at = _instants(1)
    log, m = _killed_run(tmp_path, at)
    base_log, base = undisturbed
    assert log == base_log and log.count(b"\n") >= 30
    assert m["stop_reason"] == base["stop_reason"]
    faults = json.loads((tmp_path / "metrics.json").read_text())["faults"]
    assert faults["worker_restarts"] == 1 and len(faults["incidents"]) == 1, faults
    line = faults["incidents"][0]
    assert "\n" not in line and f"t = {at[0]:.3f} s" in line, line
    assert "killed by signal 9 (SIGKILL)" in line and "fresh render worker" in line, line
    assert len(workers) == 2  # the one handed in and its replacement
    _check_clean(workers)


@pytest.mark.slow
@pytest.mark.parametrize("i", range(5))
def test_a_worker_killed_at_any_of_five_seeded_instants(tmp_path, undisturbed, workers, i):
    """The issue's done-when: killed at each of 5 seeded instants (without waiting for it to go,
    so that its death is found by a send or a receive, whichever comes first)."""
    at = _instants(5)[i]
    log, m = _killed_run(tmp_path, [at], wait=False)
    assert log == undisturbed[0]
    assert m["stop_reason"] == undisturbed[1]["stop_reason"]
    assert m["faults"]["worker_restarts"] == 1 and len(m["faults"]["incidents"]) == 1, m["faults"]
    line = m["faults"]["incidents"][0]  # found at once, or by the next period's send (it takes
    assert f"t = {at:.3f} s" in line or f"t = {at + 0.1:.3f} s" in line, line  # ~20 ms to exit)
    _check_clean(workers)


@pytest.mark.slow
def test_a_worker_that_keeps_dying_ends_in_process(tmp_path, undisturbed, workers):
    """Killed every few periods: three fresh workers, then frames rendered in this process (the
    fifth instant finds no worker to kill); the log still byte-identical."""
    at = [0.5, 0.9, 1.3, 1.7, 2.1]
    log, m = _killed_run(tmp_path, at)
    assert log == undisturbed[0]
    faults = m["faults"]
    assert faults["worker_restarts"] == 3 and len(faults["incidents"]) == 4, faults
    assert "main process" in faults["incidents"][3] and "3 restarts used" in faults["incidents"][3]
    assert all(f"t = {t:.3f} s" in line for t, line in zip(at[:4], faults["incidents"], strict=True))
    assert len(workers) == 4
    _check_clean(workers)


def test_no_fresh_worker_renders_in_process(tmp_path, undisturbed, workers, monkeypatch):
    def refuse(self):
        raise render_worker.RenderWorkerError("cannot start a render worker: refused here")

    monkeypatch.setattr(render_worker.RenderWorker, "replacement", refuse)
    log, m = _killed_run(tmp_path, [1.0])
    assert log == undisturbed[0]
    faults = m["faults"]
    assert faults["worker_restarts"] == 0 and len(faults["incidents"]) == 1, faults
    assert "main process" in faults["incidents"][0] and "refused here" in faults["incidents"][0]
    _check_clean(workers)


def test_a_worker_killed_before_the_first_frame_is_replaced(tmp_path, undisturbed, workers):
    """Killed while it starts (before the start images I3, I1): found at the first frame."""
    scn = scenario.load(LAB, SHORT)
    first = render_worker.for_scenario(scn, scn.sim.timestep_s)
    _kill(first, wait=True)
    m = loop.run(scn, tmp_path, render_worker=first)
    assert (tmp_path / "log.csv").read_bytes() == undisturbed[0]
    assert m["faults"]["worker_restarts"] == 1, m["faults"]
    assert "t = 0.000 s" in m["faults"]["incidents"][0]
    _check_clean(workers)


def test_a_worker_error_is_not_a_death(tmp_path):
    """A worker that reports an error (its process alive, not killed) still ends the run with it."""
    scn = scenario.load(LAB, ["duration_s=1"])
    w = render_worker.for_scenario(scn, scn.sim.timestep_s)
    w.submit(np.zeros(3))  # the wrong qpos size: the worker's own ValueError
    with pytest.raises(render_worker.RenderWorkerError) as info:
        w.result(0)
    assert not isinstance(info.value, render_worker.RenderWorkerDied)
    assert "ValueError" in str(info.value)
    w.close()
    assert _gone(w)
