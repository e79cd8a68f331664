"""The loop: owns the clock, runs sensing -> controller -> latency queue -> plant, records.

One control period: measure the epipoles from the current image, compute (v, w), queue it to take
effect ``latency_s`` later, advance the plant a whole number of timesteps. Every period is one row
of ``log.csv``; a last row holds the final state. The run ends with a named ``stop_reason``:
``converged`` (the law's stop condition |e12 - e13| < stop_px), ``timeout``, ``aligned_start``,
``too_few_features``, ``degenerate_geometry``, ``invalid_epipole``, ``left_workspace``,
``physics_warning``, ``diverged`` (moving away from the target, ``limits.diverge_*``),
``interrupted``, ``error``, ``lost_key`` and ``teach_failed`` (route runs), or
``stopped_short`` (the law's stop condition met while the current image is still far from the
target image, see ``controller.stop_image_px``).

A scenario with a ``[route]`` repeats a taught route key by key (``epivs_mj.route``): the target
of each period is the current key (the guards measure from it), log.csv gains a ``key`` column,
``converged`` means the last key's stop, and a key that cannot be matched ends the run with
``lost_key``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import record
from .controller import AlignedStartError, Gains
from .faults import Occlusion, jittered_latency
from .geometry import Pose, wrap_angle
from .laws import make_law, needs_of
from .plant import Plant
from .route import Route, RouteError, RouteLaw, TeachError, aim, distance_to_path, path_length
from .route import for_scenario as route_of
from .scenario import Scenario, dumps, estimator_of
from .sensing import ExactSensing, PointsSensing, Reading, Sensing, SensingFailure, paper_points

if TYPE_CHECKING:
    from .render_worker import RenderWorker

#: Consecutive periods without a usable epipole before the run stops with ``invalid_epipole``.
MAX_HOLD_S = 1.0


def gains_of(scn: Scenario) -> Gains:
    """The law's settings of ``[controller]``, with every ``"auto"`` resolved for the scenario's
    control rate and latency (``controller.Gains.resolved``)."""
    return scn.controller.resolved(scn.camera.rate_hz, scn.camera.latency_s)


def make_plant(scn: Scenario) -> Plant:
    """The plant the scenario names."""
    if scn.plant == "kinematic":
        from .plant import KinematicPlant

        return KinematicPlant(scn.sim.timestep_s)
    from .plant_mujoco import MujocoPlant

    return MujocoPlant(scn.camera.camera, timestep=scn.sim.timestep_s,
                       wheel_friction_scale=scn.faults.wheel_friction_scale, scene=scn.scene)


def point_cloud(scn: Scenario) -> np.ndarray:
    """The 3D points of ``sensing = "points"``: the paper's cloud or the MuJoCo scene's corners."""
    cloud = scn.points.cloud
    if cloud == "auto":
        cloud = "patterns" if scn.plant == "mujoco" or scn.route.active else "paper"
    if cloud == "paper":
        return paper_points()
    from .patterns import layout, pattern_corners

    return pattern_corners(layout(scn.scene))


def make_sensing(scn: Scenario, plant: Plant, rng: np.random.Generator,
                 worker: RenderWorker | None | str = "auto") -> Sensing:
    """The sensing the scenario names; a rendered one with ``worker`` (``"auto"``: started here,
    ``render_worker.for_scenario``), which it owns from now on."""
    cam = scn.camera.camera
    if scn.sensing == "exact":
        want = scn.controller.stop_image_px > 0.0 or needs_of(scn).scale or scn.route.active
        points = point_cloud(scn) if want else None
        return ExactSensing(cam, scn.camera.noise_px, rng, points)
    if scn.sensing == "points":
        est = estimator_of(scn) if scn.vision.estimator in ("auto", "planar") else "8point"
        return PointsSensing(cam, point_cloud(scn), scn.camera.noise_px, rng, method=est,
                             alpha_e=scn.controller.alpha_e)
    if worker == "auto":
        worker = _render_worker(scn)  # first: it starts while the vision imports
    try:
        from .rendered import RenderedSensing

        return RenderedSensing(scn, plant, rng, worker)
    except BaseException:
        if worker is not None:
            worker.close()
        raise


def _render_worker(scn: Scenario) -> RenderWorker | None | str:
    """A rendered scenario's render worker (``render_worker.for_scenario``, started now), else
    ``"auto"`` (``make_sensing`` decides)."""
    if scn.sensing != "rendered":
        return "auto"
    from .render_worker import for_scenario

    return for_scenario(scn, scn.sim.timestep_s)


def _advance(plant: Plant, pending: deque[tuple[int, float, float]], k: int, end: int) -> int:
    """Step the plant from step ``k`` to ``end``, applying the queued (due, v, w) commands as
    they fall due (popped from ``pending``); returns ``end``."""
    while k < end:
        while pending and pending[0][0] <= k:
            _, v, w = pending.popleft()
            plant.set_command(v, w)
        nxt = min(end, pending[0][0]) if pending else end
        plant.step(nxt - k)
        k = nxt
    return k


def divergence(dist: float, start_dist: float, closest: float, limits) -> str:
    """Why the run is moving away from the target ('' while it is not): past
    ``limits.diverge_ratio`` times the start distance, or ``limits.diverge_rise_m`` back from the
    closest it came (true poses: a guard of the simulation, not something the law sees)."""
    if limits.diverge_ratio > 0.0 and dist > limits.diverge_ratio * start_dist:
        return (f"{dist:.2f} m from the target, more than limits.diverge_ratio = "
                f"{limits.diverge_ratio:g} times the start distance {start_dist:.2f} m")
    if limits.diverge_rise_m > 0.0 and dist - closest > limits.diverge_rise_m:
        return (f"{dist:.2f} m from the target after coming to {closest:.2f} m: backed away more than "
                f"limits.diverge_rise_m = {limits.diverge_rise_m:g} m")
    return ""



class Run:
    """One run of a scenario; ``execute`` returns the metrics and leaves files in ``out_dir``."""

    def __init__(self, scn: Scenario, out_dir: Path, *, should_stop: Callable[[], bool] | None = None,
                 progress: Callable[[float], None] | None = None, video: Path | None = None,
                 video_fps: float | None = None):
        self.scn = scn
        self.out = Path(out_dir)
        self.should_stop = should_stop or (lambda: False)
        self.progress = progress
        self.video_path, self.video_fps = video, video_fps  # epivs_mj.video.RunVideo, if wanted
        self.video = None
        self.sensing: Sensing | None = None
        self._worker: RenderWorker | None | str = "auto"
        self.rows = 0

    def execute(self) -> dict:
        scn = self.scn
        wall0 = time.perf_counter()
        self.out.mkdir(parents=True, exist_ok=True)
        record.write_atomic(self.out / "scenario.toml", dumps(scn))
        columns = record.COLUMNS + (("key",) if scn.route.active else ())
        log = record.LogWriter(self.out / "log.csv", columns)
        self._timing = record.LogWriter(self.out / "timing.csv", record.TIMING_COLUMNS)
        stats = _Stats()
        plant = None
        reason, message = "error", ""
        try:
            # a rendered run's render worker first: its start (~0.6 s) is what the first period
            # waits for, and it goes on while this process builds the plant and imports the vision
            self._worker = _render_worker(scn)
            rng = np.random.default_rng(scn.seed)
            plant = make_plant(scn)
            reason, message = self._loop(plant, rng, log, stats)
        except SensingFailure as exc:
            reason, message = exc.reason, str(exc)
        except AlignedStartError as exc:
            reason, message = "aligned_start", str(exc)
        except RouteError as exc:
            reason, message = "error", str(exc)
        except TeachError as exc:
            reason, message = "teach_failed", str(exc)
        except Exception as exc:  # noqa: BLE001 - a run never ends in a traceback; say what happened
            first = (str(exc).strip().splitlines() or [""])[0]  # one line (OpenCV's span several)
            reason, message = "error", f"{type(exc).__name__}: {first}"
        finally:
            if plant is not None and self.rows > 0:
                self._final_row(log, plant, stats)
            log.close()
            self._timing.close()
            if self.video is not None:  # however the run ended: the frames so far, a finished file
                self.video.close(f"{reason}: {message}")
            if hasattr(self.sensing, "close"):  # a render worker, when there is one
                self.sensing.close()
            elif self._worker not in (None, "auto"):  # the run ended before its sensing took it
                self._worker.close()
            if plant is not None:
                plant.close()
        metrics = stats.metrics(scn, reason, message, time.perf_counter() - wall0)
        record.write_json(self.out / "metrics.json", metrics)
        return metrics

    def _loop(self, plant: Plant, rng: np.random.Generator, log: record.LogWriter,
              stats: _Stats) -> tuple[str, str]:
        scn = self.scn
        dt = plant.timestep
        period = round(1.0 / (scn.camera.rate_hz * dt))
        lat = round(scn.camera.latency_s / dt)
        n_end = round(scn.duration_s / dt)
        max_hold = max(1, round(MAX_HOLD_S * scn.camera.rate_hz))

        route = self.route = route_of(scn, self.out / "keys") if scn.route.active else None
        stats.route = route
        start = route.start if route is not None else scn.start.pose
        target = route.keys[0].pose if route is not None else Pose(0.0, 0.0, 0.0)
        stats.target = target
        plant.reset(start)
        stats.pose = start
        stats.travel(start)
        sensing = self.sensing = make_sensing(scn, plant, rng, self._worker)
        f = scn.faults
        occ = Occlusion(f.occlusion_box, f.occlusion_window_s, scn.camera.width, scn.camera.height)
        sensing.occlusion = plant.occlusion = None if occ.empty else occ
        if self.video_path is not None:
            from .video import RunVideo

            self.video = RunVideo(self.video_path, self.video_fps or scn.camera.rate_hz,
                                  scn.camera.camera, start, plant, sensing)
            if route is not None:
                self.video.aim(route.keys[0])
        frng = np.random.default_rng([scn.seed, 1])  # faults draw apart from the image noise
        jitter = round(f.latency_jitter_s / dt)
        ctrl = make_law(scn) if route is None else RouteLaw(gains_of(scn), scn.route)
        sensing.needs = ctrl.needs
        if route is not None:
            aim(sensing, route.keys[0])
        try:
            e13, e31 = sensing.start(start)
        except SensingFailure as exc:
            if route is None or exc.reason != "too_few_features":
                raise
            raise SensingFailure("lost_key", f"key 0: {exc}") from None
        stats.e13, stats.e31 = e13, e31
        reading = sensing.measure(start)
        if route is not None:
            ctrl.begin(0.0, e13, e31, reading, last=len(route.keys) == 1,
                       odometry_m=route.keys[0].odometry_m)
        else:
            ctrl.reset(e13, e31, reading)
        retreats = getattr(ctrl, "retreats", False)
        key = 0  # the route's current key

        start_dist = closest = math.hypot(start.x - target.x, start.z - target.z)
        if route is not None:
            start_dist = max(start_dist, scn.route.key_spacing_m)
        # With a latency of a period or more, frame k + 1 depends only on commands already queued
        # at t_k: the sensing may render it while it measures frame k (``RenderedSensing.ahead``).
        ahead = getattr(sensing, "ahead", None) if lat >= period else None
        pending: deque[tuple[int, float, float]] = deque()
        k = 0  # plant steps since the start
        holds = 0
        due_last = 0
        while True:
            t = k * dt
            occ.update(t)
            if ahead is not None:  # the next frame's state is known: the commands are queued
                with plant.rewound():
                    queued = deque(pending)
                    _advance(plant, queued, k, k + period)
                    ahead(plant.qpos())
                applied = len(pending) - len(queued)
            if k > 0:
                if f.drop_prob > 0.0 and frng.random() < f.drop_prob:
                    reading = Reading(problem="frame dropped")
                else:
                    sensing.needs = ctrl.needs  # a law may ask for more in one step than another
                    reading = sensing.measure(plant.pose())
            c0 = time.perf_counter()
            cmd = ctrl(t, reading)
            while route is not None and ctrl.reached:  # on to the next key, without stopping
                stats.reached(key, t)
                key += 1
                target = stats.target = route.keys[key].pose
                stats.key = key
                if self.video is not None:
                    self.video.aim(route.keys[key])
                e13, e31, reading = sensing.retarget(route.keys[key])  # may end it: lost_key
                ctrl.begin(t, e13, e31, reading, last=key == len(route.keys) - 1,
                           odometry_m=route.keys[key].odometry_m)
                cmd = ctrl(t, reading)
                start_dist = max(math.hypot(plant.pose().x - target.x, plant.pose().z - target.z),
                                 scn.route.key_spacing_m)
                closest = start_dist
            stats.key = key
            control_ms = (time.perf_counter() - c0) * 1e3
            if cmd.store_aligned:
                sensing.store_aligned()
                stats.t_step2 = t
            self._row(log, t, plant, cmd, reading, e13, e31, control_ms, stats)
            if self.video is not None:
                self.video.record(t, plant.pose(), cmd, reading)
            if cmd.mode == "depth_e22ar" and stats.t_e22ar is None:
                stats.t_e22ar = t
            if cmd.stop:
                lim = scn.controller.stop_image_px
                match = sensing.target_match_px() if lim > 0.0 else math.nan
                if math.isfinite(match) and match > lim:
                    return ("stopped_short", f"the law's stop condition holds, but the current image "
                            f"is {match:.1f} px RMS from the target image "
                            f"(> controller.stop_image_px = {lim:g})")
                law = scn.controller.law
                if route is not None:
                    stats.reached(key, t)
                    return "converged", f"the last of {len(route.keys)} keys reached"
                return "converged", ("|e12 - e13| below controller.stop_px" if law == "becerra2011"
                                     else f"the stop condition of controller.law = {law} holds")
            holds = holds + 1 if cmd.mode == "hold" else 0
            if holds >= max_hold:
                if route is not None and "I2-I3" in reading.problem:
                    return "lost_key", f"key {key}: {reading.problem}"
                lost = "too few" in reading.problem
                return ("lost_features" if lost else "invalid_epipole",
                        reading.problem or "no usable epipole for a second")
            if k >= n_end:
                return "timeout", f"duration_s = {scn.duration_s:g} s reached"
            if self.should_stop():
                return "interrupted", "stopped by a signal"
            due_last = max(due_last, k + jittered_latency(lat, jitter, frng))  # never overtakes
            pending.append((due_last, cmd.v, cmd.w))
            if ahead is not None:  # the period was stepped above: this command falls due after it
                for _ in range(applied):
                    pending.popleft()
                plant.resume_ahead()
                k += period
            else:
                k = _advance(plant, pending, k, k + period)
            pose = plant.pose()
            stats.pose = pose
            stats.travel(pose)
            stats.sim_time = k * dt
            warn = plant.warning()
            if warn:
                return "physics_warning", warn
            dist = math.hypot(pose.x - target.x, pose.z - target.z)
            if dist > scn.limits.max_distance_m:
                return "left_workspace", f"more than {scn.limits.max_distance_m:g} m from the target"
            closest = min(closest, dist)
            diverged = "" if retreats else divergence(dist, start_dist, closest, scn.limits)
            if diverged:
                return "diverged", diverged
            if self.progress is not None:
                self.progress(k * dt)

    def _row(self, log: record.LogWriter, t: float, plant: Plant, cmd, reading, e13: float,
             e31: float, control_ms: float, stats: _Stats) -> None:
        pose = plant.pose()
        wl_c, wr_c, wl, wr = plant.wheel_speeds()
        stats.add(cmd)
        stats.matched(reading)
        log.write({
            "t": t, "x": pose.x, "z": pose.z, "phi": pose.phi, "v": cmd.v, "w": cmd.w,
            "v_raw": cmd.v_raw, "w_raw": cmd.w_raw, "step": cmd.step, "mode": cmd.mode,
            "e13": e13, "e31": e31, "e23": reading.e23, "e32": reading.e32, "e12": reading.e12,
            "e21": reading.e21, "e22ar": reading.e22ar, "e2ar2": reading.e2ar2,
            "e23_ref": cmd.e23_ref, "e32_ref": cmd.e32_ref,
            "wl_cmd": wl_c, "wr_cmd": wr_c, "wl": wl, "wr": wr, "key": stats.key,
            "n12": reading.n12, "n23": reading.n23, "n22ar": reading.n22ar,
            "inliers12": reading.inliers12, "inliers23": reading.inliers23,
            "inliers22ar": reading.inliers22ar, "match23_px": reading.match23_px,
        })
        self._timing.write({"t": t, "render_ms": reading.render_ms, "track_ms": reading.track_ms,
                            "estimate_ms": reading.estimate_ms, "control_ms": control_ms})
        self.rows += 1
        stats.pose = pose
        stats.sim_time = t


    def _final_row(self, log: record.LogWriter, plant: Plant, stats: _Stats) -> None:
        """The last row of log.csv: the state the run ended in."""
        pose = plant.pose()
        wl_c, wr_c, wl, wr = plant.wheel_speeds()
        log.write({"t": stats.sim_time, "x": pose.x, "z": pose.z, "phi": pose.phi, "mode": "final",
                   "wl_cmd": wl_c, "wr_cmd": wr_c, "wl": wl, "wr": wr})
        stats.pose = pose


class _Stats:
    """Running figures for metrics.json."""

    def __init__(self) -> None:
        self.pose = Pose(math.nan, math.nan, math.nan)
        self.sim_time = 0.0
        self.steps = 0
        self.max_v = self.max_w = self.max_v_raw = self.max_w_raw = 0.0
        self.saturated = 0
        self.tv_w = 0.0
        self._w_prev: float | None = None
        self.e13 = self.e31 = math.nan
        self.t_step2: float | None = None
        self.t_e22ar: float | None = None
        self.path = self.reverse = 0.0
        self._last_pose: Pose | None = None
        self.min_matches: int | None = None
        self.target = Pose(0.0, 0.0, 0.0)  # the current target: C3, or the route's current key
        self.route: Route | None = None
        self.key = 0
        self.reached_at: list[tuple[int, float]] = []  # (key, t) as each key is reached
        self.driven: list[tuple[float, float]] = []

    def reached(self, key: int, t: float) -> None:
        """Key ``key`` of the route reached at time ``t``."""
        self.reached_at.append((key, t))

    def travel(self, pose: Pose) -> None:
        """Add the chord from the last pose to ``pose`` (sampled once per control period) to the path
        length, and to the reverse distance when it points backwards: its component along the
        heading halfway between the two poses (for a unicycle arc, the chord's own direction) is
        negative."""
        last, self._last_pose = self._last_pose, pose
        if self.route is not None:
            self.driven.append((pose.x, pose.z))
        if last is None:
            return
        dx, dz = pose.x - last.x, pose.z - last.z
        step = math.hypot(dx, dz)
        self.path += step
        mid = last.phi + 0.5 * wrap_angle(pose.phi - last.phi)
        if -math.sin(mid) * dx + math.cos(mid) * dz < 0.0:
            self.reverse += step

    def matched(self, reading: Reading) -> None:
        """Keep the fewest I2-I3 correspondences of any period that had an image."""
        if reading.problem == "frame dropped":
            return
        n = int(reading.n23)
        self.min_matches = n if self.min_matches is None else min(self.min_matches, n)

    def add(self, cmd) -> None:
        self.steps += 1
        self.max_v = max(self.max_v, abs(cmd.v))
        self.max_w = max(self.max_w, abs(cmd.w))
        self.max_v_raw = max(self.max_v_raw, abs(cmd.v_raw))
        self.max_w_raw = max(self.max_w_raw, abs(cmd.w_raw))
        self.saturated += cmd.v != cmd.v_raw or cmd.w != cmd.w_raw
        if self._w_prev is not None:
            self.tv_w += abs(cmd.w - self._w_prev)
        self._w_prev = cmd.w

    def metrics(self, scn: Scenario, reason: str, message: str, wall: float) -> dict:
        p = self.pose
        goal = self.route.keys[-1].pose if self.route is not None else self.target
        pos = math.hypot(p.x - goal.x, p.z - goal.z)
        head = abs(math.degrees(wrap_angle(p.phi - goal.phi)))
        d0 = math.hypot(scn.start.x, scn.start.z) if self.route is None else path_length(
            self.route.path)
        out = {
            "name": scn.name,
            "law": scn.controller.law,
            "converged": reason == "converged",
            "stop_reason": reason,
            "message": message,
            "goal_reached": bool(pos <= scn.goal.position_m and head <= scn.goal.heading_deg),
            "final_error": {"position_m": pos, "heading_deg": head},
            "final_pose": {"x_m": p.x, "z_m": p.z, "phi_deg": math.degrees(p.phi)},
            "sim_time_s": self.sim_time,
            "wall_time_s": wall,
            "steps": self.steps,
            "max_abs_v": self.max_v,
            "max_abs_w": self.max_w,
            "max_abs_v_unsaturated": self.max_v_raw,
            "max_abs_w_unsaturated": self.max_w_raw,
            "saturated_periods": self.saturated,
            "w_total_variation": self.tv_w,
            "e13": self.e13,
            "e31": self.e31,
            "t_step2_s": self.t_step2,
            "t_e22ar_s": self.t_e22ar,
            "path_length_m": self.path,
            "path_ratio": self.path / d0 if d0 > 0.0 else None,
            "reverse_m": self.reverse,
            # exact sensing matches no points: no count to report
            "min_target_matches": None if scn.sensing == "exact" else self.min_matches,
            "seed": scn.seed,
            "sensing": scn.sensing,
            "plant": scn.plant,
        }
        if self.route is not None:
            r = self.route
            dev = distance_to_path(np.array(self.driven), r.path[:, :2]) if self.driven and len(
                r.path) else np.array([math.nan])
            out["route"] = {
                "keys_total": len(r.keys),
                "keys_reached": len(self.reached_at),
                "max_deviation_m": float(np.max(dev)),
                "length_m": path_length(r.path),
                "key": self.key,
                "reached_s": [t for _, t in self.reached_at],
                "start": {"x_m": r.start.x, "z_m": r.start.z, "phi_deg": math.degrees(r.start.phi)},
            }
        return out


def run(scn: Scenario, out_dir: Path | str, **kw) -> dict:
    """Run ``scn`` and write ``log.csv``, ``metrics.json`` and ``scenario.toml`` in ``out_dir``."""
    return Run(scn, Path(out_dir), **kw).execute()
