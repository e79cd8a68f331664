"""Run records on disk: the files a run leaves get the usual permissions, and atomic writes."""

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
