"""The law interface (epivs_mj.laws): the paper's law behind it unchanged, the baselines' signs
against finite differences, the measured pose and scale error, and the per-run metrics."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS

from epivs_mj import cli, laws
from epivs_mj.config.scenario import LAWS, gains_of, load
from epivs_mj.geometry import TARGET, Camera, Pose, epipole
from epivs_mj.laws import becerra2011, mariottini2007, pbvs
from epivs_mj.laws.smc import EpipolarSMC, Measured
from epivs_mj.run.loop import run
from epivs_mj.run.stats import Stats as _Stats
from epivs_mj.sensing.exact import ExactSensing
from epivs_mj.sensing.points import paper_points
from epivs_mj.sensing.reading import Problem, Reading
from epivs_mj.vision.measures import pnp_pose, scale_error
from epivs_mj.world.patterns import pattern_corners
from epivs_mj.world.plant import KinematicPlant

ALPHA = 600.0
FIG5 = sorted((SCENARIOS / "paper").glob("fig5_*.toml"))
CASE1 = SCENARIOS / "paper" / "fig5_case1_direct.toml"


def _step(p: Pose, v: float, w: float, h: float) -> Pose:
    """Euler step of the unicycle (2) (finite differences only)."""
    return Pose(p.x - math.sin(p.phi) * v * h, p.z + math.cos(p.phi) * v * h, p.phi + w * h)


def _rates(p: Pose, v: float, w: float, h: float = 1e-6) -> tuple[float, float]:
    """Central differences of (e23, e32) under (v, w) at ``p`` (eqs. 3-4, ``geometry.epipole``)."""
    fwd, back = _step(p, v, w, h), _step(p, -v, -w, h)
    return tuple((epipole(a, b, ALPHA) - epipole(c, d, ALPHA)) / (2 * h)
                 for (a, b), (c, d) in (((fwd, TARGET), (back, TARGET)),
                                        ((TARGET, fwd), (TARGET, back))))


# --- the interface -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", LAWS)
def test_make_law_builds_each_law_from_its_scenario_key(name):
    scn = load(CASE1, [f"controller.law='{name}'"])
    law = laws.make_law(scn)
    assert law.needs == laws.needs_of(scn)
    sensing = ExactSensing(scn.camera.camera, points=paper_points())
    sensing.needs = law.needs
    e13, e31 = sensing.start(scn.start.pose)
    law.reset(e13, e31, sensing.measure(scn.start.pose))
    cmd = law(0.0, sensing.measure(scn.start.pose))
    assert math.isfinite(cmd.v) and math.isfinite(cmd.w) and not cmd.stop


def test_unknown_law_is_a_one_line_scenario_error(cli):
    r = cli("check", str(CASE1), "--set", "controller.law=mariotini")
    assert r.returncode == 2 and "controller.law" in r.stderr and "mariottini2007" in r.stderr


def _pure_smc_run(scn) -> list[tuple[float, ...]]:
    """The ideal loop (exact sensing, kinematic plant, no latency) written out around a bare
    EpipolarSMC, as loop.py drove it before the law interface: (t, x, z, phi, v, w) per period."""
    dt = scn.sim.timestep_s
    period = round(1.0 / (scn.camera.rate_hz * dt))
    plant = KinematicPlant(dt)
    start = scn.start.pose
    plant.reset(start)
    sensing = ExactSensing(scn.camera.camera, scn.camera.noise_px, np.random.default_rng(scn.seed))
    smc = EpipolarSMC(gains_of(scn))
    e13, e31 = sensing.start(start)
    r = sensing.measure(start)
    smc.reset(e13, e31, r.e23, r.e32)
    rows, k = [], 0
    while True:
        if k > 0:
            r = sensing.measure(plant.pose())
        cmd = smc(k * dt, Measured(r.e23, r.e32, r.e12, r.e21, r.e22ar, r.no_parallax23))
        if cmd.store_aligned:
            sensing.store_aligned()
        p = plant.pose()
        rows.append((k * dt, p.x, p.z, p.phi, cmd.v, cmd.w))
        if cmd.stop or k >= round(scn.duration_s / dt):
            return rows
        plant.set_command(cmd.v, cmd.w)
        plant.step(period)
        k += period


@pytest.mark.parametrize("path", FIG5, ids=lambda p: p.stem)
def test_becerra2011_runs_the_fig5_starts_exactly_as_a_bare_epipolar_smc(path, tmp_path):
    scn = load(path)
    assert scn.controller.law == "becerra2011"  # the default
    m = run(scn, tmp_path)
    assert m["converged"] and m["law"] == "becerra2011"
    with open(tmp_path / "log.csv") as f:
        log = [r for r in csv.DictReader(f) if r["mode"] != "final"]
    want = _pure_smc_run(scn)
    got = [tuple(float(r[c]) for c in ("t", "x", "z", "phi", "v", "w")) for r in log]
    assert got == want  # bit for bit: log.csv writes repr-exact floats


def test_becerra2011_adapter_maps_the_reading_as_the_loop_did():
    r = Reading(e23=1.0, e32=2.0, e12=3.0, e21=4.0, e22ar=5.0, e2ar2=6.0, no_parallax23=True)
    assert becerra2011.measured(r) == Measured(1.0, 2.0, 3.0, 4.0, 5.0, True)


def test_becerra2008_is_the_papers_step_1_and_stops_aligned_without_a_depth_step(tmp_path):
    m11 = run(load(CASE1), tmp_path / "b11")
    m08 = run(load(CASE1, ["controller.law='becerra2008'"]), tmp_path / "b08")
    rows = {}
    for name in ("b11", "b08"):
        with open(tmp_path / name / "log.csv") as f:
            rows[name] = [r for r in csv.DictReader(f) if float(r["t"]) < 16.0 and r["mode"] != "final"]
    cols = ("x", "z", "phi", "v", "w", "mode", "e23_ref", "e32_ref")
    assert [[r[c] for c in cols] for r in rows["b08"]] == [[r[c] for c in cols] for r in rows["b11"]]
    assert m08["converged"] and m08["t_step2_s"] is None
    p = m08["final_pose"]
    assert abs(p["x_m"]) < 0.01 and abs(p["phi_deg"]) < 1.0  # aligned ...
    assert m08["final_error"]["position_m"] > 0.1  # ... with its depth left: the result to show
    assert m11["final_error"]["position_m"] < 0.01


# --- signs against finite differences of eqs. (3)-(5) -------------------------------------------

POSES = [Pose(3.0, -8.0, math.radians(-35.0)), Pose(-2.0, -6.0, math.radians(25.0)),
         Pose(1.0, -12.0, math.radians(-10.0)), Pose(-4.0, -10.0, math.radians(30.0))]


@pytest.mark.parametrize("p", POSES)
def test_mariottini_step2_command_gives_the_asked_epipole_rates(p):
    d23 = p.z / math.cos(math.atan(p.x / p.z))  # signed, eq. (6): negative behind the target
    e23, e32 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    for u in ((-3.0, 2.0), (1.5, -0.5), (-0.4 * e23, -0.4 * e32)):
        v, w = mariottini2007.inverse_jacobian_command(e23, e32, *u, ALPHA, d23)
        assert _rates(p, v, w) == pytest.approx(u, rel=1e-5, abs=1e-6)


def test_mariottini_same_sign_epipoles_back_the_robot_away():
    p = POSES[0]
    e23, e32 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    assert e23 * e32 > 0.0
    v, _ = mariottini2007.inverse_jacobian_command(e23, e32, -0.5 * e23, -0.5 * e32, ALPHA, -10.0)
    assert v < 0.0  # as the 2011 paper describes ref. [7]: away from the target, then back


def test_mariottini_rotation_step_turns_towards_rho_e32():
    scn = load(CASE1, ["controller.law='mariottini2007'"])
    law = mariottini2007.make(scn)
    p = scn.start.pose
    r = Reading(e23=epipole(p, TARGET, ALPHA), e32=epipole(TARGET, p, ALPHA))
    law.reset(0.0, 0.0, r)
    cmd = law(0.0, r)
    goal = math.atan(scn.controller.mariottini2007.rho * r.e32 / ALPHA)
    err = math.atan(r.e23 / ALPHA) - goal
    assert cmd.mode == "rotate" and cmd.v == 0.0
    turned = _step(p, 0.0, cmd.w, 1e-3)
    assert abs(math.atan(epipole(turned, TARGET, ALPHA) / ALPHA) - goal) < abs(err)


def test_scale_error_is_about_z_over_depth_once_aligned():
    cam, pts = Camera(), paper_points()
    u3, v3 = cam.project(TARGET, pts)
    for z in (-2.0, -0.3, 0.2):
        u2, v2 = cam.project(Pose(0.0, z, 0.0), pts)
        both = v2 & v3
        s = scale_error(u2[both], u3[both])
        assert math.copysign(1.0, s) == math.copysign(1.0, z)
        depth = pts[both, 2]
        assert min(z / (depth - z)) <= s <= max(z / (depth - z))
    assert scale_error(u3[v3], u3[v3]) == 0.0


@pytest.mark.parametrize("p", POSES)
def test_aicardi_polar_rates_match_finite_differences_and_v_decreases(p):
    q = pbvs.polar(p)
    v, w = pbvs.regulator(q, gamma=3.0, k=6.0, h=1.0)
    h = 1e-6
    a, b = pbvs.polar(_step(p, v, w, h)), pbvs.polar(_step(p, -v, -w, h))
    rates = [(x1 - x0) / (2 * h) for x1, x0 in zip(a, b, strict=True)]
    want = (-v * math.cos(q.alpha), -w + v * math.sin(q.alpha) / q.e, v * math.sin(q.alpha) / q.e)
    assert rates == pytest.approx(want, rel=1e-5, abs=1e-6)
    dV = q.e * rates[0] + q.alpha * rates[1] + 1.0 * q.theta * rates[2]
    assert dV == pytest.approx(-3.0 * math.cos(q.alpha) ** 2 * q.e ** 2 - 6.0 * q.alpha ** 2, rel=1e-5)
    assert dV < 0.0


def test_pbvs_heads_to_the_target_from_behind():
    v, w = pbvs.regulator(pbvs.polar(Pose(0.0, -5.0, 0.0)), 1.0, 2.0, 1.0)
    assert v > 0.0 and w == pytest.approx(0.0)


@pytest.mark.parametrize("points", ["paper", "patterns"])
@pytest.mark.parametrize("p", POSES[:2] + [Pose(0.8, -2.5, math.radians(10.0))])
def test_pnp_recovers_the_planar_pose(points, p):
    cam = Camera()
    world = paper_points() if points == "paper" else pattern_corners()
    uv, vis = cam.project(p, world)
    if vis.sum() < 20:
        pytest.skip("too few points in view")
    got = pnp_pose(world[vis], uv[vis], cam.alpha)
    assert got is not None
    assert got.x == pytest.approx(p.x, abs=1e-6) and got.z == pytest.approx(p.z, abs=1e-6)
    assert got.phi == pytest.approx(p.phi, abs=1e-8)
    assert pnp_pose(world[vis][:4], uv[vis][:4], cam.alpha) is None


def test_points_sensing_measures_the_pose_only_when_asked():
    from epivs_mj.sensing.points import PointsSensing

    s = PointsSensing(Camera(), paper_points(), noise_px=0.0)
    start = Pose(2.0, -7.0, math.radians(30.0))
    s.start(start)
    assert math.isnan(s.measure(start).pose_x)
    s.needs = laws.Needs(pose=True, scale=True, alpha_e=600.0)
    r = s.measure(start)
    assert (r.pose_x, r.pose_z, r.pose_phi) == pytest.approx(tuple(start), abs=1e-6)
    assert r.scale23 < 0.0


@pytest.mark.parametrize("name", ["mariottini2007", "pbvs"])
def test_baselines_reach_the_target_from_fig5_case1_in_the_ideal_mode(name, tmp_path):
    m = run(load(CASE1, [f"controller.law='{name}'", "duration_s=80"]), tmp_path)
    assert m["converged"] and m["law"] == name
    assert m["final_error"]["position_m"] < 0.01 and m["final_error"]["heading_deg"] < 0.5
    if name == "mariottini2007":
        assert m["reverse_m"] > 5.0  # it backs away, then comes back
    else:
        assert m["reverse_m"] == 0.0 and m["path_ratio"] < 1.05


# --- metrics -------------------------------------------------------------------------------------


def test_travel_counts_forward_and_backward_chords():
    s = _Stats()
    s.travel(Pose(0.0, -5.0, 0.0))
    s.travel(Pose(0.0, -4.0, 0.0))  # 1 m forward (heading +z)
    s.travel(Pose(0.0, -4.5, 0.0))  # 0.5 m backward
    s.travel(Pose(0.0, -4.5, 1.0))  # a turn on the spot: no distance
    assert s.path == pytest.approx(1.5) and s.reverse == pytest.approx(0.5)
    r = Reading(n23=40)
    for n in (40, 12, 30):
        s.matched(r._replace(n23=n))
    s.matched(Reading(problem="frame dropped", kind=Problem.DROPPED))
    assert s.min_matches == 12


def test_metrics_json_has_the_comparison_figures(tmp_path):
    m = run(load(CASE1), tmp_path / "exact")
    d0 = math.hypot(3.0, -8.0)
    assert m["path_length_m"] >= 0.99 * d0 and m["path_ratio"] == pytest.approx(m["path_length_m"] / d0)
    assert 0.0 <= m["reverse_m"] < m["path_length_m"] and m["min_target_matches"] is None
    m = run(load(CASE1, ["sensing='points'", "duration_s=2"]), tmp_path / "points")
    assert isinstance(m["min_target_matches"], int) and m["min_target_matches"] >= 8
    assert json.loads((tmp_path / "points" / "metrics.json").read_text())["law"] == "becerra2011"


def test_results_csv_has_the_comparison_columns(tmp_path):
    sw = tmp_path / "sw.toml"
    sw.write_text(f'base = "{CASE1}"\nname = "laws"\n[grid]\ncontroller.law = ["becerra2011", "pbvs"]\n'
                  "[sets]\nduration_s = 3.0\n")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(sw), "--out", str(out), "--workers", "1", "--quiet"]) in (0, 1)
    with open(out / "results.csv") as f:
        rd = csv.DictReader(f)
        cols, rows = list(rd.fieldnames or []), list(rd)
    for c in ("law", "path_length_m", "path_ratio", "reverse_m", "min_target_matches", "max_abs_v",
              "max_abs_w"):
        assert c in cols
    assert cols[-2:] == ["goal_reached", "message"]
    assert [r["law"] for r in rows] == ["becerra2011", "pbvs"]
    assert all(float(r["path_length_m"]) > 0.0 and r["min_target_matches"] == "" for r in rows)
    assert float(rows[1]["max_abs_v"]) == pytest.approx(1.2)


def test_docs_list_the_law_keys():
    doc = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text()
    for key in ("controller.law", "controller.becerra2008.stop_px", "controller.mariottini2007.rho",
                "controller.pbvs.gamma"):
        assert f"`{key}`" in doc


def test_every_law_says_how_it_stops_and_the_loop_names_none():
    """A law gives its stop message and whether it backs away; the loop's module names no law."""
    from conftest import ROOT

    for name in LAWS:
        law = laws.make_law(load(SCENARIOS / "paper" / "fig5_case1_direct.toml",
                                 [f"controller.law='{name}'"]))
        assert isinstance(law, laws.Law) and law.stop_message and not law.reached
        assert law.retreats == (name == "mariottini2007")
    assert laws.make_law(load(SCENARIOS / "paper" / "fig5_case1_direct.toml")).stop_message == \
        "|e12 - e13| below controller.stop_px"
    loop_src = (ROOT / "epivs_mj" / "run" / "loop.py").read_text()
    assert [n for n in LAWS if n in loop_src] == []


def test_a_halt_and_a_stop_stand_still():
    from epivs_mj.laws.command import Command

    h = Command.halt(2, "turn")
    assert (h.v, h.w, h.v_raw, h.w_raw, h.step, h.mode, h.stop) == (0.0, 0.0, 0.0, 0.0, 2, "turn", False)
    s = Command.stopped(3, math.nan, math.nan)
    assert s.stop and s.mode == "stop" and s.step == 3 and math.isnan(s.e23_ref) and s.v == s.w == 0.0
