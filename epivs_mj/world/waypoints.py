"""Paths through the route room (``layouts.ROUTE``): the waypoints of its loop and of its long
corridor, and the poses along any polyline of waypoints. Pure numpy."""

from __future__ import annotations

import math

import numpy as np

from epivs_mj.geometry import Pose
from epivs_mj.world.layouts import ROUTE_PATH


def route_loop() -> list[tuple[float, float]]:
    """Waypoints [(x, z), ...] (m, paper frame) of the route room's intended loop, closed (the last
    equals the first): the ``ROUTE_PATH`` rectangle driven counter-clockwise seen from above (left
    turns, heading increasing), starting mid-way along the long straight x = +1.4 m heading +z
    (phi = 0). The robot turns on the spot at each corner (90 deg); 16 m around."""
    px, pz = ROUTE_PATH
    return [(px, 0.0), (px, pz), (-px, pz), (-px, -pz), (px, -pz), (px, 0.0)]


def route_corridor() -> list[tuple[float, float]]:
    """Waypoints of a "long corridor" route: the whole long straight x = +1.4 m from z = -2.6 to
    +2.6 m (5.2 m, heading +z), then a left turn onto the short straight to x = -1.4 m."""
    px, pz = ROUTE_PATH
    return [(px, -pz), (px, pz), (-px, pz)]


def path_poses(waypoints: list[tuple[float, float]], step: float = 0.25,
               turn_step_deg: float = 10.0) -> list[Pose]:
    """Poses along a polyline of ``waypoints`` [(x, z), ...]: every ``step`` (m) along each segment
    with the heading of its tangent (phi = atan2(-dx, dz), eq. (2)), and at each inner waypoint the
    turn on the spot from one tangent to the next, every ``turn_step_deg`` (deg)."""
    out: list[Pose] = []
    w = [np.asarray(p, dtype=float) for p in waypoints]
    heads = [math.atan2(-(b - a)[0], (b - a)[1]) for a, b in zip(w[:-1], w[1:], strict=True)]
    for i, (a, b) in enumerate(zip(w[:-1], w[1:], strict=True)):
        if i > 0:  # the turn at a, from the previous heading (arrival) to this one (excluded)
            turn = math.remainder(heads[i] - heads[i - 1], 2.0 * math.pi)
            n = max(1, int(math.ceil(abs(math.degrees(turn)) / turn_step_deg)))
            out.extend(Pose(float(a[0]), float(a[1]), heads[i - 1] + turn * k / n) for k in range(n))
        length = float(np.linalg.norm(b - a))
        n = max(1, int(math.ceil(length / step)))
        last = i == len(heads) - 1
        for k in range(n + (1 if last else 0)):
            p = a + (b - a) * k / n
            out.append(Pose(float(p[0]), float(p[1]), heads[i]))
    return out
