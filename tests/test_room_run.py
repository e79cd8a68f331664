"""A room of the test's own, run end to end: MJCF text and PNG textures written in tmp_path (a
floor, a light, three textured walls, two free-standing boards and a low folded board below camera
height, on five planes), a scenario beside it (``scene = "room.xml"``), loaded with ``api.load``
and run on rendered images with the MuJoCo plant (generic features: "auto" is sift in a room).
The fast tests load it and its broken variants (no light; the start inside a wall)."""

from __future__ import annotations

import json
import math
import textwrap
import time
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import pytest

from epivs_mj import api
from epivs_mj.config.scenario import ScenarioError, features_of

#: Texels per metre of every textured face (8 mm texels: about one image pixel at 4.5 m).
TEXELS_PER_M = 128

#: The room's textured faces, MuJoCo frame (X ahead of the target, Y to its left, Z up): name,
#: centre (X, Y, Z), x axis (rightward seen from the front), half width, half height (m). Every
#: face's normal (x axis cross Z) points toward the workspace (X < 0).
FACES = (
    ("front", (4.498, 0.0, 1.5), (0.0, -1.0, 0.0), 3.5, 1.5),
    ("left", (0.25, 2.998, 1.5), (1.0, 0.0, 0.0), 4.25, 1.5),
    ("right", (0.25, -2.998, 1.5), (-1.0, 0.0, 0.0), 4.25, 1.5),
    ("board_left", (2.8, 1.7, 0.85), (0.34202, -0.939693, 0.0), 0.8, 0.7),
    ("board_right", (2.8, -1.7, 0.85), (-0.34202, -0.939693, 0.0), 0.8, 0.7),
    # a low board folded in two (0.02-0.34 m: wholly below the camera, 0.40 m), outer ends toward
    # the robot, as in the lab and the gallery
    ("low_left", (1.3 - 0.7 * 0.34202, 0.7 * 0.939693, 0.18), (0.34202, -0.939693, 0.0), 0.7, 0.16),
    ("low_right", (1.3 - 0.7 * 0.34202, -0.7 * 0.939693, 0.18), (-0.34202, -0.939693, 0.0), 0.7, 0.16),
)

#: Collision boxes behind the walls (the textured planes do not collide): name, centre, half sizes.
WALL_BOXES = (("front_box", (4.55, 0.0, 1.5), (0.05, 3.6, 1.5)),
              ("left_box", (0.25, 3.05, 1.5), (4.35, 0.05, 1.5)),
              ("right_box", (0.25, -3.05, 1.5), (4.35, 0.05, 1.5)))

#: Texel noise of the textures (grey levels, RMS).
TEXEL_NOISE = 3.0
#: Texels of texture per shape drawn (the shapes' density).
SHAPE_AREA_TEXELS = 60

START = {"x": 0.6, "z": -2.0, "phi_deg": 10.0}


