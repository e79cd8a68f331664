"""Write failures of ``epivs-mj run`` (a full disk, EIO, a read-only or vanished ``--out``): one line
each on stderr naming the file and the error, no traceback from any process, what was written
before left readable (log.csv at a whole row, metrics.json whole or absent), and the exit code of
the undisturbed run where only the plots or the video failed.

The full disk is a tmpfs mounted in a mount namespace of its own (``unshare``); its size, or its
number of inodes (a new file each: deterministic), decides where the run meets it. EIO comes from a
wrapper that patches ``os.write`` before it runs the command.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, SCENARIOS

import epivs_mj.cli as command
from epivs_mj.outputs import plot_worker
from epivs_mj.outputs.plots import PLOT_NAMES

DIRECT = str(SCENARIOS / "paper" / "fig5_case1_direct.toml")  # exact, kinematic: ~1 s, 1030 rows
#: The same scenario at 10 Hz under the default law: converges in 188 periods, a short video.
VIDEO_SET = ["--set", "camera.rate_hz=10", "--set", 'controller.profile="robust"']

#: Runs ``epivs-mj ARGS`` with ``os.write`` failing (errno ``FAULT_ERRNO``) once ``FAULT_AFTER``
#: bytes went to files under ``FAULT_OUT`` whose name holds ``FAULT_MATCH``.
WRAPPER = """
import errno, os, runpy, sys
out, match = os.environ["FAULT_OUT"], os.environ["FAULT_MATCH"]
left, code = [int(os.environ["FAULT_AFTER"])], getattr(errno, os.environ["FAULT_ERRNO"])
real = os.write

def write(fd, data):
    name = os.path.realpath(f"/proc/self/fd/{fd}")
    if not (name.startswith(out) and match in os.path.basename(name)):
        return real(fd, data)
    if left[0] <= 0:
        raise OSError(code, os.strerror(code))
    n = real(fd, bytes(data[:left[0]]))
    left[0] -= n
    return n

