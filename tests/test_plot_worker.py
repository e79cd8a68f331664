"""The plot worker (epivs_mj.outputs.plot_worker): the same figures as make_plots, in two processes, and a
run that keeps its records and its plots when the worker fails."""

from __future__ import annotations

import os
import shutil
import signal
from pathlib import Path

import pytest
from conftest import SCENARIOS

from epivs_mj.cli import main as cli_main
from epivs_mj.config import scenario
from epivs_mj.outputs import plot_worker, record
from epivs_mj.outputs.plots import PLOT_NAMES
from epivs_mj.run import loop


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished fig5_case1_direct run (exact sensing, kinematic plant), without plots."""
    out = tmp_path_factory.mktemp("worker_run")
    loop.run(scenario.load(SCENARIOS / "paper" / "fig5_case1_direct.toml"), out)
    return out


def _copy(run_dir: Path, dest: Path) -> Path:
    shutil.copytree(run_dir, dest, ignore=shutil.ignore_patterns("plots"))
    return dest


def _expected(run: Path, fmt: str = "png") -> list[Path]:
    return [run / "plots" / f"{n}.{fmt}" for n in PLOT_NAMES]


@pytest.mark.parametrize("jobs", [1, 2])
def test_draw_split_writes_what_make_plots_writes(run_dir: Path, tmp_path: Path, jobs: int) -> None:
    run = _copy(run_dir, tmp_path / "r")
    paths = plot_worker.draw_split(run, ("png", "svg"), jobs=jobs)
    want = [run / "plots" / f"{n}.{f}" for n in PLOT_NAMES for f in ("png", "svg")]
    assert paths == want
    assert all(p.stat().st_size > 1000 for p in paths)


def test_blank_figures_are_used_and_match_the_names(run_dir: Path, tmp_path: Path) -> None:
    from epivs_mj.outputs import plots

    assert tuple(s.name for s in plots.FIGURES) == PLOT_NAMES
    blanks = plots.blank_figures()
    assert sum(map(len, blanks.values())) == len(PLOT_NAMES)
    run = _copy(run_dir, tmp_path / "r")
    assert plot_worker.draw_split(run, jobs=1, blanks=blanks) == _expected(run)
    assert not any(blanks.values())  # every one drawn into


def test_worker_draws_and_leaves(run_dir: Path, tmp_path: Path) -> None:
    run = _copy(run_dir, tmp_path / "r")
    worker = plot_worker.PlotWorker()
    try:
        assert worker.draw(run) == _expected(run)
    finally:
        worker.close()
    assert worker._proc.poll() == 0
    assert all(p.is_file() for p in _expected(run))


def test_a_dead_worker_means_plots_drawn_here(run_dir: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    run = _copy(run_dir, tmp_path / "r")
    worker = plot_worker.PlotWorker()
    os.kill(worker.pid, signal.SIGKILL)
    worker._proc.wait(10.0)
    assert plot_worker.plots_of(run, ("png",), worker) == _expected(run)
    assert "drawing in this process" in capsys.readouterr().err
    assert all(p.is_file() for p in _expected(run))


def test_a_figure_not_written_is_named_once_not_drawn_again(tmp_path: Path,
                                                           capfd: pytest.CaptureFixture[str]) -> None:
    """A write failure in the worker (here plots/ is a file) comes back as one WriteError naming
    the path: not drawn again in this process, and no traceback from the worker."""
    (tmp_path / "plots").write_text("a file where the folder goes")
    worker = plot_worker.PlotWorker()
    try:
        with pytest.raises(record.WriteError) as err:
            plot_worker.plots_of(tmp_path, ("png",), worker)
    finally:
        worker.close()
    assert str(err.value) == f"cannot write {tmp_path / 'plots'}: File exists"
    assert worker._proc.poll() == 0
    assert capfd.readouterr().err == ""  # neither "drawing in this process" nor a traceback


def test_a_worker_error_is_reported_not_raised(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    worker = plot_worker.PlotWorker()
    try:  # a format matplotlib does not know: not a write failure, so drawn here (which raises)
        assert worker.draw(tmp_path, ("bogus",)) is None
    finally:
        worker.close()
    assert "plot worker: ValueError" in capsys.readouterr().err
    assert worker._proc.poll() == 0


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_figure_that_fails_to_write_is_removed_and_named(run_dir: Path, tmp_path: Path, jobs: int,
                                                           monkeypatch: pytest.MonkeyPatch,
                                                           capfd: pytest.CaptureFixture[str]) -> None:
    """EIO while one figure is saved (in this process or its fork): that figure's torn file is
    removed, the error names it, the figures drawn before stay, and no process prints a traceback."""
    import errno

    from matplotlib.figure import Figure

    run = _copy(run_dir, tmp_path / "r")
    bad = run / "plots" / "state.png"
    save = Figure.savefig

    def savefig(self, path, *a, **kw):
        if Path(path) == bad:
            Path(path).write_bytes(b"\x89PNG torn")
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        return save(self, path, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", savefig)
    with pytest.raises(record.WriteError) as err:
        plot_worker.draw_split(run, ("png",), jobs=jobs)
    assert str(err.value) == f"cannot write {bad}: Input/output error"
    assert not bad.exists()
    assert "Traceback" not in capfd.readouterr().err


def test_no_worker_where_matplotlib_is_imported_or_switched_off(monkeypatch: pytest.MonkeyPatch) -> None:
    import epivs_mj.outputs.plots  # noqa: F401 - imported: drawing here costs no import

    assert plot_worker.start() is None
    monkeypatch.delitem(__import__("sys").modules, "epivs_mj.outputs.plots")
    monkeypatch.setenv("EPIVS_MJ_PLOT_WORKER", "0")
    assert plot_worker.start() is None


def test_run_without_plots_starts_no_worker(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse() -> None:
        raise AssertionError("a plot worker was started")

    monkeypatch.setattr(plot_worker, "start", refuse)
    rc = cli_main(["run", str(SCENARIOS / "paper" / "fig5_case1_direct.toml"), "--out",
                   str(tmp_path / "r"), "--quiet", "--no-plots"])
    assert rc == 0 and not (tmp_path / "r" / "plots").exists()


def test_cli_run_and_plot_write_every_figure(cli, tmp_path: Path) -> None:
    run = tmp_path / "r"
    r = cli("run", str(SCENARIOS / "paper" / "fig5_case1_direct.toml"), "--out", str(run), "--quiet")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert sorted(p.name for p in (run / "plots").iterdir()) == sorted(f"{n}.png" for n in PLOT_NAMES)
    shutil.rmtree(run / "plots")
    r = cli("plot", str(run))
    assert r.returncode == 0 and r.stdout.startswith(f"{len(PLOT_NAMES)} plots"), r.stderr
    assert all(p.is_file() for p in _expected(run))


def test_a_rendered_run_with_its_render_worker_ends_with_plots(cli, tmp_path: Path,
                                                               render_backend: str) -> None:
    """Two helper processes at once (render worker, plot worker): the run ends, plots and all."""
    run = tmp_path / "r"
    r = cli("run", "lab_direct", "--out", str(run), "--quiet", "--set", "duration_s=0.5", timeout=300)
    assert r.returncode in (0, 1) and r.stderr == "", r.stderr
    assert all(p.is_file() for p in _expected(run))
