"""``epivs_mj.studies.compare``: compare.md from known rows and logs, the claims' rules, the plots,
the hook."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from conftest import SCENARIOS

from epivs_mj import cli
from epivs_mj.studies import compare, sweep

LAWS = ("becerra2011", "becerra2008", "mariottini2007", "pbvs")
SINGULAR = (4.0, -8.0, math.degrees(math.atan2(4.0, 8.0)))  # Fig. 5 case 2
DIRECT = (3.0, -8.0, 30.0)                                  # Fig. 5 case 1


def _write_log(run: Path, xs: list[float], zs: list[float], phi: float = 0.0, v: float = 0.5,
               w: float = 0.1) -> None:
    """A log.csv of a path through (xs, zs) at a constant heading; the last row is the final state."""
    run.mkdir(parents=True, exist_ok=True)
    with open(run / "log.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["t", "x", "z", "phi", "v", "w", "mode"])
        for i, (x, z) in enumerate(zip(xs, zs, strict=True)):
            last = i == len(xs) - 1
            wr.writerow([0.1 * i, x, z, phi, "" if last else v, "" if last else w, "final" if last else "x"])


def _line(start: tuple[float, float, float], end_z: float, n: int = 11) -> tuple[list, list]:
    """Straight from the start to (0, end_z)."""
    x0, z0, _ = start
    return ([x0 + (0.0 - x0) * k / (n - 1) for k in range(n)],
            [z0 + (end_z - z0) * k / (n - 1) for k in range(n)])


def _synthetic(root: Path, noise: bool = False) -> list[dict]:
    """Rows and run dirs: every law from two starts, two seeds (and two noise levels).

    becerra2011 converges everywhere with 1, 2, 3, 4 cm (and 10 cm at noise 0.5 seed 1, not
    converged); becerra2008 stops aligned 40 cm short (depth error); mariottini2007 first backs 1 m
    then drives in; pbvs fails once.
    """
    rows = []
    levels = (0.0, 0.5) if noise else (None,)
    for law in LAWS:
        k = 0
        for level in levels:
            for start in (DIRECT, SINGULAR):
                for seed in (0, 1):
                    run_id = f"{len(rows):04d}"
                    end_z = -0.4 if law == "becerra2008" else 0.0
                    xs, zs = _line(start, end_z)
                    if law == "mariottini2007":  # 1 m backwards along its heading, then straight in
                        x0, z0, p = start
                        back = (x0 + math.sin(math.radians(p)), z0 - math.cos(math.radians(p)))
                        xs, zs = [x0, back[0]] + xs, [z0, back[1]] + zs
                    _write_log(root / "runs" / run_id, xs, zs, phi=math.radians(start[2]),
                               v=0.5 if law != "pbvs" else 2.0)
                    k += 1
                    pos = {"becerra2011": 0.01 * k, "becerra2008": 0.4, "mariottini2007": 0.005,
                           "pbvs": 0.02}[law]
                    conv = not (law == "pbvs" and k == 1)
                    if law == "becerra2011" and level == 0.5 and seed == 1:
                        pos, conv = 0.10, False
                    row = {"controller.law": law, "seed": seed, "start.x": start[0], "start.z": start[1],
                           "start.phi_deg": start[2], "converged": conv,
                           "stop_reason": "converged" if conv else "timeout", "position_m": pos,
                           "heading_deg": 0.1 * k, "sim_time_s": 10.0 + k, "wall_time_s": 0.1,
                           "run_dir": f"runs/{run_id}"}
                    if level is not None:
                        row["camera.noise_px"] = level
                    rows.append(row)
    return rows


def _table(md: str, heading: str) -> list[list[str]]:
    """The body rows of the markdown table under ``heading``."""
    lines = md.split(heading + "\n", 1)[1].lstrip("\n").splitlines()
    body = []
    for ln in lines[2:]:
        if not ln.startswith("|"):
            break
        body.append([c.strip() for c in ln.strip("|").split("|")])
    return body


def _claim(md: str, key: str) -> str:
    return md.split(f"### ({key})", 1)[1].split("\n### ", 1)[0]


def test_one_row_per_law_with_the_success_rate_and_medians_of_the_rows(tmp_path):
    rows = _synthetic(tmp_path)
    written = compare.write_report(rows, tmp_path, {"controller.law": list(LAWS)})
    md = (tmp_path / "compare.md").read_text()
    assert written[0] == tmp_path / "compare.md"
    body = _table(md, "## By law")
    assert [r[0] for r in body] == list(LAWS)
    by = {r[0]: r for r in body}
    assert by["becerra2011"][1:4] == ["4", "4/4 (100%)", "2.50"]        # median of 1, 2, 3, 4 cm
    assert by["becerra2011"][4] == "3.85"                                # p95 (linear) of 1..4 cm
    assert by["pbvs"][2] == "3/4 (75%)"
    assert by["becerra2008"][3] == "40.00"
    assert by["becerra2011"][7] == "1.000" and by["becerra2011"][8] == "0.000"  # straight in
    assert float(by["mariottini2007"][8]) == pytest.approx(1.0, abs=1e-3)      # backed 1 m
    assert by["pbvs"][9] == "2.000" and by["becerra2011"][10] == "0.100"       # max |v|, |w|
    assert by["becerra2011"][11] == "12.50"                                  # median of 11..14 s
    assert "## By condition" not in md


def test_claims_a_b_measured_c_d_not_measured_without_their_conditions(tmp_path):
    md = compare.markdown(compare.load_runs(_synthetic(tmp_path), tmp_path))
    a, b, c, d = (_claim(md, k) for k in "abcd")
    assert "**met**" in a and "depth |z| 40.00 cm" in a                 # 2.5 cm < 40 cm
    assert "**met**" in b and "1 start(s)" in b                         # only the singular start
    assert "path ratio 1.000" in b
    for text in (c, d):
        assert f"**{compare.NOT_MEASURED}**" in text


def test_claim_d_per_noise_level_is_not_met_when_one_level_fails(tmp_path):
    rows = _synthetic(tmp_path, noise=True)
    md = compare.markdown(compare.load_runs(rows, tmp_path, {"controller.law": [], "camera.noise_px": []}))
    d = _claim(md, "d")
    assert "camera.noise_px = 0.0: becerra2011: success 100%" in d
    assert "camera.noise_px = 0.5: becerra2011: success 50%" in d
    assert "**not met**" in d
    assert [r[:3] for r in _table(md, "### law x camera.noise_px")][:2] == [
        ["becerra2011", "0.0", "4"], ["becerra2011", "0.5", "4"]]


def test_without_the_laws_every_claim_is_not_measured(tmp_path):
    band = {law: str(float(i)) for i, law in enumerate(LAWS)}
    rows = [dict(r, **{"controller.escape_band": band[r.pop("controller.law")]})
            for r in _synthetic(tmp_path)]
    runs = compare.load_runs(rows, tmp_path, group="controller.escape_band")
    assert [c.verdict for c in compare.claims(runs)] == [compare.NOT_MEASURED] * 4
    md = compare.markdown(runs, label="controller.escape_band")
    assert md.count(compare.NOT_MEASURED) == 4
    assert [r[0] for r in _table(md, "## By controller.escape_band")] == ["0.0", "1.0", "2.0", "3.0"]


def test_path_figures_from_a_log(tmp_path):
    _write_log(tmp_path / "r", [0.0, 0.0, 0.0], [-2.0, -3.0, 0.0])  # back 1 m, then 3 m forward
    f = compare.path_figures(compare.read_path(tmp_path / "r" / "log.csv"), (0.0, -2.0))
    assert f["path_length_m"] == pytest.approx(4.0) and f["path_ratio"] == pytest.approx(2.0)
    assert f["reverse_m"] == pytest.approx(1.0) and f["depth_m"] == 0.0
    assert math.isnan(compare.path_figures({}, (0.0, -2.0))["path_ratio"])


def test_paths_plot_has_one_panel_per_start_with_every_law(tmp_path):
    rows = _synthetic(tmp_path)
    fig = compare.paths_figure(compare.load_runs(rows, tmp_path))
    assert len(fig.axes) == 2
    for ax in fig.axes:
        assert [ln.get_label() for ln in ax.lines if not ln.get_label().startswith("_")] == list(LAWS)
    compare.write_report(rows, tmp_path)
    assert (tmp_path / "plots" / "paths_by_law.png").stat().st_size > 0
    assert (tmp_path / "plots" / "box_by_law.png").stat().st_size > 0


def test_the_hook_fires_only_when_the_grid_varies_the_law(tmp_path):
    assert compare.varies({"controller.law": ["becerra2011", "pbvs"], "camera.noise_px": [0.0]})
    assert not compare.varies({"controller.law": ["becerra2011"]})
    assert not compare.varies({"camera.noise_px": [0.0, 0.5]})
    assert compare.maybe_report({"camera.noise_px": [0.0, 0.5]}, _synthetic(tmp_path), tmp_path) == []
    assert not (tmp_path / "compare.md").exists()


ESCAPE = f"""base = "{SCENARIOS / 'paper' / 'fig5_case1_direct.toml'}"
name = "escape"
[grid]
controller.escape_band = [0.0, 3.0]
[[starts]]
name = "fig5_case1"
x = 3.0
z = -8.0
phi_deg = 30.0
[[starts]]
name = "fig5_case2"
x = 4.0
z = -8.0
phi_deg = 26.565051177077994
"""


def test_a_real_sweep_grouped_by_a_grid_key_of_today(tmp_path, monkeypatch):
    """The hook through ``epivs-mj sweep`` with the group key set to ``controller.escape_band``."""
    (tmp_path / "sw.toml").write_text(ESCAPE)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(tmp_path / "sw.toml"), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert not (out / "compare.md").exists()   # the grid does not vary controller.law
    monkeypatch.setattr(compare, "GROUP_KEY", "controller.escape_band")
    assert cli.main(["sweep", str(tmp_path / "sw.toml"), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    md = (out / "compare.md").read_text()
    body = _table(md, "## By controller.escape_band")
    assert [r[0] for r in body] == ["0.0", "3.0"] and [r[1] for r in body] == ["2", "2"]
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    conv = sum(r["converged"] == "True" for r in rows if r["controller.escape_band"] == "3.0")
    assert body[1][2] == f"{conv}/2 ({conv * 50}%)"
    runs = compare.load_runs(rows, out, sweep.load_sweep(tmp_path / "sw.toml").grid, "controller.escape_band")
    assert all(r.figs["path_ratio"] >= 1.0 for r in runs)  # no path is shorter than the straight line
    fig = compare.paths_figure(runs)
    assert [ax.get_title().split(":")[0] for ax in fig.axes] == ["fig5_case1", "fig5_case2"]
    assert (out / "plots" / "paths_by_law.png").is_file() and (out / "plots" / "box_by_law.png").is_file()


STUDIES = SCENARIOS / "studies"


def _study(tmp_path: Path, name: str) -> sweep.Sweep:
    """A comparison study through the sweep schema; without ``controller.law`` in the scenario schema
    (before the law interface) the law line is left out and the rest must still load."""
    from epivs_mj.config.scenario import schema_rows

    path = STUDIES / name
    if "controller.law" in {row[0] for row in schema_rows()}:
        return sweep.load_sweep(path)
    text = path.read_text().replace('base = "../', f'base = "{STUDIES.parent}/')
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("controller.law"))
    (tmp_path / name).write_text(text)
    return sweep.load_sweep(tmp_path / name)


def test_compare_laws_has_the_fig5_starts_and_loads_against_the_sweep_schema(tmp_path):
    tomllib = sweep.tomllib
    sw = _study(tmp_path, "compare_laws.toml")
    laws = tomllib.loads((STUDIES / "compare_laws.toml").read_text())["grid"]["controller"]["law"]
    assert compare.varies({"controller.law": laws}) and sorted(laws) == sorted(LAWS)
    for case in ("case1_direct", "case2_singular", "case3_rotate", "case4_rotate"):
        st = tomllib.loads((SCENARIOS / "paper" / f"fig5_{case}.toml").read_text())["start"]
        s = next(s for s in sw.starts if s.name == f"fig5_{case}")
        assert (s.x, s.z, s.phi_deg) == (st["x"], st["z"], st["phi_deg"])
    assert len(sw.start_list()) == 28
    assert len(sweep.make_jobs(sw, tmp_path)) * (1 if "controller.law" in sw.grid else 4) == 896


def test_compare_laws_rendered_starts_lie_in_the_rendered_workspace(tmp_path):
    from epivs_mj.world.patterns import rendered_workspace

    sw = _study(tmp_path, "compare_laws_rendered.toml")
    starts = sw.start_list()
    assert len(starts) == 14
    for x, z, phi, _ in starts:
        assert rendered_workspace(x, z, phi - math.degrees(math.atan2(x, -z))), (x, z, phi)


def test_a_failed_run_counts_against_success_but_not_in_the_medians(tmp_path):
    rows = _synthetic(tmp_path)
    rows.append({"controller.law": "pbvs", "seed": 0, "start.x": 3.0, "start.z": -8.0, "start.phi_deg": 30.0,
                 "converged": False, "stop_reason": "error", "position_m": None, "heading_deg": None,
                 "sim_time_s": None, "run_dir": "runs/missing", "message": "boom"})
    body = {r[0]: r for r in _table(compare.markdown(compare.load_runs(rows, tmp_path)), "## By law")}
    assert [body["pbvs"][i] for i in (1, 2, 3, 7)] == ["5", "3/5 (60%)", "2.00", "1.000"]