os.write = write
sys.argv = ["epivs-mj", *sys.argv[1:]]
runpy.run_module("epivs_mj", run_name="__main__")
"""


def _unshare() -> list[str]:
    return ["unshare", "--mount"] if os.geteuid() == 0 else \
        ["unshare", "--user", "--map-root-user", "--mount"]


@pytest.fixture(scope="session")
def tmpfs() -> None:
    """Skips where this machine cannot mount a tmpfs in a mount namespace of its own."""
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare (util-linux) to mount a small filesystem")
    probe = subprocess.run([*_unshare(), "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs in a namespace here: {probe.stderr.strip()}")


def _in_tmpfs(tmp_path: Path, options: str, *args: str, out: str = "r") -> tuple[int, list[str], Path]:
    """``epivs-mj ARGS --out MNT/OUT`` on a tmpfs mounted with ``options``; the exit code, the
    lines of stderr and a copy of what the run left (``tmp_path/left``, absent if nothing)."""
    mnt, err, left = tmp_path / "mnt", tmp_path / "stderr", tmp_path / "left"
    mnt.mkdir()
    script = ('mount -t tmpfs -o "$1" tmpfs "$2" || exit 99; m="$2"; e="$3"; l="$4"; o="$5"; shift 5; '
              '"$@" --out "$m/$o" 2>"$e"; rc=$?; [ -e "$m/$o" ] && cp -a "$m/$o" "$l"; exit $rc')
    p = subprocess.run([*_unshare(), "sh", "-c", script, "sh", options, str(mnt), str(err), str(left),
                        out, sys.executable, "-m", "epivs_mj", *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode != 99, p.stderr
    return p.returncode, err.read_text().splitlines(), left


def _wrapped(tmp_path: Path, match: str, after: int, errno: str, *args: str) -> tuple[int, list[str], Path]:
    """``epivs-mj ARGS --out tmp_path/r`` with writes to its files named ``*match*`` failing."""
    if not os.path.isdir("/proc/self/fd"):
        pytest.skip("needs /proc/self/fd to tell the file a write goes to")
    wrapper = tmp_path / "wrapper.py"
    wrapper.write_text(WRAPPER)
    out = tmp_path / "r"
    env = {**os.environ, "FAULT_OUT": str(out), "FAULT_MATCH": match, "FAULT_AFTER": str(after),
           "FAULT_ERRNO": errno}
    p = subprocess.run([sys.executable, str(wrapper), *args, "--out", str(out)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    return p.returncode, p.stderr.splitlines(), out


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run every disturbed one is compared with: fig5_case1_direct, plots and all."""
    out = tmp_path_factory.mktemp("undisturbed") / "r"
    p = subprocess.run([sys.executable, "-m", "epivs_mj", "run", DIRECT, "--out", str(out), "--quiet"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and p.stderr == "", p.stderr
    return out


def _check_left(left: Path, undisturbed: Path) -> dict | None:
    """What a disturbed run left is readable: log.csv and timing.csv end at a whole row, log.csv's
    rows are the undisturbed run's first rows, metrics.json parses or is absent, no temporary;
    returns the metrics (None if absent)."""
    assert not [p.name for p in left.rglob("*") if p.name.endswith(".tmp") or ".part." in p.name]
    log = (left / "log.csv").read_text()
    assert log == "" or log.endswith("\n")
    assert (undisturbed / "log.csv").read_text().startswith(log)
    timing = left / "timing.csv"
    assert not timing.exists() or timing.read_text() == "" or timing.read_text().endswith("\n")
    metrics = left / "metrics.json"
    return json.loads(metrics.read_text()) if metrics.exists() else None


def _one_line_each(lines: list[str], most: int = 3) -> None:
    assert 1 <= len(lines) <= most, lines
    assert not any("Traceback" in ln for ln in lines), lines
    assert all(ln.startswith("epivs-mj: ") for ln in lines), lines


# -- a full disk (tmpfs) ---------------------------------------------------------------------------

def test_a_disk_that_fills_during_the_log_stops_the_run_write_failed(tmp_path, tmpfs, undisturbed):
    rc, lines, left = _in_tmpfs(tmp_path, "size=200k", "run", DIRECT, "--quiet")
    _one_line_each(lines)
    assert rc == 1
    assert lines[0].startswith(f"epivs-mj: error: cannot write {tmp_path / 'mnt' / 'r'}/")
    assert lines[0].endswith(".csv: No space left on device")
    assert all("No space left on device" in ln for ln in lines)
    metrics = _check_left(left, undisturbed)
    rows = (left / "log.csv").read_text().count("\n")
    assert 100 < rows < 1030  # written up to the full disk, not past it
    if metrics is not None:  # the rows' truncation may leave it room
        assert metrics["stop_reason"] == "write_failed" and "No space left" in metrics["message"]
    assert not (left / "plots").exists()  # records failed: no plots drawn


@pytest.mark.parametrize("inodes, what, rc", [
    (4, "timing.csv", 1),  # the run's third file: no run
    (5, "metrics.json", 1),  # the run ended; its metrics have no room
    (6, "plots", 0),  # the plots: not the run's outcome
    (7, "plots/*.png", 0),  # the first figure the worker draws (which: its two processes race)
])
def test_a_disk_without_room_for_the_next_file_names_it(tmp_path, tmpfs, undisturbed, inodes, what, rc):
    got, lines, left = _in_tmpfs(tmp_path, f"size=4m,nr_inodes={inodes}", "run", DIRECT, "--quiet")
    _one_line_each(lines, 1)
    path = tmp_path / "mnt" / "r" / what
    kind = "plots not written: " if rc == 0 else "error: cannot write "
    if what.endswith("*.png"):
        path = next((path.with_name(f"{n}.png") for n in PLOT_NAMES if f"/{n}.png:" in lines[0]), path)
    assert lines == [f"epivs-mj: {kind}{path}: No space left on device"]
    assert got == rc
    metrics = _check_left(left, undisturbed)
    if inodes >= 5:  # the run itself went undisturbed
        assert (left / "log.csv").read_bytes() == (undisturbed / "log.csv").read_bytes()
    assert (metrics is None) == (inodes <= 5)
    if metrics is not None:
        assert metrics["converged"] and metrics["stop_reason"] == "converged"


def test_a_disk_that_fills_during_the_plots_keeps_the_exit_code(tmp_path, tmpfs, undisturbed):
    rc, lines, left = _in_tmpfs(tmp_path, "size=600k", "run", DIRECT, "--quiet")
    _one_line_each(lines, 1)
    assert rc == 0
    assert lines[0].startswith(f"epivs-mj: plots not written: {tmp_path / 'mnt' / 'r' / 'plots'}/")
    assert lines[0].endswith(".png: No space left on device")
    assert _check_left(left, undisturbed)["converged"]
    assert (left / "log.csv").read_bytes() == (undisturbed / "log.csv").read_bytes()
    drawn = sorted((left / "plots").iterdir())
    assert 0 < len(drawn) < len(PLOT_NAMES)
    for p in drawn:  # the figures left are whole: none torn
        assert p.read_bytes() == (undisturbed / "plots" / p.name).read_bytes(), p.name


def test_a_video_that_fills_the_disk_is_named_and_the_run_converges(tmp_path, tmpfs):
    """300 kB: the video meets its 1 MiB reserve (at its first frame), never the log's last bytes."""
    rc, lines, left = _in_tmpfs(tmp_path, "size=300k", "run", DIRECT, "--quiet", "--video", *VIDEO_SET)
    _one_line_each(lines)
    assert rc == 0
    assert lines[0] == f"epivs-mj: video not written: {tmp_path / 'mnt' / 'r' / 'video.mp4'}: " \
                       "No space left on device"
    assert not (left / "video.mp4").exists() and not (left / "video.part.mp4").exists()
    assert json.loads((left / "metrics.json").read_text())["converged"]


def test_a_read_only_out_folder_is_one_line(tmp_path, tmpfs):
    rc, lines, left = _in_tmpfs(tmp_path, "ro,size=64k", "run", DIRECT, "--quiet")
    assert rc == 2
    assert lines == [f"epivs-mj: error: {tmp_path / 'mnt' / 'r'}: output folder cannot be written "
                     "(Read-only file system)"]
    assert not left.exists()


# -- EIO, and a read-only filesystem met mid-run ---------------------------------------------------

@pytest.mark.parametrize("errno, reason", [("EIO", "Input/output error"),
                                           ("EROFS", "Read-only file system")])
def test_a_log_that_fails_mid_run_keeps_whole_rows(tmp_path, undisturbed, errno, reason):
    rc, lines, out = _wrapped(tmp_path, "log.csv", 100_000, errno, "run", DIRECT, "--quiet")
    assert lines == [f"epivs-mj: error: cannot write {out / 'log.csv'}: {reason}"]
    assert rc == 1
    metrics = _check_left(out, undisturbed)
    assert metrics["stop_reason"] == "write_failed"
    assert metrics["message"] == f"cannot write {out / 'log.csv'}: {reason}"
    assert 0 < len((out / "log.csv").read_text()) <= 100_000
    assert not (out / "plots").exists()


def test_metrics_that_cannot_be_written_leave_none(tmp_path, undisturbed):
    rc, lines, out = _wrapped(tmp_path, "metrics.json", 300, "EIO", "run", DIRECT, "--quiet")
    assert lines == [f"epivs-mj: error: cannot write {out / 'metrics.json'}: Input/output error"]
    assert rc == 1
    assert _check_left(out, undisturbed) is None
    assert (out / "log.csv").read_bytes() == (undisturbed / "log.csv").read_bytes()


def test_the_last_rows_failing_after_convergence_say_how_the_run_ended(tmp_path, undisturbed):
    size = len((undisturbed / "log.csv").read_bytes())
    rc, lines, out = _wrapped(tmp_path, "log.csv", size - 10, "EIO", "run", DIRECT, "--quiet")
    assert rc == 1 and len(lines) == 1
    metrics = _check_left(out, undisturbed)
    assert metrics["stop_reason"] == "write_failed"
    assert metrics["message"].endswith("Input/output error (after the run ended: converged)")


# -- a folder that vanishes ------------------------------------------------------------------------

def test_a_folder_removed_mid_run_ends_it_with_one_line_per_file(tmp_path, monkeypatch, capsys):
    out = tmp_path / "r"
    calls = []

    def stop_and_remove(self) -> bool:  # the run's per-period poll: remove its folder at the 300th
        calls.append(1)
        if len(calls) == 300:
            shutil.rmtree(out)
        return False

    monkeypatch.setattr(command._Signals, "__call__", stop_and_remove)
    rc = command.main(["run", DIRECT, "--out", str(out), "--quiet"])
    lines = capsys.readouterr().err.splitlines()
    _one_line_each(lines)
    assert rc == 1
    assert lines[0].startswith(f"epivs-mj: error: cannot write {out}/") and \
        lines[0].endswith(".csv: No such file or directory")
    assert lines[-1] == f"epivs-mj: error: cannot write {out / 'metrics.json'}: No such file or directory"
    assert not out.exists()  # not made again (by the plots, say)
    assert len(calls) < 400  # stopped at the next whole write, not run to the end


def test_a_folder_removed_before_the_plots_keeps_the_exit_code(tmp_path, monkeypatch, capsys):
    out = tmp_path / "r"
    real = plot_worker.plots_of

    def remove_then_plot(run_dir, formats, worker):
        shutil.rmtree(run_dir)
        return real(run_dir, formats, worker)

    monkeypatch.setattr(plot_worker, "plots_of", remove_then_plot)
    rc = command.main(["run", DIRECT, "--out", str(out), "--quiet"])
    assert capsys.readouterr().err.splitlines() == [
        f"epivs-mj: plots not written: {out / 'plots'}: No such file or directory"]
    assert rc == 0 and not out.exists()


def test_plot_command_names_what_it_cannot_write(tmp_path, undisturbed, cli):
    run = tmp_path / "r"
    shutil.copytree(undisturbed, run, ignore=shutil.ignore_patterns("plots"))
    (run / "plots").write_text("a file where the folder goes")
    r = cli("plot", str(run))
    assert r.returncode == 1
    assert r.stderr.splitlines() == [f"epivs-mj: error: cannot write {run / 'plots'}: File exists"]


# -- a route's keys --------------------------------------------------------------------------------

CORRIDOR = str(SCENARIOS / "route" / "corridor.toml")


def test_a_route_run_whose_keys_cannot_be_written_stops_write_failed(tmp_path, tmpfs):
    rc, lines, left = _in_tmpfs(tmp_path, "size=4m,nr_inodes=6", "run", CORRIDOR, "--quiet")
    r = tmp_path / "mnt" / "r"
    assert lines == [f"epivs-mj: error: cannot write {r / 'keys' / 'keys.json'}: No space left on device",
                     f"epivs-mj: error: cannot write {r / 'metrics.json'}: No space left on device"]
    assert rc == 1
    assert (left / "log.csv").read_text().count("\n") == 1  # its header: the run never started


def test_teach_into_a_full_disk_names_the_key_image(tmp_path, tmpfs):
    rc, lines, left = _in_tmpfs(tmp_path, "size=300k", "teach", CORRIDOR)
    assert rc == 1
    assert len(lines) == 1
    assert lines[0].startswith(f"epivs-mj: error: cannot write {tmp_path / 'mnt' / 'r'}/key_")
    assert lines[0].endswith(".png: No space left on device")
    assert not [p for p in left.iterdir() if p.name.endswith(".tmp")]
    for p in left.iterdir():  # the key images written are whole
        assert p.read_bytes().endswith(b"IEND\xaeB`\x82"), p.name


# -- a rendered run (its render worker, its plot worker) ------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("size, rc", [("40k", 1), ("300k", 0)])  # the log fills it / the plots do
def test_a_rendered_run_into_a_full_disk(tmp_path, tmpfs, render_backend, size, rc):
    base = tmp_path / "base"
    p = subprocess.run([sys.executable, "-m", "epivs_mj", "run", "lab_direct", "--out", str(base),
                        "--quiet", "--no-plots"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    got, lines, left = _in_tmpfs(tmp_path, f"size={size}", "run", "lab_direct", "--quiet")
    _one_line_each(lines)
    assert got == rc
    assert all(ln.endswith("No space left on device") for ln in lines)
    metrics = _check_left(left, base)
    if rc == 0:
        assert metrics["converged"] and lines[0].startswith("epivs-mj: plots not written: ")
        assert (left / "log.csv").read_bytes() == (base / "log.csv").read_bytes()
