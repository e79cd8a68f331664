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

A scenario with a ``[route]`` repeats a taught route key by key (``epivs_mj.route.teach``): the target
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

from epivs_mj.config.keys import RouteError
from epivs_mj.config.scenario import Scenario, dumps, gains_of
from epivs_mj.geometry import Pose
from epivs_mj.laws import make_law, needs_of
from epivs_mj.laws.route import RouteLaw
from epivs_mj.laws.smc import AlignedStartError
from epivs_mj.outputs import record
from epivs_mj.route.teach import TeachError, aim
from epivs_mj.route.teach import for_scenario as route_of
from epivs_mj.run.faults import Occlusion, jittered_latency
from epivs_mj.run.stats import Stats
from epivs_mj.sensing.factory import make_sensing, render_worker_of
from epivs_mj.sensing.reading import Reading, Sensing, SensingFailure
from epivs_mj.world.plant import Plant
from epivs_mj.world.plants import make_plant

if TYPE_CHECKING:
    from epivs_mj.world.render_worker import RenderWorker

#: Consecutive periods without a usable epipole before the run stops with ``invalid_epipole``.
MAX_HOLD_S = 1.0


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
        self.video_path, self.video_fps = video, video_fps  # epivs_mj.outputs.video.RunVideo, if wanted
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
        stats = Stats()
        plant = None
        reason, message = "error", ""
        try:
            # a rendered run's render worker first: its start (~0.6 s) is what the first period
            # waits for, and it goes on while this process builds the plant and imports the vision
            self._worker = render_worker_of(scn)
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
              stats: Stats) -> tuple[str, str]:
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
        sensing = self.sensing = make_sensing(scn, plant, rng, self._worker, needs_of(scn))
        f = scn.faults
        occ = Occlusion(f.occlusion_box, f.occlusion_window_s, scn.camera.width, scn.camera.height)
        sensing.occlusion = plant.occlusion = None if occ.empty else occ
        if self.video_path is not None:
            from epivs_mj.outputs.video import RunVideo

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
             e31: float, control_ms: float, stats: Stats) -> None:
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


    def _final_row(self, log: record.LogWriter, plant: Plant, stats: Stats) -> None:
        """The last row of log.csv: the state the run ended in."""
        pose = plant.pose()
        wl_c, wr_c, wl, wr = plant.wheel_speeds()
        log.write({"t": stats.sim_time, "x": pose.x, "z": pose.z, "phi": pose.phi, "mode": "final",
                   "wl_cmd": wl_c, "wr_cmd": wr_c, "wl": wl, "wr": wr})
        stats.pose = pose


def run(scn: Scenario, out_dir: Path | str, **kw) -> dict:
    """Run ``scn`` and write ``log.csv``, ``metrics.json`` and ``scenario.toml`` in ``out_dir``."""
    return Run(scn, Path(out_dir), **kw).execute()
