"""``epivs-mj bench --json``: one parseable JSON object with the expected keys."""

from __future__ import annotations

import json
import os
import sys

import pytest

from epivs_mj import cli
from epivs_mj.studies.bench import process_cpu_s


def _main(argv: list[str]) -> int:
    return cli.main(argv)


def test_bench_json_has_the_expected_keys(capsys):
    assert _main(["bench", "--json", "--repeats", "1"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) >= {"machine", "repeats", "exact", "points", "mujoco", "rendered", "targets"}
    assert set(res["machine"]) >= {"platform", "cpu_count", "python", "versions", "gl_backend"}
    for mode in ("exact", "points"):
        assert res[mode]["steps"] > 100 and res[mode]["steps_per_s"] > 0
    assert res["mujoco"]["physics_period_ms"] > 0
    assert "available" in res["rendered"]
    if res["rendered"]["available"]:
        assert set(res["rendered"]["stages_ms"]) == {"physics", "render", "tracking", "estimation",
                                                     "control", "recording"}
        assert res["rendered"]["pipelined"] and not res["rendered_in_process"]["pipelined"]
        assert res["rendered"]["ratio_to_frame"] > 0 and res["rendered"]["bare_frame_ms"] > 0
        # each process's CPU per period, the render worker's too when frames are rendered ahead
        pipe, alone = res["rendered"], res["rendered_in_process"]
        if sys.platform == "linux":
            assert set(pipe["cpu_ms"]) == {"main", "render worker"}
            assert pipe["cpu_ms"]["render worker"] > 0
        assert set(alone["cpu_ms"]) == {"main"} and alone["cpu_ms"]["main"] > 0
        for r in (pipe, alone):
            assert r["cpu_floor_ms"] == pytest.approx(sum(r["cpu_ms"].values()) / os.cpu_count())
    assert res["targets"]["exact_steps_per_s"]["target"] == 20_000


def test_bench_rejects_zero_repeats(capsys):
    assert _main(["bench", "--repeats", "0"]) == 2
    assert capsys.readouterr().err.startswith("epivs-mj: error: --repeats")


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
def test_process_cpu_reads_proc_and_is_none_for_no_process():
    spent = process_cpu_s(os.getpid())
    sum(i * i for i in range(200_000))  # some CPU
    assert spent is not None and process_cpu_s(os.getpid()) >= spent > 0
    assert process_cpu_s(2**22 + 12345) is None  # above the kernel's largest pid
