"""Visual-memory navigation: teach a route of key images, then repeat it with the three-view law.

The paper's application (sec. 1, ref. [17]): a robot follows a sequence of target images. A route
is a start pose and keys 0..n-1, each an image taken while the robot drove the taught path, and
its true pose (kept for evaluation and for the ideal sensings only; the rendered loop uses the
images alone).

Teach (``teach``): the robot drives the waypoints on the scenario's plant, each leg by pure
pursuit and a turn on the spot at every inner waypoint (``Pursuit``), and stores a key every
``route.key_spacing_m`` of path and wherever its heading has turned ``route.key_turn_deg`` since
the last key (the keys of a turn are taken where it turns); the last key is taken at rest at the
path's end.

Routes take the planar-motion epipoles (``vision.estimator = "auto"``, ``epivs_mj.vision.planar``): the
8-point F of a forward pair through a 56 deg lens confuses a turn with a sideways step, and with
0.5 px of corner noise its epipoles are hundreds of px off along a straight of the route room.
The law's step 2 does not serve the keys of a straight: consecutive keys lie on each other's
optical axis, where e12 = e13 all along and depth is not observable from the epipoles (the aligned
start of the design notes); the image zoom, an average over every matched corner, measures it.

A key whose image cannot be matched with the current view ends the run with
``stop_reason = "lost_key"`` and the key's index in the message.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from epivs_mj.config.keys import Key, Route, RouteError, blanked, load, write
from epivs_mj.geometry import Pose, wrap_angle
from epivs_mj.route.paths import heading_along, path_length
from epivs_mj.world.plants import make_plant

#: The teach's control rate (Hz), whatever the repeat's: the same waypoints give the same keys.
TEACH_RATE_HZ = 10.0

#: The teach's driver (``Pursuit``): look-ahead (m), tolerance of a leg's end (m), turn rate on
#: the spot (rad/s) and the heading tolerance that ends a turn (deg).
LOOKAHEAD_M = 0.4
END_TOL_M = 0.02
TURN_RATE = 0.8
TURN_TOL_DEG = 0.5


class TeachError(RuntimeError):
    """A teach that could not drive its waypoints (the run's ``stop_reason = "teach_failed"``)."""


class Pursuit:
    """The teach's driver: each leg of the waypoints by pure pursuit (curvature to a point
    ``LOOKAHEAD_M`` ahead on the leg, slowing to stop at its end), then a turn on the spot to the
    next leg's heading; done at the last waypoint."""

    def __init__(self, waypoints, speed: float):
        self.q = np.asarray(waypoints, dtype=float)
        self.speed = speed
        self.leg = 0
        self.turning = False

    def __call__(self, pose: Pose) -> tuple[float, float, bool]:
        """(v, w, done) for the robot at ``pose``."""
        a, b = self.q[self.leg], self.q[self.leg + 1]
        if self.turning:
            err = wrap_angle(heading_along(b, self.q[self.leg + 2]) - pose.phi)
            if abs(err) > math.radians(TURN_TOL_DEG):
                return 0.0, max(-TURN_RATE, min(TURN_RATE, 2.0 * err)), False
            self.turning, self.leg = False, self.leg + 1
            a, b = self.q[self.leg], self.q[self.leg + 1]
        p = np.array([pose.x, pose.z])
        ab = b - a
        length = float(np.linalg.norm(ab))
        along = float(np.dot(p - a, ab)) / length
        to_end = float(np.linalg.norm(b - p))
        if to_end < END_TOL_M or along >= length:  # at (or past) the leg's end
            if self.leg + 2 >= len(self.q):
                return 0.0, 0.0, True
            self.turning = True
            return 0.0, 0.0, False
        goal = a + ab * min(1.0, (along + LOOKAHEAD_M) / length)
        d = goal - p
        c, s = math.cos(pose.phi), math.sin(pose.phi)
        lat, fwd = c * d[0] + s * d[1], -s * d[0] + c * d[1]  # in the robot's frame (x right, z fwd)
        if fwd <= 0.0:  # the goal is behind: turn toward it on the spot
            return 0.0, math.copysign(TURN_RATE, -lat), False
        v = min(self.speed, 0.03 + 0.8 * (length - along))
        return v, -2.0 * lat / max(lat * lat + fwd * fwd, 1e-9) * v, False


def teach(scn, images: bool, out: Path | None = None) -> Route:
    """Drive ``scn.route.waypoints`` on the scenario's plant and take the keys (the module's rule);
    with ``images`` (mujoco plant), each key's onboard image too. With ``out``, write the route
    there (``write``). The robot starts on the first waypoint facing the second."""
    r = scn.route
    wps = r.waypoints
    plant = make_plant(scn)
    try:
        dt = plant.timestep
        period = max(1, round(1.0 / (TEACH_RATE_HZ * dt)))
        start = Pose(wps[0][0], wps[0][1], heading_along(wps[0], wps[1]))
        plant.reset(start)
        drive = Pursuit(wps, r.teach_speed_mps)
        path = [start]
        keys: list[Key] = []
        last, since = start, 0.0
        length = path_length(drive.q)
        budget = round((length / r.teach_speed_mps * 3.0 + 20.0 * len(wps) + 60.0) / (period * dt))
        turn = math.radians(r.key_turn_deg)

        def take(pose: Pose, driven: float) -> None:
            img = plant.render("onboard") if images else None
            keys.append(Key(len(keys), pose, img, odometry_m=driven))

        for _ in range(budget):
            v, w, done = drive(plant.pose())
            plant.set_command(v, w)
            plant.step(period)
            pose = plant.pose()
            since += math.hypot(pose.x - path[-1].x, pose.z - path[-1].z)
            path.append(pose)
            if done:
                break
            if since >= r.key_spacing_m or abs(wrap_angle(pose.phi - last.phi)) >= turn:
                take(pose, since)
                last, since = pose, 0.0
        else:
            p = plant.pose()
            raise TeachError(f"teach: the robot did not reach the path's end in {budget * period * dt:g} "
                             f"s (stuck at x = {p.x:.2f}, z = {p.z:.2f} m: an obstacle on the way?)")
        plant.set_command(0.0, 0.0)
        plant.step(round(1.0 / dt))  # come to rest
        end = plant.pose()
        since += math.hypot(end.x - path[-1].x, end.z - path[-1].z)
        path.append(end)
        if keys and math.hypot(end.x - keys[-1].pose.x, end.z - keys[-1].pose.z) < 0.3 * r.key_spacing_m:
            since += keys.pop().odometry_m  # the end replaces a key just before it
        take(end, since)
    finally:
        plant.close()
    route = Route(start, tuple(keys), np.array([tuple(p) for p in path]))
    if out is not None:
        write(route, Path(out), scn)
    return route


def for_scenario(scn, out: Path | None = None) -> Route:
    """The route a scenario repeats: taught now (``route.waypoints``) or read
    (``route.keys_dir``), with ``faults.hidden_key`` hidden and the start moved by
    ``route.start_offset_m``, ``route.start_offset_deg``. With ``out``, the keys' poses and the
    taught path are written there (keys.json, without images: the run's record of its route)."""
    images = scn.sensing == "rendered"
    r = scn.route
    route = _taught(scn, images) if r.waypoints else load(r.keys_dir, images)
    keys = list(route.keys)
    h = scn.faults.hidden_key
    if h >= len(keys):
        raise RouteError(f"faults.hidden_key = {h}: the route has only {len(keys)} keys")
    if h >= 0:
        keys[h] = blanked(keys[h])
    s = route.start
    start = Pose(s.x + r.start_offset_m[0], s.z + r.start_offset_m[1],
                 s.phi + math.radians(r.start_offset_deg))
    route = Route(start, tuple(keys), route.path)
    if out is not None:
        write(Route(route.start, tuple(k._replace(image=None) for k in keys), route.path), out, scn)
    return route


#: Routes taught in this process, by what a teach depends on (``_taught``); the last few only.
_TAUGHT: dict[tuple, Route] = {}
_TAUGHT_MAX = 2


def _taught(scn, images: bool) -> Route:
    """``teach(scn, images)``, once per process for the same route: a teach is deterministic
    (the same scenario gives the same keys), so a sweep's worker teaches each route once."""
    r, c = scn.route, scn.camera
    key = (scn.scene, scn.plant, images, r.waypoints, r.key_spacing_m, r.key_turn_deg,
           r.teach_speed_mps, c.width, c.height, c.focal_mm, c.pixel_um, c.principal_px, c.rate_hz,
           scn.sim.timestep_s, scn.faults.wheel_friction_scale)
    if key not in _TAUGHT:
        while len(_TAUGHT) >= _TAUGHT_MAX:
            _TAUGHT.pop(next(iter(_TAUGHT)))
        _TAUGHT[key] = teach(scn, images)
    return _TAUGHT[key]


def aim(sensing, key: Key) -> None:
    """Make ``key`` the target of a sensing before its ``start``: its pose for the ideal ones, its
    image for the rendered one."""
    sensing.target = key.pose
    if hasattr(sensing, "target_image"):
        sensing.target_image = key.image
