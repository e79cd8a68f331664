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

Repeat (``RouteLaw``), key by key: segment k uses I1 = the image where the segment began and
I3 = key k. Each period measures the current image against the key's by the least-squares fit
p2 = (1 + zoom23) p3 + (shift23, v) of their matched points (``measures.zoom_shift``): zoom23 is
negative behind the key and zero at it; shift23 is about alpha times the heading difference, plus
the parallax of a lateral offset.

* *Step 1* of the law (eqs. 12-18, T = ``route.segment_T_s``, the belief d23_m = d12_m = the
  teach's odometry to the key, else ``route.key_spacing_m``) puts the robot on the key's optical
  axis facing it; skipped when it already lies within ``route.axis_deg`` of that axis (a heading
  offset is the turn's), or when the teach drove less than ``route.step1_min_m`` to the key (the
  keys of a turn, a few cm apart, where the epipoles of so short a baseline jump about).
* *Turn*: the key's view turned more than ``route.turn_deg`` from the current one after step 1:
  the robot turns on the spot, w = -``k_heading`` atan(shift23 / alpha), down to half of it. A
  key taken where the robot stands (no parallax between the current image and the key: a turn on
  the spot of the teach, or the end of step 1 at the key's position) turns all the way, to
  within ``AT_KEY_DEG``.
* *Approach*: v = ``approach_mps`` sat(-zoom23 / ``approach_scale``); w = -``k_heading``
  atan(e23 / alpha) toward the key's position while the key is far (zoom23 < -``NEAR_ZOOM``,
  ``route.steer = "epipole"``), else toward its view as in the turn.
* A key but the last is *reached*, and the robot moves on to the next without stopping, once the
  approach runs and zoom23 > -``route.switch_scale`` (about that fraction of the scene's depth
  before the key, or past it), or the current image and the key have no parallax
  (``Reading.no_parallax23``: a homography explains the pair; the robot stands where the key was
  taken), and its view is turned to the key's within ``AT_KEY_DEG`` (else it turns there first,
  on the spot: the next key's view then overlaps the current one as it did in the teach).
* The last key stops once |zoom23| < ``route.stop_scale`` and |atan(shift23 / alpha)| <
  ``route.stop_deg`` for ``controller.stop_periods`` periods. With ``route.final = "law"`` it gets
  the paper's whole law instead (steps 1 and 2, eqs. 12-22, and its stop) when the segment's I1
  is off the key's axis (|e31| >= ``controller.aligned_tol_px``).

Routes take the planar-motion epipoles (``vision.estimator = "auto"``, ``epivs_mj.planar``): the
8-point F of a forward pair through a 56 deg lens confuses a turn with a sideways step, and with
0.5 px of corner noise its epipoles are hundreds of px off along a straight of the route room.
The law's step 2 does not serve the keys of a straight: consecutive keys lie on each other's
optical axis, where e12 = e13 all along and depth is not observable from the epipoles (the aligned
start of the design notes); the image zoom, an average over every matched corner, measures it.

A key whose image cannot be matched with the current view ends the run with
``stop_reason = "lost_key"`` and the key's index in the message.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .controller import D_MIN, Command, EpipolarSMC, Gains
from .geometry import Pose, wrap_angle
from .laws.becerra2011 import measured
from .measures import Needs
from .sensing import Reading

#: The approach steers toward a key's position (``route.steer = "epipole"``) while zoom23 is
#: below minus this (the key about a tenth of the scene's depth away, or farther).
NEAR_ZOOM = 0.04

#: A key taken where the robot stands (no parallax) is reached once the turn to its view is within
#: this (deg).
AT_KEY_DEG = 1.0

#: The teach's control rate (Hz), whatever the repeat's: the same waypoints give the same keys.
TEACH_RATE_HZ = 10.0

#: The teach's driver (``Pursuit``): look-ahead (m), tolerance of a leg's end (m), turn rate on
#: the spot (rad/s) and the heading tolerance that ends a turn (deg).
LOOKAHEAD_M = 0.4
END_TOL_M = 0.02
TURN_RATE = 0.8
TURN_TOL_DEG = 0.5


class Key(NamedTuple):
    """One key of a route: its index, true pose (scene frame), image (RGB, or None), and the
    path the teach drove to it from the key before (or the start), as its odometry measured it."""

    index: int
    pose: Pose
    image: np.ndarray | None = None
    odometry_m: float = math.nan


class Route(NamedTuple):
    """A taught route: the start pose, the keys, and the taught path (N, 3) x, z, phi."""

    start: Pose
    keys: tuple[Key, ...]
    path: np.ndarray


# --- geometry of paths ----------------------------------------------------------------------


def heading_along(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Heading phi of a robot driving from a to b: (-sin phi, cos phi) along b - a (eq. 2)."""
    return math.atan2(-(b[0] - a[0]), b[1] - a[1])



def distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (m) of each point (N, 2) to the polyline ``path`` (M, 2)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    q = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(q) == 1:
        return np.linalg.norm(p - q[0], axis=1)
    a, b = q[:-1], q[1:]
    ab = b - a
    len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("nij,ij->ni", p[:, None, :] - a[None], ab) / len2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(p[:, None, :] - nearest, axis=2), axis=1)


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


# --- teach ----------------------------------------------------------------------------------


def teach(scn, images: bool, out: Path | None = None) -> Route:
    """Drive ``scn.route.waypoints`` on the scenario's plant and take the keys (the module's rule);
    with ``images`` (mujoco plant), each key's onboard image too. With ``out``, write the route
    there (``write``). The robot starts on the first waypoint facing the second."""
    from .loop import make_plant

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


def _pose_dict(p: Pose) -> dict:
    return {"x_m": p.x, "z_m": p.z, "phi_deg": math.degrees(wrap_angle(p.phi))}


def _pose_of(d: dict) -> Pose:
    return Pose(float(d["x_m"]), float(d["z_m"]), math.radians(float(d["phi_deg"])))


def write(route: Route, folder: Path, scn=None) -> Path:
    """``folder/keys.json`` (start, one entry per key: index, image file, true pose as x_m, z_m,
    phi_deg, kept for evaluation only; the taught path) and ``folder/key_NNN.png``."""
    import cv2

    from . import record

    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for k in route.keys:
        name = ""
        if k.image is not None:
            name = f"key_{k.index:03d}.png"
            if not cv2.imwrite(str(folder / name), cv2.cvtColor(k.image, cv2.COLOR_RGB2BGR)):
                raise OSError(f"cannot write {folder / name}")
        entries.append({"index": k.index, "image": name, **_pose_dict(k.pose),
                        "odometry_m": k.odometry_m})
    doc = {"start": _pose_dict(route.start), "keys": entries,
           "path": [[float(p[0]), float(p[1])] for p in route.path]}
    if scn is not None:
        doc["scene"] = scn.scene
        doc["key_spacing_m"] = scn.route.key_spacing_m
        doc["key_turn_deg"] = scn.route.key_turn_deg
        doc["camera"] = {"width": scn.camera.width, "height": scn.camera.height,
                         "focal_mm": scn.camera.focal_mm, "pixel_um": scn.camera.pixel_um}
    record.write_json(folder / "keys.json", doc)
    return folder / "keys.json"


class RouteError(ValueError):
    """A keys folder that cannot be used (one line for the user)."""


class TeachError(RuntimeError):
    """A teach that could not drive its waypoints (the run's ``stop_reason = "teach_failed"``)."""


def load(folder: str | Path, images: bool) -> Route:
    """The route of ``folder/keys.json`` (with the key images when ``images``)."""
    import cv2

    folder = Path(folder)
    try:
        doc = json.loads((folder / "keys.json").read_text())
        keys = []
        for i, e in enumerate(doc["keys"]):
            img = None
            if images:
                if not e.get("image"):
                    raise RouteError(f"{folder}/keys.json: key {i} has no image (taught without "
                                     "rendering); teach it again with sensing = 'rendered'")
                bgr = cv2.imread(str(folder / e["image"]), cv2.IMREAD_COLOR)
                if bgr is None:
                    raise RouteError(f"{folder / e['image']}: missing or not an image")
                img = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            odo = e.get("odometry_m")
            keys.append(Key(int(e.get("index", i)), _pose_of(e), img,
                            float(odo) if odo is not None else math.nan))
        path = np.array([[p[0], p[1], 0.0] for p in doc.get("path", [])]).reshape(-1, 3)
        start = _pose_of(doc["start"])
    except FileNotFoundError:
        raise RouteError(f"{folder}: no keys.json (write one with `epivs-mj teach`)") from None
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as exc:
        if isinstance(exc, RouteError):
            raise
        raise RouteError(f"{folder}/keys.json: malformed ({type(exc).__name__}: {exc})") from None
    if not keys:
        raise RouteError(f"{folder}/keys.json: no keys")
    return Route(start, tuple(keys), path)


def blanked(key: Key) -> Key:
    """``key`` with its view hidden (``faults.hidden_key``, rendered sensing): a uniform grey
    image, which shares no corner with any view."""
    img = np.full_like(key.image, 128) if key.image is not None else None
    return key._replace(image=img)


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


def path_length(path: np.ndarray) -> float:
    """Length (m) of a path (N, >= 2) of x, z rows."""
    p = np.asarray(path, dtype=float)[:, :2]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


# --- repeat ---------------------------------------------------------------------------------


class RouteLaw:
    """The route's rule, key by key (the module's docstring); ``begin`` each segment, then one
    call per period. ``reached`` turns true in the period a key but the last is reached (the last
    key's arrival is the command's ``stop``)."""

    needs = Needs(scale=True)
    retreats = False

    def __init__(self, gains: Gains, spec):
        self.spec = spec
        self.gains = replace(gains, d23_m=spec.key_spacing_m, d12_m=spec.key_spacing_m)
        self.seg_gains = replace(self.gains, T_s=spec.segment_T_s)
        self.smc = EpipolarSMC(self.seg_gains)
        self.phase = "approach"
        self.last = False
        self.reached = False
        self._t0 = 0.0
        self._still = 0
        self._cmd = Command(0.0, 0.0, 0.0, 0.0, 2, "hold", 0.0, 0.0)

    def begin(self, t: float, e13: float, e31: float, first: Reading, last: bool,
              odometry_m: float = math.nan) -> None:
        """Start a segment at time ``t`` toward a key (``last``: the route's last key;
        ``odometry_m``: how far the teach drove to it from the key before)."""
        sp = self.spec
        known = math.isfinite(odometry_m) and odometry_m >= 0.0
        d = max(odometry_m, D_MIN) if known else sp.key_spacing_m
        self.gains = replace(self.gains, d23_m=d, d12_m=d)
        self.seg_gains = replace(self.seg_gains, d23_m=d, d12_m=d)
        g = self.gains
        self.last, self.reached, self._t0, self._still = last, False, t, 0
        if not (math.isfinite(e13) and math.isfinite(e31)) or first.no_parallax23:
            self.phase = "at_key"  # the key was taken where the robot stands: a turn is left
            return
        if last and self.spec.final == "law" and abs(e31) >= g.aligned_tol_px:
            self.smc = EpipolarSMC(g)
            self.smc.reset(e13, e31, first.e23, first.e32)
            self.phase = "law"
            return
        on_axis = math.isfinite(first.e32) and abs(math.degrees(math.atan(
            first.e32 / g.alpha_e))) <= self.spec.axis_deg  # a heading offset: the turn's job
        near = known and odometry_m < sp.step1_min_m  # a key of a turn: the epipoles of so short
        if on_axis or near:  # a baseline jump about, and the turn and the approach serve
            self.phase = self._after_step1(first)
        else:
            self.smc = EpipolarSMC(self.seg_gains)
            self.smc.reset(e13, e31, first.e23, first.e32, check=False)
            self.phase = "step1"

    def reset(self, e13: float, e31: float, first: Reading) -> None:
        """``laws.Law.reset``: a one-key route from time 0."""
        self.begin(0.0, e13, e31, first, last=True)

    def _angle(self, r: Reading) -> float:
        """atan(shift23 / alpha) (deg): how far the key's view is turned from the current one."""
        return math.degrees(math.atan(r.shift23 / self.gains.alpha_e)) if math.isfinite(
            r.shift23) else 0.0

    def _after_step1(self, r: Reading) -> str:
        return "turn" if abs(self._angle(r)) > self.spec.turn_deg else "approach"

    def _hold(self) -> Command:
        self._cmd = self._cmd._replace(v=self._cmd.v * self.gains.hold_decay,
                                       w=self._cmd.w * self.gains.hold_decay, mode="hold")
        return self._cmd

    def __call__(self, t: float, r: Reading) -> Command:
        if self.phase == "law":
            return self.smc(t - self._t0, measured(r))
        if self.phase == "step1":
            if not (math.isfinite(r.e23) and math.isfinite(r.e32)):
                if not r.no_parallax23:
                    return self._hold()
                self.phase = "at_key"  # at the key's position: the turn is left
            else:
                cmd = self.smc(t - self._t0, measured(r))
                ended = cmd.mode == "hold" and t - self._t0 >= self.seg_gains.T_s
                if self.smc.step == 1 and not ended:  # (past T the law waits for e12: not here)
                    self._cmd = cmd
                    return cmd
                self.phase = self._after_step1(r)  # step 1 done (T, or I2-I3 without parallax)
        sp, g = self.spec, self.gains
        if not (math.isfinite(r.zoom23) and math.isfinite(r.shift23)):
            return self._hold()
        angle = self._angle(r)
        w = -sp.k_heading * math.radians(angle)
        if self.phase == "turn" and abs(angle) <= 0.5 * sp.turn_deg:
            self.phase = "approach"
        if self.phase == "approach" and r.no_parallax23 and not self.last:
            self.phase = "at_key"  # where the key was taken: only its turn is left
        if self.phase == "at_key":  # turn on the spot all the way to the key's view
            if abs(angle) > AT_KEY_DEG:
                self._cmd = Command(0.0, max(-g.w_max, min(g.w_max, w)), 0.0, w, 2, "turn", 0.0, 0.0)
                return self._cmd
            if not self.last:
                self.reached = True
                self._cmd = Command(0.0, 0.0, 0.0, 0.0, 2, "turn", 0.0, 0.0)
                return self._cmd
            self.phase = "approach"
        if (self.phase == "approach" and sp.steer == "epipole" and math.isfinite(r.e23)
                and r.zoom23 < -NEAR_ZOOM):
            w = -sp.k_heading * math.atan(r.e23 / g.alpha_e)
        if self.last:
            done = abs(r.zoom23) < sp.stop_scale and abs(angle) < sp.stop_deg
            self._still = self._still + 1 if done else 0
            if self._still >= g.stop_periods:
                return Command(0.0, 0.0, 0.0, 0.0, 2, "stop", 0.0, 0.0, stop=True)
        elif self.phase == "approach" and r.zoom23 > -sp.switch_scale:
            if abs(angle) <= AT_KEY_DEG:
                self.reached = True
            else:  # at the key's depth: turn to its view, so the next key's view overlaps as taught
                self.phase = "at_key"
                return self(t, r)
        v = 0.0 if self.phase == "turn" else sp.approach_mps * max(
            -1.0, min(1.0, -r.zoom23 / sp.approach_scale))
        cmd = Command(max(-g.v_max, min(g.v_max, v)), max(-g.w_max, min(g.w_max, w)), v, w, 2,
                      self.phase, 0.0, 0.0)
        self._cmd = cmd
        return cmd
