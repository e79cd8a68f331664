"""Paint the board textures and write the board geoms of scene.xml and scene_route.xml from
epivs_mj.patterns (the single source of truth for both layouts, ``patterns.LAB`` and
``patterns.ROUTE``).

Run from anywhere: ``python models/p3dx/assets/make_textures.py``. Writes ``board_<name>.png`` (the
lab) and ``route_<name>.png`` (the route room) beside this script, one texel block of TEXELS x
TEXELS per square, row 0 of the image = top row of the board as seen from the front, column 0 = its
left edge; then rewrites the ``<texture>`` / ``<material>`` lines and the board geoms between the
``assets:begin`` / ``assets:end`` and ``boards:begin`` / ``boards:end`` markers of ``../scene.xml``
and ``../scene_route.xml`` (and the room's walls between ``walls:begin`` / ``walls:end`` of the
latter). Needs numpy and opencv.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from epivs_mj.world import patterns  # noqa: E402

sys.path.insert(0, str(HERE))
from scene_blocks import write_blocks  # noqa: E402

#: Texels per square side.
TEXELS = 16

FRAME_HALF_THICKNESS = 0.01
PATTERN_OFFSET = 0.001  # pattern plane in front of the frame's front face (m)


#: Texture file / texture / material name prefix of each layout's boards.
PREFIX = {"lab": "board", "route": "route"}
#: The scene file of each layout, beside ``p3dx.xml``.
SCENE = {"lab": "scene.xml", "route": "scene_route.xml"}


def board_image(k: int, layout: patterns.Layout = patterns.LAB) -> np.ndarray:
    """RGB uint8 image (rows*TEXELS, cols*TEXELS, 3) of board ``k`` of ``layout``."""
    grid = patterns.square_colours(k, layout)
    rgb = np.round(patterns.PALETTE[grid] * 255.0).astype(np.uint8)
    return np.repeat(np.repeat(rgb, TEXELS, axis=0), TEXELS, axis=1)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" if abs(float(x)) > 1e-12 else "0" for x in v)


def board_xml(b: patterns.Board, prefix: str = "board") -> tuple[str, str]:
    """(asset lines, worldbody lines) of one board; its texture and material are
    ``<prefix>_<name>``, its geoms ``board_<name>`` (frame) and ``pattern_<name>``."""
    t = f"{prefix}_{b.name}"
    h = patterns.CAMERA_HEIGHT
    w, hh = b.size
    top = b.bottom + hh
    low = top < h
    margin = b.frame_margin
    if low:
        assert top + margin < h, f"the frame of {b.name} would reach camera height"
    c = np.asarray(b.centre)
    pos = np.array([c[2], -c[0], h - c[1]])  # paper -> MuJoCo
    xaxis = np.array([math.sin(b.yaw), -math.cos(b.yaw), 0.0])  # board u in MuJoCo
    normal = np.array([-math.cos(b.yaw), -math.sin(b.yaw), 0.0])  # front normal in MuJoCo
    frame_top = top + margin
    fpos = pos - (PATTERN_OFFSET + FRAME_HALF_THICKNESS) * normal
    fpos[2] = 0.5 * frame_top
    xy = f"{_fmt(xaxis)} 0 0 1"
    frame_size = _fmt([0.5 * w + margin, 0.5 * frame_top, FRAME_HALF_THICKNESS])
    asset = (f'    <texture name="{t}" type="2d" file="{t}.png"/>\n'
             f'    <material name="{t}" texture="{t}" texrepeat="1 1" '
             f'texuniform="false"\n              specular="0" shininess="0" reflectance="0"/>\n')
    body = (f'    <geom name="board_{b.name}" class="board_frame" type="box" pos="{_fmt(fpos)}"\n'
            f'          xyaxes="{xy}" size="{frame_size}"/>\n'
            f'    <geom name="pattern_{b.name}" class="pattern" type="plane" pos="{_fmt(pos)}"\n'
            f'          xyaxes="{xy}" size="{_fmt([0.5 * w, 0.5 * hh, 0.1])}" material="{t}"/>\n')
    return asset, body


WALL_THICKNESS = 0.1


def walls_xml() -> str:
    """The four walls of the route room (``patterns.ROUTE_ROOM``): grey boxes whose inner faces
    stand at x = +-wx, z = +-wz (paper frame), the long ones overlapping the short ones' ends."""
    wx, wz = patterns.ROUTE_ROOM
    t, h = WALL_THICKNESS, patterns.ROUTE_WALL_HEIGHT
    out = []
    for name, x, z, half in (("north", 0.0, wz + 0.5 * t, (0.5 * t, wx + t)),
                             ("south", 0.0, -wz - 0.5 * t, (0.5 * t, wx + t)),
                             ("east", wx + 0.5 * t, 0.0, (wz, 0.5 * t)),
                             ("west", -wx - 0.5 * t, 0.0, (wz, 0.5 * t))):
        out.append(f'    <geom name="wall_{name}" class="wall" type="box" pos="{_fmt([z, -x, 0.5 * h])}" '
                   f'size="{_fmt([half[0], half[1], 0.5 * h])}"/>\n')
    return "".join(out)


def write_scene(path: Path | None = None, layout: patterns.Layout = patterns.LAB) -> None:
    """Rewrite the generated blocks of a scene (scene.xml for the lab) from ``layout``."""
    path = path or HERE.parent / SCENE[layout.name]
    assets, bodies = zip(*(board_xml(b, PREFIX[layout.name]) for b in layout.boards), strict=True)
    blocks = [("assets", "".join(assets)), ("boards", "".join(bodies))]
    if layout.name == "route":
        blocks.append(("walls", walls_xml()))
    write_blocks(path, blocks)


def main() -> None:
    for layout in (patterns.LAB, patterns.ROUTE):
        prefix = PREFIX[layout.name]
        for old in HERE.glob(f"{prefix}_*.png"):
            old.unlink()
        for k, b in enumerate(layout.boards):
            path = HERE / f"{prefix}_{b.name}.png"
            cv2.imwrite(str(path), cv2.cvtColor(board_image(k, layout), cv2.COLOR_RGB2BGR))
            print(path)
        write_scene(layout=layout)


if __name__ == "__main__":
    main()
