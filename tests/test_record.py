"""Run records on disk: the files a run leaves get the usual permissions, atomic writes, and
writes that fail (whole rows kept, one error named once)."""

import errno
import json
import os
import stat

import pytest

from epivs_mj.config import shipped
from epivs_mj.config.scenario import load
from epivs_mj.outputs import record
from epivs_mj.run.loop import run

RUN_FILES = ("metrics.json", "scenario.toml", "log.csv", "timing.csv")


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_run_files_get_the_mode_the_umask_gives(tmp_path, umask, mode):
    scn = load(shipped.resolve("paper/fig5_case1_direct"), ["duration_s=0.5"])
    old = os.umask(umask)
    try:
        run(scn, tmp_path / "r")
        record.write_json(tmp_path / "r" / "extra.json", {"a": 1})
    finally:
        os.umask(old)
    for name in (*RUN_FILES, "extra.json"):
        assert _mode(tmp_path / "r" / name) == mode, name


def test_write_atomic_replaces_whole_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "f.txt"
    record.write_atomic(target, "one\n")
    record.write_atomic(target, "two\n")
    assert target.read_text() == "two\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]


def _failing_write(monkeypatch, path, room: int, code: int = errno.ENOSPC) -> None:
    """``os.write`` to ``path`` takes ``room`` bytes in all, then fails with ``code`` (a full disk)."""
    real, left = os.write, [room]

    def write(fd, data):
        if os.path.realpath(f"/proc/self/fd/{fd}") != str(path):
            return real(fd, data)
        if left[0] <= 0:
            raise OSError(code, os.strerror(code))
        n = real(fd, bytes(data[:left[0]]))
        left[0] -= n
        return n

    if not os.path.isdir("/proc/self/fd"):
        pytest.skip("needs /proc/self/fd to tell the file a write goes to")
    monkeypatch.setattr(os, "write", write)


def _rows(writer: record.LogWriter, n: int) -> list[str]:
    want = []
    for i in range(n):
        writer.write({"t": i * 0.02, "x": 1.0 / (i + 1), "mode": "bounded"})
        want.append(f"{i * 0.02!r},{1.0 / (i + 1)!r},bounded\n")
    return want


@pytest.mark.parametrize("room", [0, 5, 700, 1234, 5000])
def test_a_log_that_fails_keeps_whole_rows_and_says_so_once(tmp_path, monkeypatch, room):
    path = tmp_path / "log.csv"
    _failing_write(monkeypatch, path, room)
    w = record.LogWriter(path, ("t", "x", "mode"), flush_every=10)
    with pytest.raises(record.WriteError) as err:
        _rows(w, 200)
    assert str(err.value) == f"cannot write {path}: No space left on device"
    assert err.value.errno == errno.ENOSPC and w.failed is err.value
    _rows(w, 20)  # a failed writer writes nothing more, and raises nothing more
    w.close()
    w.close()
    lines = ["t,x,mode\n", *_rows(record.LogWriter(tmp_path / "ok.csv", ("t", "x", "mode")), 200)]
    kept = ""
    while lines and len(kept + lines[0]) <= room:  # every whole row that fitted, and no more
        kept += lines.pop(0)
    assert lines  # the disk did fill
    assert path.read_text() == kept


def test_a_log_whose_last_rows_fail_at_close_raises_there(tmp_path, monkeypatch):
    path = tmp_path / "log.csv"
    _failing_write(monkeypatch, path, 100, errno.EIO)
    w = record.LogWriter(path, ("t", "x", "mode"), flush_every=1000)
    _rows(w, 30)  # buffered: nothing written yet
    with pytest.raises(record.WriteError, match="Input/output error"):
        w.close()
    w.close()
    assert path.read_text().endswith("\n") and path.stat().st_size <= 100


def test_a_log_removed_while_written_fails_at_the_next_write(tmp_path):
    path = tmp_path / "log.csv"
    w = record.LogWriter(path, ("t", "x", "mode"), flush_every=10)
    _rows(w, 10)
    path.unlink()  # its folder emptied by someone: the rows would go nowhere
    with pytest.raises(record.WriteError) as err:
        _rows(w, 10)
    assert str(err.value) == f"cannot write {path}: No such file or directory"


def test_write_atomic_that_fails_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "metrics.json"
    record.write_json(target, {"old": 1})
    real = os.write

    def write(fd, data):
        real(fd, bytes(data[:3]))  # a torn temporary, then the error
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(os, "write", write)
    with pytest.raises(record.WriteError) as err:
        record.write_json(target, {"new": 2})
    monkeypatch.undo()
    assert str(err.value) == f"cannot write {target}: Input/output error"
    assert json.loads(target.read_text()) == {"old": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]


def test_write_atomic_into_a_vanished_folder_names_the_file(tmp_path):
    target = tmp_path / "gone" / "metrics.json"
    with pytest.raises(record.WriteError) as err:
        record.write_atomic(target, "x")
    assert str(err.value) == f"cannot write {target}: No such file or directory"
    assert isinstance(err.value, OSError)  # callers that catch OSError still do