@lru_cache(maxsize=16)
def texture(seed: int, width: int, height: int) -> np.ndarray:
    """BGR uint8 (height, width, 3), rich at several scales, seeded (the same image for the same
    arguments): smooth colour noise (cells of 64 and 16 texels) under dense anti-aliased shapes
    (ellipses, rotated rectangles and strokes, 3-48 texels, log-uniform, the large ones drawn
    first so that small ones lie on them), blurred blobs and a little texel noise. Cached: do not
    write into it."""
    rng = np.random.default_rng(seed)
    img = np.zeros((height, width, 3), np.float32)
    for cell, amp in ((64, 70.0), (16, 35.0)):
        small = rng.uniform(-1.0, 1.0, (max(2, height // cell), max(2, width // cell), 3))
        img += amp * cv2.resize(small.astype(np.float32), (width, height),
                                interpolation=cv2.INTER_CUBIC)
    img = np.clip(img + 128.0, 0, 255).astype(np.uint8)
    n = width * height // SHAPE_AREA_TEXELS
    sizes = np.sort(np.exp(rng.uniform(np.log(3.0), np.log(48.0), n)))[::-1]
    for s in sizes:
        col = tuple(int(v) for v in rng.integers(0, 256, 3))
        c = (float(rng.uniform(0, width)), float(rng.uniform(0, height)))
        kind, ang = rng.random(), float(rng.uniform(0, 180))
        if kind < 0.45:
            axes = (max(1, int(s / 2)), max(1, int(s / 2 * rng.uniform(0.3, 1.0))))
            cv2.ellipse(img, (int(c[0]), int(c[1])), axes, ang, 0, 360, col, -1, cv2.LINE_AA)
        elif kind < 0.85:
            box = cv2.boxPoints((c, (float(s), float(s * rng.uniform(0.3, 1.0))), ang))
            cv2.fillConvexPoly(img, np.round(box).astype(np.int32), col, cv2.LINE_AA)
        else:
            d = s * np.array([np.cos(np.radians(ang)), np.sin(np.radians(ang))])
            p0, p1 = np.round(np.array(c) - d).astype(int), np.round(np.array(c) + d).astype(int)
            cv2.line(img, tuple(int(v) for v in p0), tuple(int(v) for v in p1), col,
                     int(rng.integers(1, 4)), cv2.LINE_AA)
    blobs = np.zeros((height, width, 3), np.float32)
    for _ in range(width * height // 3000):
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        cv2.circle(blobs, (x, y), int(rng.integers(3, 20)),
                   tuple(float(v) for v in rng.uniform(-80, 80, 3)), -1)
    out = img.astype(np.float32) + cv2.GaussianBlur(blobs, (0, 0), 2.5)
    out += rng.normal(0.0, TEXEL_NOISE, img.shape)
    return np.clip(out, 0, 255).astype(np.uint8)


def _v(t) -> str:
    return " ".join(f"{v:g}" for v in t)


def room_text(*, light: bool = True) -> str:
    """The room's MJCF (textures face_<name>.png beside it); ``light=False``: no light at all."""
    head = ('<headlight ambient="0.55 0.55 0.55" diffuse="0.3 0.3 0.3" specular="0 0 0"/>' if light
            else '<headlight ambient="0 0 0" diffuse="0 0 0"/>')
    sun = ('<light name="sun" directional="true" castshadow="false" dir="0.4 0.25 -1" '
           'diffuse="0.35 0.35 0.35" specular="0 0 0"/>' if light else "")
    assets = "".join(
        f'<texture name="{n}" type="2d" file="face_{n}.png"/>'
        f'<material name="{n}" texture="{n}" texrepeat="1 1" texuniform="false" specular="0" '
        f'shininess="0" reflectance="0"/>' for n, *_ in FACES)
    faces = "".join(
        f'<geom name="{n}" type="plane" pos="{_v(c)}" xyaxes="{_v(x)} 0 0 1" size="{w:g} {h:g} 1" '
        f'material="{n}" contype="0" conaffinity="0"/>' for n, c, x, w, h in FACES)
    boxes = "".join(f'<geom name="{n}" type="box" pos="{_v(c)}" size="{_v(s)}" rgba="0.7 0.7 0.7 1"/>'
                    for n, c, s in WALL_BOXES)
    return textwrap.dedent(f"""\
        <mujoco model="test's own room">
          <visual>{head}</visual>
          <asset>{assets}
            <material name="floor" rgba="0.6 0.6 0.6 1" specular="0" shininess="0"/>
          </asset>
          <worldbody>{sun}
            <geom name="floor" type="plane" size="8 8 1" material="floor"/>
            {boxes}
            {faces}
          </worldbody>
        </mujoco>
        """)


def scenario_text(start: dict = START) -> str:
    return textwrap.dedent(f"""\
        name = "own_room"
        seed = 0
        duration_s = 20.0
        sensing = "rendered"
        plant = "mujoco"
        scene = "room.xml"

        [start]
        x = {start['x']}
        z = {start['z']}
        phi_deg = {start['phi_deg']}

        [camera]
        rate_hz = 10.0
        latency_s = 0.1

        [controller]
        T_s = 12.0
        """)


def write_room(folder: Path, *, light: bool = True, start: dict = START) -> Path:
    """room.xml, its textures and scenario.toml in ``folder``; the scenario's path."""
    for i, (n, _c, _x, w, h) in enumerate(FACES):
        tex = texture(100 + i, round(2 * w * TEXELS_PER_M), round(2 * h * TEXELS_PER_M))
        cv2.imwrite(str(folder / f"face_{n}.png"), tex)
    (folder / "room.xml").write_text(room_text(light=light))
    path = folder / "scenario.toml"
    path.write_text(scenario_text(start))
    return path


def test_the_room_loads_and_its_broken_variants_give_one_line_errors(tmp_path):
    scn = api.load(write_room(tmp_path))
    assert Path(scn.scene).name == "room.xml" and features_of(scn) == "sift"
    dark = tmp_path / "dark"
    dark.mkdir()
    with pytest.raises(ScenarioError) as info:
        api.load(write_room(dark, light=False))
    msg = str(info.value)
    assert "\n" not in msg and "has no light" in msg, msg
    walled = tmp_path / "walled"
    walled.mkdir()
    with pytest.raises(ScenarioError) as info:  # paper x = -3 m is Y = +3 m: the left wall
        api.load(write_room(walled, start={"x": -3.0, "z": -2.0, "phi_deg": 10.0}))
    msg = str(info.value)
    assert "\n" not in msg and "inside" in msg and "left_box" in msg, msg


@pytest.mark.slow
def test_a_run_in_the_room_converges(tmp_path):
    """From 2.1 m away: converged, within 3 cm of the target (measured: converged at 12.3 s of sim,
    0.05 cm off, 29-40 s of wall time on a shared core: SIFT costs 0.1-0.2 s per period).

    The texture matters: with sparser shapes (one per 900 texels, hard-edged, up to 120 texels)
    the views held about 280 I2-I3 matches, and step 2's zoom of I2 against I3
    (``depth_cue = "zoom"``) drifted from the true depth (the robot crept past the target and
    the 1 mm stop never held: timeout); blurred, SIFT lost the target after a turn
    (invalid_epipole). Dense anti-aliased shapes keep 500 and more, and the zoom follows."""
    from epivs_mj.run.loop import run

    scn = api.load(write_room(tmp_path))
    t0 = time.perf_counter()
    metrics = run(scn, tmp_path / "run")
    wall = time.perf_counter() - t0
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert saved["stop_reason"] == metrics["stop_reason"]
    err = metrics["final_error"]["position_m"]
    print(f"room run: {metrics['stop_reason']}, {100 * err:.2f} cm, {metrics.get('sim_time_s')} s "
          f"sim, {wall:.1f} s wall, fewest I2-I3 matches {metrics.get('min_target_matches')}")
    assert metrics["stop_reason"] == "converged", metrics.get("message")
    assert err < 0.03 and math.isfinite(err)
