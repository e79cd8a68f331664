"""Routes of key images (epivs_mj.route.teach): teach, keys.json, the repeat key by key, lost_key, errors."""

import json
import math

import numpy as np
import pytest
from conftest import ROOT

from epivs_mj import cli
from epivs_mj.config import scenario
from epivs_mj.config.keys import load
from epivs_mj.geometry import Pose
from epivs_mj.route.paths import distance_to_path
from epivs_mj.route.teach import Pursuit, teach
from epivs_mj.run import loop
from epivs_mj.vision.measures import zoom_shift
from epivs_mj.world import patterns
from epivs_mj.world.plant import KinematicPlant

LOOP = [list(p) for p in patterns.route_loop()]
CORRIDOR = [list(p) for p in patterns.route_corridor()]


def _scn(**kw) -> scenario.Scenario:
    d = {"scene": "route", "duration_s": 300.0, "route": {"waypoints": LOOP}}
    for key, value in kw.items():
        scenario.apply_override(d, f"{key}={json.dumps(value)}")
    scn = scenario.from_dict(d)
    scenario.check_runnable(scn)
    return scn


def test_distance_to_a_polyline():
    path = np.array([[0.0, 0.0], [0.0, 2.0], [1.0, 2.0]])
    d = distance_to_path(np.array([[0.5, 1.0], [0.0, 3.0], [2.0, 2.0], [0.2, 2.3]]), path)
    np.testing.assert_allclose(d, [0.5, 1.0, 1.0, 0.3], atol=1e-12)


def test_zoom_and_shift_of_scaled_and_turned_images():
    rng = np.random.default_rng(0)
    p3 = rng.uniform(-300.0, 300.0, (50, 2))
    zoom, shift = zoom_shift(1.1 * p3 + [7.0, -3.0], p3)
    assert zoom == pytest.approx(0.1) and shift == pytest.approx(7.0)
    # a turn of the camera by +2 deg moves the points right by about alpha * 2 deg
    a = 600.0
    turned = np.column_stack((a * np.tan(np.arctan(p3[:, 0] / a) + math.radians(2.0)), p3[:, 1]))
    zoom, shift = zoom_shift(turned, p3)
    assert abs(zoom) < 0.01 and shift == pytest.approx(a * math.radians(2.0), rel=0.1)


def test_pure_pursuit_drives_the_loop_on_the_unicycle():
    plant = KinematicPlant(0.01)
    plant.reset(Pose(1.4, 0.0, 0.0))
    drive = Pursuit(LOOP, 0.3)
    pts = []
    for _ in range(2000):
        v, w, done = drive(plant.pose())
        if done:
            break
        plant.set_command(v, w)
        plant.step(10)
        pts.append((plant.pose().x, plant.pose().z))
    assert done
    assert np.max(distance_to_path(np.array(pts), np.array(LOOP))) < 0.25


def test_teach_takes_keys_by_spacing_and_by_turn_and_the_last_at_the_end(tmp_path):
    scn = _scn()
    route = teach(scn, images=False, out=tmp_path)
    keys = route.keys
    pos = np.array([[k.pose.x, k.pose.z] for k in keys])
    gaps = np.linalg.norm(np.diff(np.vstack(([route.start.x, route.start.z], pos)), axis=0), axis=1)
    turns = [abs(math.degrees((b.pose.phi - a.pose.phi + math.pi) % (2 * math.pi) - math.pi))
             for a, b in zip(keys, keys[1:], strict=False)]
    assert np.all(gaps <= 1.1 * scn.route.key_spacing_m)
    assert max(turns) <= scn.route.key_turn_deg + 6.0  # checked once a period
    assert sum(t > 10.0 for t in turns) >= 16  # four 90 deg corners, in steps of 20 deg
    end = keys[-1].pose
    assert math.hypot(end.x - 1.4, end.z) < 0.05
    doc = json.loads((tmp_path / "keys.json").read_text())
    assert [k["index"] for k in doc["keys"]] == list(range(len(keys)))
    assert set(doc["keys"][0]) == {"index", "image", "x_m", "z_m", "phi_deg", "odometry_m"}
    back = load(tmp_path, images=False)
    np.testing.assert_allclose([k.pose[:2] for k in back.keys], [k.pose[:2] for k in keys])
    np.testing.assert_allclose([math.cos(k.pose.phi) for k in back.keys],
                               [math.cos(k.pose.phi) for k in keys], atol=1e-12)


