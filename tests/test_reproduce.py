"""``epivs-mj reproduce``: summary.md rows and columns, figures, exit codes, bad input."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from epivs_mj.config.scenario import ScenarioError
from epivs_mj.studies import reproduce

PNG = b"\x89PNG\r\n\x1a\n"
FAST = ["fig5_case2_singular", "fig7_focal_4mm"]  # one exact and one points run, < 1 s each


def _parser() -> argparse.ArgumentParser:
    """A parser with ``reproduce`` registered (the CLI's own, once it is wired there)."""
    p = argparse.ArgumentParser(prog="epivs-mj")
    sub = p.add_subparsers(dest="command", required=True)
    reproduce.add_parser(sub)
    return p


def _run(argv: list[str]) -> int:
    args = _parser().parse_args(["reproduce", *argv])
    assert args.func is reproduce.cmd_reproduce
    return args.func(args)


def _table(out: Path) -> tuple[list[str], list[list[str]]]:
    """summary.md's main table: header cells and the cells of each row."""
    lines = (out / "summary.md").read_text().splitlines()
    start = next(i for i, s in enumerate(lines) if s.startswith("| run |"))
    rows = []
    for s in lines[start + 2:]:
        if not s.startswith("|"):
            break
        rows.append([c.strip() for c in s.replace("\\|", "\x00").strip("|").split("|")])
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    return header, [[c.replace("\x00", "|") for c in r] for r in rows]


def _is_png(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG


def test_subset_writes_run_folders_figures_and_a_row_per_run(tmp_path, capsys):
    out = tmp_path / "rep"
    assert _run(["--out", str(out), *sum((["--only", n] for n in FAST), [])]) == 0
    header, rows = _table(out)
    assert header == list(reproduce.COLUMNS)
    assert [r[0] for r in rows] == [f"[{n}]({n}/)" for n in FAST]
    for r in rows:
        assert len(r) == len(header)
        assert r[4] == "yes" and r[-1].startswith("yes")
        assert float(r[5]) < 1.0 and float(r[6]) < 0.5 and float(r[7]) > 0.0
        assert "position < 1 cm" in r[3] and "Sec. 5.1" in r[2]
    assert rows[0][1] == "exact/kinematic" and rows[1][1] == "points/kinematic"
    for n in FAST:
        run = out / n
        m = json.loads((run / "metrics.json").read_text())
        assert m["name"] == n and m["converged"]
        assert (run / "log.csv").is_file() and _is_png(run / "plots" / "path.png")
    assert json.loads((out / "fig7_focal_4mm" / "metrics.json").read_text())["sensing"] == "points"
    assert _is_png(out / "fig5_paths.png") and _is_png(out / "fig7_focal.png")
    assert not (out / "fig8_noise.png").exists()  # its run did not run
    assert "MSE e23" in (out / "summary.md").read_text()
    text = capsys.readouterr().out
    assert "2 of 2 statements met" in text


def test_a_statement_not_met_gives_exit_1_and_says_why(tmp_path, monkeypatch):
    base = next(e for e in reproduce.ENTRIES if e.name == "fig5_case1_direct")
    short = dataclasses.replace(base, overrides=("duration_s=2.0",))  # stops on timeout
    monkeypatch.setattr(reproduce, "ENTRIES", (short,))
    out = tmp_path / "rep"
    assert _run(["--out", str(out), "--quiet"]) == 1
    _, rows = _table(out)
    assert len(rows) == 1
    assert rows[0][4] == "no (timeout)"
    assert rows[0][-1].startswith("**no**") and "stopped with timeout" in rows[0][-1]


def test_two_workers_give_the_same_rows(tmp_path):
    out = tmp_path / "rep"
    assert _run(["--out", str(out), "--only", "fig5_case2_singular", "--only", "real_experiment",
                 "--workers", "2", "--quiet"]) == 0
    _, rows = _table(out)
    assert [r[0].split("]")[0][1:] for r in rows] == ["fig5_case2_singular", "real_experiment"]
    assert all(r[-1].startswith("yes") for r in rows)
    assert _is_png(out / "real_experiment.png")


@pytest.mark.parametrize("argv, match", [
    (["--only", "fig9_nothing"], "--only fig9_nothing: unknown run"),
    (["--only", "fig5_case1_direkt"], "did you mean 'fig5_case1_direct'"),
    (["--workers", "0"], "--workers: must be >= 1"),
])
def test_bad_input_is_a_one_line_scenario_error(tmp_path, argv, match):
    with pytest.raises(ScenarioError, match=match) as exc:
        _run(["--out", str(tmp_path / "rep"), *argv])
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "rep" / "summary.md").exists()


def test_cli_exit_2_on_an_unknown_name_once_wired(tmp_path, capsys):
    from epivs_mj import cli

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    if "reproduce" not in sub.choices:
        pytest.skip("reproduce is not wired into epivs_mj.cli yet")
    assert cli.main(["reproduce", "--out", str(tmp_path / "rep"), "--only", "nope"]) == 2
    assert "unknown run" in capsys.readouterr().err


def test_selection_by_group_and_scenario_stem():
    names = [e.name for e in reproduce.select(["fig7_focal"])]
    assert names == [f"fig7_focal_{f:g}mm" for f in reproduce.FIG7_FOCALS_MM]
    assert [e.name for e in reproduce.select(["real", "fig5_case3_rotate"])] == [
        "fig5_case3_rotate", "real_experiment", "lab_direct"]
    assert len(reproduce.select(None)) == len(reproduce.ENTRIES) == 14
    assert len({e.name for e in reproduce.ENTRIES}) == 14


def test_every_entry_resolves_and_the_fig7_runs_keep_the_belief():
    for e in reproduce.ENTRIES:
        scn = reproduce.scenario_of(e)
        assert scn.name == e.name
        if e.group == "fig7":
            assert scn.controller.focal_mm == 6.0
            assert f"{scn.camera.focal_mm:g}mm" in e.name
    lab = reproduce.scenario_of(next(e for e in reproduce.ENTRIES if e.name == "lab_direct"))
    assert (lab.sensing, lab.plant) == ("rendered", "mujoco")


def test_judge_applies_the_thresholds():
    e = next(e for e in reproduce.ENTRIES if e.name == "real_experiment")
    scn = reproduce.scenario_of(e)
    log = {"t": np.zeros(1)}

    def m(pos, head, conv=True):
        return {"converged": conv, "stop_reason": "converged" if conv else "timeout",
                "final_error": {"position_m": pos, "heading_deg": head}}

    assert reproduce.judge(e, reproduce.RunData(scn, m(0.049, 0.9), log))[0]
    ok, why = reproduce.judge(e, reproduce.RunData(scn, m(0.051, 0.1), log))
    assert not ok and "position 5.10 cm >= 5 cm" in why[0]
    assert not reproduce.judge(e, reproduce.RunData(scn, m(0.01, 1.2), log))[0]
    assert not reproduce.judge(e, reproduce.RunData(scn, m(0.01, 0.1, conv=False), log))[0]
    assert "position < 5 cm" in reproduce.criterion(e) and "heading < 1 deg" in reproduce.criterion(e)
