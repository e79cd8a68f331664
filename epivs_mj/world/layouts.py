"""The pattern layouts of the two worlds: which boards stand where, and the seed of their colour
coding. Pure numpy.

This module is the single source of truth for the pattern layout: ``models/p3dx/scene.xml`` places
its boards where ``BOARDS`` (``LAB.boards``) says, ``scene_route.xml`` where ``ROUTE.boards``
says (tests check), and ``models/p3dx/assets/make_textures.py`` paints the textures from
``coding.square_colours``. Paper frame throughout (see ``boards``).

The lab (Fig. 10 of the paper used "two planes consisting on squared patterns") puts three depth
layers in the target's view that never occlude one another, wherever the robot is (the horizon
argument of ``boards``):

* ``far``: frontal (facing -z) at z = 4.6 m, 40 x 12 squares of 0.14 m (5.6 m wide), pattern area
  0.44 m to 2.12 m above the floor, entirely ABOVE the camera;
* ``near_left``, ``near_right``: a low board folded in two, 15 x 5 squares of 0.07 m each, pattern
  area 0.02 m to 0.37 m above the floor (entirely BELOW the camera, its frame too); the panels meet
  at x = 0, z = 1.1 m and are yawed +-20 deg so that their outer ends come toward the robot
  (z ~ 0.74 m): two more planes, at a quarter of the far board's depth;
* ``wing_left``, ``wing_right``: 24 x 12 squares of 0.14 m (0.10 m to 1.78 m above the floor),
  yawed +-45 deg, their inner edges 3 cm beyond the far board's ends, running 3.36 m outward and
  toward the robot (down to z ~ 2.2 m): they fill the view of a robot that looks far to the side.

From the target the image holds 385 corners of ``far`` (upper half) and 56 of the near panels
(lower half); a pair of views 1 m apart is far from any homography (7-20 px RMS for three such
workspace pairs, the most for the last metre to the target). Squares are 0.14 m on the far
boards (>= 9.5 px from the farthest workspace pose) and 0.07 m on the near board (>= 8 px from
there).

Layouts. A world's boards and coding seed form a ``Layout`` (frozen, hashable); every derived
table is cached per layout and every function of ``corners``, ``coding`` and ``visibility`` takes
an optional ``layout`` (default ``LAB``, the layout above, whose boards, seed and colour grids are
those of the single-layout code). ``ROUTE`` is the route room of ``models/p3dx/scene_route.xml``
(``waypoints.route_loop``, ``route_corridor``; see ``models/p3dx/README.md``); ``layout(name)``
maps a scenario's ``scene`` to its layout. Codes are unique within a layout, not across layouts.
"""

from __future__ import annotations

from dataclasses import dataclass

from epivs_mj.world.boards import Board, panel, standing_board

_SEED = 2011


def _make_boards() -> tuple[Board, ...]:
    far_z, far_sq, far_cols, far_rows, far_bottom = 4.6, 0.14, 40, 12, 0.44
    near_z, near_sq, near_cols, near_rows, near_bottom, near_yaw = 1.1, 0.07, 15, 5, 0.02, 20.0
    wing_sq, wing_cols, wing_rows, wing_bottom, wing_yaw = 0.14, 24, 12, 0.10, 45.0
    near_gap, wing_gap = 0.02, 0.03  # at the near board's fold; between the far board and a wing (m)
    boards = [standing_board("far", 0.0, far_z, 0.0, far_cols, far_rows, far_sq, far_bottom)]
    for name, s in (("near_left", -1.0), ("near_right", 1.0)):
        boards.append(panel(name, s, s * 0.5 * near_gap, near_z, near_yaw, near_cols, near_rows,
                            near_sq, near_bottom))
    for name, s in (("wing_left", -1.0), ("wing_right", 1.0)):
        boards.append(panel(name, s, s * (0.5 * far_cols * far_sq + wing_gap), far_z, wing_yaw,
                            wing_cols, wing_rows, wing_sq, wing_bottom))
    return tuple(boards)


