"""The shipped route in the gallery (scenarios/route/gallery.toml): a route of key images taught and
repeated on generic features (SIFT: the gallery has no coded squares), rendered, MuJoCo plant."""

import math

import mujoco
import numpy as np
import pytest
from conftest import ROOT

from epivs_mj import api
from epivs_mj.config.scenario import features_of
from epivs_mj.route.paths import path_length
from epivs_mj.route.teach import teach
from epivs_mj.run import loop

FILE = ROOT / "scenarios" / "route" / "gallery.toml"
SCENE = ROOT / "models" / "p3dx" / "scene_gallery.xml"

#: The robot is about 0.5 m wide: its path keeps this far from every geom (m).
CLEARANCE_M = 0.6


def _turns_deg(wps: np.ndarray) -> list[float]:
    """The heading change at each inner waypoint (deg, signed)."""
    h = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(wps[:-1], wps[1:], strict=True)]
    return [math.degrees(math.remainder(b - a, 2.0 * math.pi)) for a, b in zip(h[:-1], h[1:], strict=True)]


def _clearance_m(xz: np.ndarray) -> tuple[float, str]:
    """The least distance (m) from the paper-frame points ``xz`` (N, 2), at each geom's own height,
    to the gallery's walls, boards and posters (every geom of the world body but the floor), and
    that geom's name. Paper x = -Y, z = X."""
    m = mujoco.MjModel.from_xml_path(str(SCENE))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    best = (math.inf, "")
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom {g}"
        if m.geom_bodyid[g] != 0 or name == "floor":  # the robot's bodies, the floor
            continue
        half = m.geom_size[g].copy()
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            half[2] = 0.0
        c, rot = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
        p = np.c_[xz[:, 1], -xz[:, 0], np.full(len(xz), c[2])] - c
        dist = np.linalg.norm(np.maximum(np.abs(p @ rot) - half, 0.0), axis=1).min()
        best = min(best, (float(dist), name))
    return best


def test_the_scenario_loads_by_name_and_path_and_is_a_sift_route_in_the_gallery():
    scn = api.load("route/gallery")
    assert api.load(FILE) == scn
    assert scn.scene == "gallery" and scn.sensing == "rendered" and scn.plant == "mujoco"
    assert scn.camera.rate_hz == 10.0 and scn.camera.latency_s == 0.1
    assert scn.route.active and not scn.route.keys_dir
    assert features_of(scn) == "sift"


def test_the_path_is_ten_metres_with_two_turns_clear_of_every_geom():
    wps = np.asarray(api.load(FILE).route.waypoints, dtype=float)
    assert path_length(wps) >= 10.0
    turns = _turns_deg(wps)
    assert sum(abs(t) >= 45.0 for t in turns) >= 2, turns
    pts = np.vstack([np.linspace(a, b, max(2, int(np.linalg.norm(b - a) / 0.02)))
                     for a, b in zip(wps[:-1], wps[1:], strict=True)])
    gap, name = _clearance_m(pts)
    assert gap >= CLEARANCE_M, f"{gap:.3f} m from {name}"
    for x, z in wps:  # inside the room (X -6..7 m, Y -5..5 m)
        assert -5.0 + CLEARANCE_M <= x <= 5.0 - CLEARANCE_M and -6.0 + CLEARANCE_M <= z <= 7.0 - CLEARANCE_M


def test_the_teach_drives_the_path_on_the_mujoco_robot_clear_of_every_geom():
    """The teach (no images: a second or two) reaches the path's end, and every taught pose (the
    keys the repeat follows) keeps the clearance; its keys are a metre or less apart."""
    scn = api.load(FILE)
    route = teach(scn, images=False)
    gap, name = _clearance_m(route.path[:, :2])
    assert gap >= CLEARANCE_M, f"{gap:.3f} m from {name}"
    assert path_length(route.path[:, :2]) >= 10.0
    assert len(route.keys) >= 10
    assert all(k.odometry_m <= 1.1 * scn.route.key_spacing_m for k in route.keys)
    end = route.keys[-1].pose
    assert math.hypot(end.x - scn.route.waypoints[-1][0], end.z - scn.route.waypoints[-1][1]) < 0.05


@pytest.mark.long  # 60-70 s: the whole 11.4 m route on SIFT; -m long runs it
def test_the_gallery_route_repeats_on_sift_to_its_last_key(tmp_path):
    """The whole run (about 1.5 min of wall time): every key reached, within 5 cm and 2 deg of the
    last (measured: 19 keys, 2.2 cm, 0.37 deg, 8 cm off the taught path at most, 62.3 s sim)."""
    m = loop.run(api.load(FILE), tmp_path)
    r = m["route"]
    assert m["stop_reason"] == "converged", m["message"]
    assert r["keys_reached"] == r["keys_total"] >= 10 and r["length_m"] >= 10.0
    assert m["final_error"]["position_m"] <= 0.05 and m["final_error"]["heading_deg"] <= 2.0
    assert r["max_deviation_m"] <= 0.25
