"""The loop: owns the clock, runs sensing -> controller -> latency queue -> plant, records.

One control period: measure the epipoles from the current image, compute (v, w), queue it to take
effect ``latency_s`` later, advance the plant a whole number of timesteps. Every period is one row
of ``log.csv``; a last row holds the final state. The run ends with one of ``STOP_REASONS``:
``converged`` (the law's stop condition), ``timeout``, ``aligned_start``, ``too_few_features``,
``lost_features``, ``degenerate_geometry``, ``invalid_epipole``, ``left_workspace``,
``physics_warning``, ``diverged`` (moving away from the target, ``limits.diverge_*``),
``interrupted``, ``error``, ``lost_key`` and ``teach_failed`` (route runs),
``stopped_short`` (the law's stop condition met while the current image is still far from the
target image, see ``controller.stop_image_px``), ``target_not_found`` (a search turn,
``run.search``, saw no view of the target in a whole turn), or ``write_failed`` (log.csv or timing.csv could
not be written: a full disk, an I/O error; its message names the file and the error).

The loop drives a course (``epivs_mj.route.course``): its targets in order under its law. The
target of each period is the course's current one (the guards measure from it); the law says when
it is reached (a route's keys, one after another without stopping), how it stops and with what
message, whether it backs away by design, and what it needs of the sensing. The loop knows no law,
route or sensing by name: a period's problem is a ``sensing.reading.Problem``, a failure a
``Failure``.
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
from epivs_mj.config.scenario import Scenario, dumps
from epivs_mj.laws import needs_of
from epivs_mj.laws.command import Command
from epivs_mj.laws.law import Law
from epivs_mj.laws.smc import AlignedStartError
from epivs_mj.outputs import record
from epivs_mj.route.course import course_of, log_columns
from epivs_mj.route.teach import TeachError
from epivs_mj.run.faults import Occlusion
from epivs_mj.run.search import Search, duration_note, searches
from epivs_mj.run.state import RunState
from epivs_mj.run.stats import Stats
from epivs_mj.sensing.factory import make_sensing, render_worker_of
from epivs_mj.sensing.reading import Failure, Problem, Reading, Sensing, SensingFailure
from epivs_mj.world.plant import Plant
from epivs_mj.world.plants import make_plant

if TYPE_CHECKING:
    from epivs_mj.world.render_worker import RenderWorker

#: The start's failures after which a start that sees the target (too little of it) searches on.
SEARCHED = (Failure.TOO_FEW_FEATURES, Failure.DEGENERATE_GEOMETRY)

#: Every ``stop_reason`` a run can end with (docs/scenarios.md, "Stop reasons").
STOP_REASONS = ("converged", "timeout", "aligned_start", "too_few_features", "lost_features",
                "degenerate_geometry", "invalid_epipole", "left_workspace", "physics_warning",
                "diverged", "interrupted", "error", "lost_key", "teach_failed", "stopped_short",
                "write_failed", "worker_lost", "target_not_found")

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
    """One run of a scenario; ``execute`` returns the metrics and leaves files in ``out_dir``.

    What it builds can be handed in instead (a benchmark times them so, without patching):
    ``plant_factory`` makes the plant (``world.plants.make_plant``), ``log_writer`` the writer of
    log.csv and timing.csv (``outputs.record.LogWriter``), ``render_worker`` the render worker of a
    rendered run (``"auto"``: started here when the scenario wants one; the run closes it).
    """

    def __init__(self, scn: Scenario, out_dir: Path, *, should_stop: Callable[[], bool] | None = None,
                 progress: Callable[[float], None] | None = None, video: Path | None = None,
                 video_fps: float | None = None, plant_factory: Callable[[Scenario], Plant] = make_plant,
                 log_writer: type[record.LogWriter] = record.LogWriter,
                 render_worker: RenderWorker | None | str = "auto"):
        self.scn = scn
        self.plant_factory, self.log_writer, self._given_worker = plant_factory, log_writer, render_worker
        self.out = Path(out_dir)
        self.should_stop = should_stop or (lambda: False)
        self.progress = progress
        self.video_path, self.video_fps = video, video_fps  # epivs_mj.outputs.video.RunVideo, if wanted
        self.video = None
        self.unwritten: list[str] = []  # what the run could not write without failing (the video)
        self.metrics: dict | None = None
        self.sensing: Sensing | None = None
        self._law: Law | None = None
        self._worker: RenderWorker | None | str = "auto"
        self.rows = 0

    def execute(self) -> dict:
        """Run the scenario; its metrics (also ``self.metrics``, and metrics.json). ``record.WriteError``
        where scenario.toml, log.csv or timing.csv cannot be opened or metrics.json written; log.csv
        failing mid-run ends it ``write_failed``; a video not written is named in ``self.unwritten``."""
        scn = self.scn
        wall0 = time.perf_counter()
        try:
            log, self._timing = record.open_run(self.out, dumps(scn), record.COLUMNS + log_columns(scn),
                                                self.log_writer)
        except BaseException:
            if self._given_worker not in (None, "auto"):  # the run closes the worker it was given
                self._given_worker.close()
            raise
        stats = Stats()
        plant = None
        reason, message = "error", ""
        try:
            # a rendered run's render worker first: its start (~0.6 s) is what the first period
            # waits for, and it goes on while this process builds the plant and imports the vision
            given = self._given_worker
            self._worker = render_worker_of(scn) if given == "auto" else given
            rng = np.random.default_rng(scn.seed)
            plant = self.plant_factory(scn)
            reason, message = self._loop(plant, rng, log, stats)
        except record.WriteError as exc:  # log.csv, timing.csv, a route's keys: the disk refused
            reason, message = "write_failed", str(exc)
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
            final = plant is not None and self.rows > 0
            failed = record.close_all(lambda: final and self._final_row(log, plant, stats),
                                      log.close, self._timing.close)  # a failed writer is silent
            if failed is not None and reason != "write_failed":
                reason, message = "write_failed", f"{failed} (after the run ended: {reason})"
            if self.video is not None:  # however the run ended: the frames so far, a finished file
                failed = record.close_all(lambda: self.video.close(f"{reason}: {message}"))
                if failed is not None:  # not the run's outcome: said, not failed
                    self.unwritten.append(f"video not written: {failed.filename}: {failed.strerror}")
            if hasattr(self.sensing, "close"):  # a render worker, when there is one
                self.sensing.close()
            elif self._worker not in (None, "auto"):  # the run ended before its sensing took it
                self._worker.close()
            if plant is not None:
                plant.close()
        metrics = stats.metrics(scn, reason, message, time.perf_counter() - wall0)
        metrics["faults"] = self._faults()
        metrics["notes"] = stats.notes + (list(self._law.notes) if self._law is not None else [])
        self.metrics = metrics
        record.write_json(self.out / "metrics.json", metrics)
        return metrics

    def _faults(self) -> dict:
        """metrics.json's ``faults``: what went wrong in the machine during the run and was mended
        (``Sensing.incidents``: one line each, e.g. a render worker that died and was replaced)."""
        incidents = list(self.sensing.incidents) if self.sensing is not None else []
        restarts = self.sensing.worker_restarts if self.sensing is not None else 0
        return {"worker_restarts": restarts, "incidents": incidents}

    def _loop(self, plant: Plant, rng: np.random.Generator, log: record.LogWriter,
              stats: Stats) -> tuple[str, str]:
        """Start the course, then one control period after another until one ends the run."""
        run = self._start(plant, rng, stats)
        while True:
            stop = self._period(run, plant, log, stats) or self._advance(run, plant, stats)
            if stop:
                return stop

    def _start(self, plant: Plant, rng: np.random.Generator, stats: Stats) -> RunState:
        """Place the robot, take the start images (I3, I1, the first I2) and start the law toward
        the course's first target."""
        scn = self.scn
        course = stats.course = course_of(scn, self.out / "keys")
        start = course.start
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
        law = self._law = course.law
        sensing.needs = law.needs
        course.aim(0, sensing, self.video)
        run = RunState(scn, plant.timestep, course, occ, np.random.default_rng([scn.seed, 1]))
        run.retarget(start, first=True)
        # With a latency of a period or more, frame k + 1 depends only on commands already queued
        # at t_k: the sensing may render it while it measures frame k (``RenderedSensing.ahead``).
        run.ahead = getattr(sensing, "ahead", None) if run.lat >= run.period else None
        first = None
        if searches(scn):
            sensing.take_target(start)  # I3 first: the search compares each view with it
            first = sensing.view(start)
            if not first.enough:  # the law starts where the search finds the target's view
                run.search = Search(scn, first)
                return run
        try:
            e13, e31 = sensing.start(start)
            self._begin(run, stats, e13, e31, sensing.measure(start), 0.0)
        except SensingFailure as exc:
            if first is not None and exc.kind in SEARCHED:  # the target at the edge of the view
                run.search = Search(scn, first)
                return run
            lost = course.lost(0, str(exc)) if exc.kind is Failure.TOO_FEW_FEATURES else None
            if lost is None:
                raise
            raise lost from None
        return run

    def _begin(self, run: RunState, stats: Stats, e13: float, e31: float, reading: Reading,
               t: float) -> None:
        """Start the law toward the course's first target at sim time ``t`` (its clock's zero)
        from the constant epipoles and the first reading."""
        stats.e13, stats.e31 = e13, e31
        run.course.begin(0, 0.0, e13, e31, reading)
        run.e13, run.e31, run.reading = e13, e31, reading
        run.t0 = stats.search_s = t  # after a search turn, the law's clock starts where it ended
        note = duration_note(self.scn, t)
        if note is not None:
            stats.notes.append(note)

    def _period(self, run: RunState, plant: Plant, log: record.LogWriter,
                stats: Stats) -> tuple[str, str] | None:
        """Measure, control and record the period starting at step ``run.k``; the stop of the
        run, if this period ends it."""
        scn, sensing, law = self.scn, self.sensing, run.course.law
        t = run.k * run.dt
        run.occlusion.update(t)
        if run.ahead is not None:  # the next frame's state is known: the commands are queued
            with plant.rewound():
                queued = deque(run.pending)
                _advance(plant, queued, run.k, run.k + run.period)
                run.ahead(plant.qpos())
            run.applied = len(run.pending) - len(queued)
        if run.search is not None:
            return self._searching(run, plant, log, stats, t)
        if run.k > 0:
            if scn.faults.drop_prob > 0.0 and run.frng.random() < scn.faults.drop_prob:
                run.reading = Reading(problem="frame dropped", kind=Problem.DROPPED)
            else:
                sensing.needs = law.needs  # a law may ask for more in one step than another
                run.reading = sensing.measure(plant.pose())
        return self._control(run, plant, log, stats, t)

    def _control(self, run: RunState, plant: Plant, log: record.LogWriter, stats: Stats,
                 t: float) -> tuple[str, str] | None:
        """The law's command on the period's reading at sim time ``t`` (the law's clock counts from
        ``run.t0``), recorded and queued; the stop of the run, if this period ends it."""
        sensing, law = self.sensing, run.course.law
        c0 = time.perf_counter()
        cmd = law(t - run.t0, run.reading)
        while law.reached:  # on to the course's next target, without stopping
            cmd = self._next_target(run, plant, stats, t)
        stats.target_index = run.index
        control_ms = (time.perf_counter() - c0) * 1e3
        if cmd.store_aligned:
            sensing.store_aligned()
        stats.commanded(t, cmd)
        self._row(log, t, plant, cmd, run.reading, run.e13, run.e31, control_ms, stats)
        if self.video is not None:
            self.video.record(t, plant.pose(), cmd, run.reading)
        if cmd.stop:
            return self._stopped(run, stats, t)
        run.holds = run.holds + 1 if cmd.mode == "hold" else 0
        if run.holds >= run.max_hold:
            return self._lost(run)
        return self._queued(run, cmd)

    def _queued(self, run: RunState, cmd: Command) -> tuple[str, str] | None:
        """The end of a period: the run's time is up or a signal stopped it, else ``cmd`` queued."""
        if run.k >= run.n_end:
            return "timeout", f"duration_s = {self.scn.duration_s:g} s reached"
        if self.should_stop():
            return "interrupted", "stopped by a signal"
        run.queue(cmd)
        return None

    def _searching(self, run: RunState, plant: Plant, log: record.LogWriter, stats: Stats,
                   t: float) -> tuple[str, str] | None:
        """A period of the search turn (``run.search``): the law's first when the view holds the
        target's (I1 taken there), else one row of mode ``search``."""
        search = run.search
        view = search.first if run.k == 0 else self.sensing.view(plant.pose())
        if run.k > 0 and search.found(view):
            run.search = None
            self._begin(run, stats, *self.sensing.start_here(plant.pose()), t)
            run.retarget(plant.pose(), first=True)
            return self._control(run, plant, log, stats, t)
        if search.exhausted():
            return "target_not_found", search.message()
        cmd = search.command()
        stats.commanded(t, cmd)
        self._row(log, t, plant, cmd, Reading(n23=view.shared), math.nan, math.nan, 0.0, stats,
                  matched=False)
        if self.video is not None:
            self.video.record(t, plant.pose(), cmd, run.reading)
        return self._queued(run, cmd)

    def _next_target(self, run: RunState, plant: Plant, stats: Stats, t: float) -> Command:
        """The current target is reached at time ``t``: start the law toward the next (the
        sensing's ``retarget``, which may end the run: ``lost_key``); its first command."""
        stats.reached(run.index, t)
        run.index += 1
        course = run.course
        course.aim(run.index, self.sensing, self.video)
        run.e13, run.e31, run.reading = self.sensing.retarget(course.targets[run.index])
        course.begin(run.index, t, run.e13, run.e31, run.reading)
        cmd = course.law(t, run.reading)
        run.retarget(plant.pose())
        return cmd

    def _stopped(self, run: RunState, stats: Stats, t: float) -> tuple[str, str]:
        """The law's stop holds at time ``t``: converged, or stopped short of the target image."""
        lim = self.scn.controller.stop_image_px
        match = self.sensing.target_match_px() if lim > 0.0 else math.nan
        if math.isfinite(match) and match > lim:
            return ("stopped_short", f"the law's stop condition holds, but the current image "
                    f"is {match:.1f} px RMS from the target image "
                    f"(> controller.stop_image_px = {lim:g})")
        stats.reached(run.index, t)
        return "converged", run.course.law.stop_message

    def _lost(self, run: RunState) -> tuple[str, str]:
        """A second of periods without a usable epipole: why (the target's view lost, too few
        features, or no epipole)."""
        r = run.reading
        if r.kind & Problem.TARGET:
            lost = run.course.lost(run.index, r.problem)
            if lost is not None:
                return lost.reason, str(lost)
        return ("lost_features" if r.kind & Problem.TOO_FEW else "invalid_epipole",
                r.problem or "no usable epipole for a second")

    def _advance(self, run: RunState, plant: Plant, stats: Stats) -> tuple[str, str] | None:
        """Step the plant through the period under the queued commands; the stop of the run when
        the simulation's guards end it."""
        if run.ahead is not None:  # the period was stepped above: this command falls due after it
            for _ in range(run.applied):
                run.pending.popleft()
            plant.resume_ahead()
            run.k += run.period
        else:
            run.k = _advance(plant, run.pending, run.k, run.k + run.period)
        pose = plant.pose()
        stats.pose = pose
        stats.travel(pose)
        stats.sim_time = run.k * run.dt
        warn = plant.warning()
        if warn:
            return "physics_warning", warn
        target = run.course.targets[run.index].pose
        dist = math.hypot(pose.x - target.x, pose.z - target.z)
        lim = self.scn.limits
        if dist > lim.max_distance_m:
            return "left_workspace", f"more than {lim.max_distance_m:g} m from the target"
        run.closest = min(run.closest, dist)
        diverged = "" if run.course.law.retreats else divergence(dist, run.start_dist, run.closest, lim)
        if diverged:
            return "diverged", diverged
        if self.progress is not None:
            self.progress(run.k * run.dt)
        return None

    def _row(self, log: record.LogWriter, t: float, plant: Plant, cmd, reading, e13: float,
             e31: float, control_ms: float, stats: Stats, matched: bool = True) -> None:
        """One row of log.csv and timing.csv (``matched``: the reading counts in the fewest
        matches of metrics.json; a search's does not)."""
        pose = plant.pose()
        wl_c, wr_c, wl, wr = plant.wheel_speeds()
        stats.add(cmd)
        if matched:
            stats.matched(reading)
        log.write({
            "t": t, "x": pose.x, "z": pose.z, "phi": pose.phi, "v": cmd.v, "w": cmd.w,
            "v_raw": cmd.v_raw, "w_raw": cmd.w_raw, "step": cmd.step, "mode": cmd.mode,
            "e13": e13, "e31": e31, "e23": reading.e23, "e32": reading.e32, "e12": reading.e12,
            "e21": reading.e21, "e22ar": reading.e22ar, "e2ar2": reading.e2ar2,
            "e23_ref": cmd.e23_ref, "e32_ref": cmd.e32_ref,
            "wl_cmd": wl_c, "wr_cmd": wr_c, "wl": wl, "wr": wr, "key": stats.target_index,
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
