"""A sweep survives its workers: a worker process killed mid-run is replaced and its run retried
(``--retries``), a run whose worker dies on every try is a ``worker_lost`` row, on local workers
and on Dask; the seeded fault schedule (``EPIVS_MJ_FAULT_KILL``) kills a worker deterministically."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, SCENARIOS

from epivs_mj import api, cli
from epivs_mj.studies import executor, pool

BASE = SCENARIOS / "paper" / "fig5_case1_direct.toml"
# five runs of about 0.25 s each (exact sensing, kinematic plant) that converge at 18-20 s
FIVE = f'base = "{BASE}"\nname = "five"\nrepeats = 5\n[sets]\ncamera.noise_px = 0.2\n'


def _sweep(tmp_path: Path, text: str = FIVE) -> Path:
    p = tmp_path / "sw.toml"
    p.write_text(text)
    return p


def _rows(out: Path) -> list[dict]:
    with open(out / "results.csv") as f:
        return list(csv.DictReader(f))


def _no_wall(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended and been reaped (a zombie still has its /proc entry)."""
    return not Path(f"/proc/{pid}").exists()


def _tries(out: Path, row: dict) -> list[int]:
    """The pids of the tries of a run named in the fault schedule."""
    return [int(x) for x in (out / row["run_dir"] / executor.TRIES_FILE).read_text().split()]


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory) -> Path:
    """The five runs without a fault."""
    out = tmp_path_factory.mktemp("undisturbed") / "out"
    assert cli.main(["sweep", str(_sweep(out.parent)), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    return out


# --- the pieces -------------------------------------------------------------------------------------


def test_fault_schedule_and_the_messages_of_a_death():
    assert executor.fault_schedule("1:5.0, 3:0.5:2,4:1:*") == [(1, 5.0, 1), (3, 0.5, 2), (4, 1.0, None)]
    assert executor.fault_schedule("") == []
    with pytest.raises(ValueError, match="EPIVS_MJ_FAULT_KILL: bad entry 'x:1'"):
        executor.fault_schedule("x:1")
    assert pool.death(-9) == "killed by signal 9 (SIGKILL)"
    assert pool.death(3) == "exit code 3"
    assert pool.lost_message(["killed by signal 9 (SIGKILL)"] * 3) == (
        "worker lost: killed by signal 9 (SIGKILL) on each of 3 tries")
    assert pool.lost_message(["exit code 1"]) == "worker lost: exit code 1 on its only try"


def test_fault_hook_counts_the_tries_and_fires_on_the_one_named(tmp_path, monkeypatch):
    monkeypatch.delenv(executor.FAULT_ENV, raising=False)
    assert executor.fault_hook(1, tmp_path / "a") is None and not (tmp_path / "a").exists()
    monkeypatch.setenv(executor.FAULT_ENV, "1:2.0:2,5:1.0")
    assert executor.fault_hook(1, tmp_path / "a") is None  # first try: not named
    hook = executor.fault_hook(1, tmp_path / "a")  # second try: named
    assert hook is not None
    hook(1.9)  # before the instant: nothing
    assert executor.fault_hook(2, tmp_path / "b") is None and not (tmp_path / "b").exists()
    assert len((tmp_path / "a" / executor.TRIES_FILE).read_text().split()) == 2


def _job(job: tuple) -> object:
    """A job ``(index, what, arg)`` for the pool test, in a spawned worker (this module imports there)."""
    _, what, arg = job
    if what == "exit":
        os._exit(arg)
    if what == "raise":
        raise ValueError("no good")
    if what == "once":  # SIGKILL on the first try only
        mark = Path(arg)
        if not mark.exists():
            mark.write_text("")
            os.kill(os.getpid(), signal.SIGKILL)
    return os.getpid()


def test_the_pool_retries_a_dead_worker_fails_a_raising_job_alone_and_leaves_no_process(tmp_path):
    jobs = [(0, "once", str(tmp_path / "m")), (1, "exit", 3), (2, "raise", None), (3, "ok", None),
            (4, "ok", None)]
    got: dict[int, object] = {}
    executor.run_all(_job, jobs, lambda j, r: got.__setitem__(j[0], r), workers=2,
                     failed=lambda j, m: ("failed", m), lost=lambda j, m: ("lost", m), key=str)
    assert got[1] == ("lost", "worker lost: exit code 3 on each of 3 tries")
    assert got[2] == ("failed", "worker failed: ValueError: no good")  # it raised: not retried
    pids = [got[i] for i in (0, 3, 4)]
    assert all(isinstance(p, int) for p in pids), got
    assert all(_gone(p) for p in pids)  # every worker ended and was reaped


# --- sweeps ------------------------------------------------------------------------------------------


def test_a_worker_killed_mid_run_is_replaced_and_every_run_converges(tmp_path, monkeypatch, undisturbed):
    monkeypatch.setenv(executor.FAULT_ENV, "2:10.0")  # job 2's worker dies 10 s into its first try
    out = tmp_path / "out"
    assert cli.main(["sweep", str(_sweep(tmp_path)), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    rows = _rows(out)
    assert [r["stop_reason"] for r in rows] == ["converged"] * 5
    assert _no_wall(rows) == _no_wall(_rows(undisturbed))
    first, second = _tries(out, rows[2])
    assert first != second and _gone(first)  # a fresh worker ran it again; the dead one reaped
    for r in rows:
        log = r["run_dir"] + "/log.csv"
        assert (out / log).read_bytes() == (undisturbed / log).read_bytes()


def test_a_run_whose_worker_dies_on_every_try_is_worker_lost_and_reruns_on_resume(tmp_path, monkeypatch,
                                                                                  capsys, undisturbed):
    monkeypatch.setenv(executor.FAULT_ENV, "1:5.0:*")
    out = tmp_path / "out"
    path = _sweep(tmp_path)
    assert cli.main(["sweep", str(path), "--out", str(out), "--workers", "2", "--retries", "1"]) == 1
    assert "4 converged, 1 failed" in capsys.readouterr().out
    rows = _rows(out)
    assert [r["stop_reason"] for r in rows] == ["converged", "worker_lost", "converged", "converged",
                                                "converged"]
    assert rows[1]["message"] == "worker lost: killed by signal 9 (SIGKILL) on each of 2 tries"
    assert rows[1]["converged"] == "False" and len(_tries(out, rows[1])) == 2
    assert not (out / rows[1]["run_dir"] / "metrics.json").exists()
    monkeypatch.delenv(executor.FAULT_ENV)
    again = api.sweep(path, out, workers=1, retries=0)  # resumes: only the lost run runs
    assert [r["stop_reason"] for r in again] == ["converged"] * 5
    assert _no_wall(_rows(out)) == _no_wall(_rows(undisturbed))


def test_bad_retries_exit_2_with_one_line(tmp_path, capsys):
    assert cli.main(["sweep", str(_sweep(tmp_path)), "--out", str(tmp_path / "o"), "--retries", "-1"]) == 2
    assert capsys.readouterr().err == "epivs-mj: error: --retries: must be >= 0, got -1\n"


def _dask_sweep(tmp_path: Path, *extra: str) -> tuple[int, Path]:
    out = tmp_path / "out"
    code = cli.main(["sweep", str(_sweep(tmp_path)), "--out", str(out), "--workers", "2", "--quiet",
                     "--scheduler", "local", *extra])
    return code, out


def test_dask_retries_a_killed_worker_with_the_rows_of_an_undisturbed_sweep(tmp_path, monkeypatch,
                                                                             undisturbed):
    pytest.importorskip("distributed")
    monkeypatch.setenv(executor.FAULT_ENV, "1:5.0")
    code, out = _dask_sweep(tmp_path)
    assert code == 0
    rows = _rows(out)
    assert _no_wall(rows) == _no_wall(_rows(undisturbed))
    assert len(_tries(out, rows[1])) == 2


def test_dask_a_job_whose_worker_dies_on_every_try_is_worker_lost(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setenv(executor.FAULT_ENV, "4:8.0:*")  # the last job: no other waits behind it
    code, out = _dask_sweep(tmp_path, "--retries", "1")
    assert code == 1
    rows = _rows(out)
    assert [r["stop_reason"] for r in rows] == ["converged"] * 4 + ["worker_lost"]
    assert rows[4]["message"] == "worker lost: the Dask worker died on each of 2 tries (KilledWorker)"
    assert len(_tries(out, rows[4])) == 2


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def test_an_interrupted_sweep_stops_its_workers(tmp_path):
    text = FIVE.replace("repeats = 5", "repeats = 400")
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "epivs_mj", "sweep", str(_sweep(tmp_path, text)), "--out",
                          str(out), "--workers", "2", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "results.csv").exists():
        time.sleep(0.1)
    workers = _children(p.pid)
    os.killpg(p.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole process group
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err == "epivs-mj: interrupted\n"
    assert len(workers) >= 2
    deadline = time.time() + 10
    while time.time() < deadline and not all(_gone(w) for w in workers):
        time.sleep(0.1)
    assert all(_gone(w) for w in workers)


@pytest.mark.slow
def test_a_rendered_sweep_with_a_worker_killed_mid_run_ends_with_five_converged_rows(
        tmp_path, monkeypatch, render_backend):
    """The issue's figure: 5 rendered lab_direct runs on 2 workers (about 40 s for both sweeps)."""
    text = (f'base = "{SCENARIOS / "rendered" / "lab_direct.toml"}"\nname = "r5"\nrepeats = 5\n'
            "[sets]\ncamera.noise_px = 0.5\n")
    path = _sweep(tmp_path, text)
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(ref), "--workers", "2", "--quiet"]) == 0
    monkeypatch.setenv(executor.FAULT_ENV, "1:8.0")  # 8 s into the 18 s of run 1
    assert cli.main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    rows = _rows(out)
    assert [r["stop_reason"] for r in rows] == ["converged"] * 5
    assert _no_wall(rows) == _no_wall(_rows(ref))
    for r in rows:
        log = r["run_dir"] + "/log.csv"
        assert (out / log).read_bytes() == (ref / log).read_bytes()
    killed = _tries(out, rows[1])[0]
    assert _gone(killed) and not list(pool.SHM_DIR.glob(f"{pool.SHM_PREFIX}{killed}_*"))