@dataclass(frozen=True)
class Layout:
    """A world's pattern layout: its boards (paper frame) and the seed of its colour coding.

    Frozen and hashable: every derived table (corners, ids, colour grids, codes, code table, grid
    index) is computed once per layout by the cached functions of ``corners`` and ``coding``,
    which all take a ``layout`` argument (default ``LAB``). ``layout(name)`` maps a scenario's
    ``scene`` to one.
    """

    name: str
    boards: tuple[Board, ...]
    seed: int


#: The lab of ``models/p3dx/scene.xml`` (the target at the origin; see the module docstring).
LAB = Layout("lab", _make_boards(), _SEED)

#: The boards of the lab, paper frame (``LAB.boards``).
BOARDS: tuple[Board, ...] = LAB.boards


# --- the route world (models/p3dx/scene_route.xml) ---------------------------------------------

#: Half extents (x, z) of the route room's floor inside its walls (m): walls at x = +-ROOM[0] and
#: z = +-ROOM[1], paper frame, centred on the origin (which is not a target pose here).
ROUTE_ROOM = (3.2, 4.4)
#: Half extents (x, z) of the intended loop, a rectangle (m): long straights along z at x = +-1.4,
#: short ones along x at z = +-2.6 (16 m around); 1.8 m from every wall.
ROUTE_PATH = (1.4, 2.6)
#: Height of the room's walls (m).
ROUTE_WALL_HEIGHT = 2.0
#: The pattern plane of a wall band stands this far in front of its wall (its frame between, m).
WALL_GAP = 0.025
_ROUTE_SEED = 2013


def _make_route_boards() -> tuple[Board, ...]:
    """Wall bands (high) and low boards ahead of the loop's corners; see ``ROUTE``."""
    wx, wz = ROUTE_ROOM
    px, pz = ROUTE_PATH
    sq, bottom, rows = 0.16, 0.44, 5  # wall bands: 0.44-1.24 m, wholly above the camera
    boards = [
        standing_board("wall_north", 0.0, wz - WALL_GAP, 0.0, 37, rows, sq, bottom),  # z = +wz, faces -z
        standing_board("wall_south", 0.0, -wz + WALL_GAP, 180.0, 37, rows, sq, bottom),
        standing_board("wall_east", wx - WALL_GAP, 0.0, -90.0, 52, rows, sq, bottom),  # x = +wx, faces -x
        standing_board("wall_west", -wx + WALL_GAP, 0.0, 90.0, 52, rows, sq, bottom),
    ]
    lsq, lbottom, lcols, lrows, ahead, yaw = 0.08, 0.03, 20, 4, 1.1, 20.0
    for sx, sz, tag in ((1, 1, "ne"), (-1, 1, "nw"), (-1, -1, "sw"), (1, -1, "se")):
        # ahead of the corner (sx px, sz pz) for a robot arriving along the long straight (along z)
        # and along the short one (along x); each yawed toward the room's inside
        boards.append(standing_board(f"low_{tag}_z", sx * px, sz * (pz + ahead),
                                     (0.0 if sz > 0 else 180.0) - sz * sx * yaw, lcols, lrows, lsq,
                                     lbottom))
        boards.append(standing_board(f"low_{tag}_x", sx * (px + ahead), sz * pz,
                                     -sx * 90.0 + sz * sx * yaw, lcols, lrows, lsq, lbottom))
    return tuple(boards)


#: The route room of ``models/p3dx/scene_route.xml``: a band of 0.16 m squares on each wall
#: (pattern area 0.44-1.24 m above the floor, wholly above the camera) and eight low boards of
#: 0.08 m squares (0.03-0.35 m, wholly below it) standing 1.1 m ahead of the loop's corners.
ROUTE = Layout("route", _make_route_boards(), _ROUTE_SEED)

LAYOUTS = {"lab": LAB, "route": ROUTE}


def layout(name: str) -> Layout:
    """The pattern layout of a scene: ``LAB`` for "lab", ``ROUTE`` for "route"."""
    try:
        return LAYOUTS[name]
    except KeyError:
        raise ValueError(f"unknown pattern layout {name!r} (one of {', '.join(LAYOUTS)})") from None