def test_exact_epipoles_repeat_the_loop_to_the_millimetre(tmp_path):
    m = loop.run(_scn(sensing="exact", plant="kinematic"), tmp_path)
    r = m["route"]
    assert m["stop_reason"] == "converged", m["message"]
    assert r["keys_reached"] == r["keys_total"] >= 20
    assert m["final_error"]["position_m"] < 0.01 and m["final_error"]["heading_deg"] < 0.2
    assert r["max_deviation_m"] < 0.10
    assert 15.0 < r["length_m"] < 17.0
    header = (tmp_path / "log.csv").read_text().splitlines()[0].split(",")
    assert header[-1] == "key"


def test_noisy_points_on_the_mujoco_robot_repeat_the_corridor(tmp_path):
    """Projected points with 0.5 px of noise through the planar estimator, MuJoCo plant, 10 Hz,
    0.1 s latency, from a start 7 cm and 5 deg off the taught one."""
    scn = _scn(sensing="points", plant="mujoco", **{
        "camera.noise_px": 0.5, "camera.latency_s": 0.1, "route.waypoints": CORRIDOR,
        "route.start_offset_m": [0.07, -0.07], "route.start_offset_deg": 5.0})
    m = loop.run(scn, tmp_path)
    r = m["route"]
    assert m["stop_reason"] == "converged", m["message"]
    assert r["keys_reached"] == r["keys_total"]
    assert m["final_error"]["position_m"] < 0.05 and m["final_error"]["heading_deg"] < 2.0
    assert r["max_deviation_m"] < 0.25


def test_a_hidden_key_ends_the_rendered_run_with_lost_key_and_its_index(tmp_path):
    scn = _scn(sensing="rendered", plant="mujoco", **{
        "route.waypoints": CORRIDOR, "faults.hidden_key": 2, "camera.latency_s": 0.1})
    m = loop.run(scn, tmp_path)
    assert m["stop_reason"] == "lost_key"
    assert m["message"].startswith("key 2 ")
    assert m["route"]["keys_reached"] == 2
    assert (tmp_path / "log.csv").read_text().count("\n") > 10  # what it had recorded stays


def test_teach_command_writes_keys_and_a_run_repeats_them(tmp_path, capsys):
    src = tmp_path / "corridor.toml"
    src.write_text((ROOT / "scenarios" / "route" / "corridor.toml").read_text())
    assert cli.main(["teach", str(src), "--out", str(tmp_path / "keys")]) == 0
    doc = json.loads((tmp_path / "keys" / "keys.json").read_text())
    assert len(doc["keys"]) >= 6
    assert all((tmp_path / "keys" / k["image"]).is_file() for k in doc["keys"])
    # repeat the taught keys with exact epipoles at their recorded poses
    code = cli.main(["run", str(src), "--out", str(tmp_path / "run"), "--quiet", "--no-plots",
                     "--set", "route.waypoints=[]", "--set", f"route.keys_dir='{tmp_path / 'keys'}'",
                     "--set", "sensing='exact'", "--set", "plant='kinematic'"])
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert code == 0, m["message"]
    assert m["route"]["keys_reached"] == len(doc["keys"])


