"""The square patterns of the MuJoCo scene, one name space: ``patterns.<name>`` for every name of
the modules that hold them (import from those in new code inside the package). Pure numpy.

* ``boards``: ``Board``, a vertical planar pattern of squares, and ``CAMERA_HEIGHT``, the level
  camera's height that every board stands against (the paper frame, y down);
* ``layouts``: the boards of each world and the seed of its coding (``Layout``: ``LAB``,
  ``BOARDS``, ``ROUTE`` and the route room, ``layout(name)``), the single source of truth of
  ``models/p3dx/scene.xml`` and ``scene_route.xml``;
* ``corners``: the inner corners (``pattern_corners``, the point cloud of the ideal simulation),
  their identities and the grid of corner ids;
* ``coding``: the palettes and the colour grids that give every corner a unique code, and the
  tables from a code back to its corner;
* ``visibility``: which corners a camera sees (``visible_corners``, ``shared_corners``);
* ``workspace``: the rendered loop's workspace (``rendered_workspace``);
* ``waypoints``: the route room's loop and corridor and the poses along a polyline.
"""

from __future__ import annotations

from epivs_mj.world.boards import CAMERA_HEIGHT, FRAME_MARGIN, LOW_FRAME_MARGIN, Board
from epivs_mj.world.coding import (
    DARK,
    LIGHT,
    PALETTE,
    PALETTE_NAMES,
    code_table,
    corner_codes,
    corner_of_code,
    square_colours,
)
from epivs_mj.world.corners import CornerIds, corner_ids, grid_index, pattern_corners
from epivs_mj.world.layouts import (
    BOARDS,
    LAB,
    LAYOUTS,
    ROUTE,
    ROUTE_PATH,
    ROUTE_ROOM,
    ROUTE_WALL_HEIGHT,
    WALL_GAP,
    Layout,
    layout,
)
from epivs_mj.world.visibility import shared_corners, visible_corners, visible_points
from epivs_mj.world.waypoints import path_poses, route_corridor, route_loop
from epivs_mj.world.workspace import RENDERED_TURN_DEG, rendered_workspace

__all__ = [
    "BOARDS", "CAMERA_HEIGHT", "DARK", "FRAME_MARGIN", "LAB", "LAYOUTS", "LIGHT", "LOW_FRAME_MARGIN",
    "PALETTE", "PALETTE_NAMES", "RENDERED_TURN_DEG", "ROUTE", "ROUTE_PATH", "ROUTE_ROOM",
    "ROUTE_WALL_HEIGHT", "WALL_GAP", "Board", "CornerIds", "Layout", "code_table", "corner_codes",
    "corner_ids", "corner_of_code", "grid_index", "layout", "path_poses", "pattern_corners",
    "rendered_workspace", "route_corridor", "route_loop", "shared_corners", "square_colours",
    "visible_corners", "visible_points",
]