@pytest.mark.parametrize("change, message", [
    ({"route": {"waypoints": [[0, 0], [1]]}}, "route.waypoints: must be a list of [x, z] pairs"),
    ({"route": {"waypoints": [[0, 0]]}}, "at least 2 points"),
    ({"route": {"waypoints": [[0, 0], [0, 0]]}}, "coincide"),
    ({"route": {"waypoints": [[0, 0], [0, 3]]}, "start": {"x": 1.0}}, "start: a route run starts"),
    ({"route": {"keys_dir": "/no/such/folder"}}, "holds no keys.json"),
    ({"faults": {"hidden_key": 1}}, "only a route run has keys"),
    ({"route": {"waypoints": [[0, 0], [0, 3]]}, "faults": {"hidden_key": 1}}, "needs sensing"),
    ({"route": {"waypoints": [[0, 0], [0, 3]]}, "controller": {"law": "pbvs"}}, "paper's law"),
])
def test_bad_routes_are_one_line_errors(change, message):
    with pytest.raises(scenario.ScenarioError) as err:
        scenario.check_runnable(scenario.from_dict(change))
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_malformed_keys_json_is_a_one_line_error(tmp_path):
    (tmp_path / "keys.json").write_text('{"keys": [{"index": 0}]}')
    with pytest.raises(scenario.ScenarioError) as err:
        scenario.check_runnable(scenario.from_dict({"route": {"keys_dir": str(tmp_path)}}))
    assert "malformed" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow
@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_the_shipped_u_turn_repeats_on_rendered_images(tmp_path, noise):
    """Issue 13's measure on one start: the shipped route (16 keys, 11.6 m, two 90 deg turns),
    rendered, MuJoCo, 10 Hz, 0.1 s latency, 10 cm and 5 deg off the taught start."""
    scn = scenario.load(ROOT / "scenarios" / "route" / "u_turn.toml", [
        "route.start_offset_m=[-0.07, 0.07]", "route.start_offset_deg=-5.0",
        f"camera.noise_px={noise}"])
    m = loop.run(scn, tmp_path)
    r = m["route"]
    assert m["stop_reason"] == "converged", m["message"]
    assert r["keys_reached"] == r["keys_total"] >= 6 and r["length_m"] >= 10.0
    assert m["final_error"]["position_m"] <= 0.05 and m["final_error"]["heading_deg"] <= 2.0
    assert r["max_deviation_m"] <= 0.25


@pytest.mark.slow
def test_the_shipped_loop_repeats_on_noise_free_rendered_images(tmp_path):
    """The shipped route/loop (16 m, four turns) as shipped: rendered, no corner noise. With a
    no-parallax floor of 0.25 px (vision.no_parallax_px before auto = 0.5) the I2-I3 epipoles
    jumped by more than 200 px for a second near key 2 and the run ended lost_key there, as the
    u-turn's corner key did (a pair of too short a baseline taken as one with parallax)."""
    m = loop.run(scenario.load(ROOT / "scenarios" / "route" / "loop.toml"), tmp_path)
    r = m["route"]
    assert m["stop_reason"] == "converged", m["message"]
    assert r["keys_reached"] == r["keys_total"] >= 20
    assert m["final_error"]["position_m"] <= 0.05 and r["max_deviation_m"] <= 0.25


def test_a_teach_into_a_wall_ends_as_teach_failed(tmp_path):
    scn = _scn(plant="mujoco", **{"route.waypoints": [[1.4, 0.0], [1.4, 6.0]]})
    m = loop.run(scn, tmp_path)
    assert m["stop_reason"] == "teach_failed"
    assert "did not reach the path's end" in m["message"] and "\n" not in m["message"]


def test_the_last_key_can_take_the_papers_whole_law(tmp_path):
    """route.final = "law": a last leg off the previous key's axis ends with the law's step 2
    (eqs. 19-22) and its stop."""
    scn = _scn(sensing="exact", plant="kinematic", **{
        "route.final": "law", "route.waypoints": [[1.4, -2.6], [1.4, 2.0], [0.4, 2.6]]})
    m = loop.run(scn, tmp_path)
    assert m["stop_reason"] == "converged", m["message"]
    assert m["final_error"]["position_m"] < 0.01 and m["final_error"]["heading_deg"] < 0.2
    modes = {row.split(",")[9] for row in (tmp_path / "log.csv").read_text().splitlines()[1:]}
    assert {"depth_e23", "stop"} <= modes
