"""The state of a run between its control periods (``RunState``): the clock, the course's current
target, the latency queue and the search turn (``run.loop.Run``)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np

from epivs_mj.config.scenario import Scenario
from epivs_mj.geometry import Pose
from epivs_mj.laws.command import Command
from epivs_mj.route.course import Course
from epivs_mj.run.faults import Occlusion, jittered_latency
from epivs_mj.run.search import Search
from epivs_mj.sensing.reading import Reading

#: Consecutive periods without a usable epipole before the run stops with ``invalid_epipole``.
MAX_HOLD_S = 1.0


class RunState:
    """The state of a run's clock and course between control periods (``Run``)."""

    def __init__(self, scn: Scenario, dt: float, course: Course, occlusion: Occlusion,
                 frng: np.random.Generator):
        self.dt = dt
        self.period = round(1.0 / (scn.camera.rate_hz * dt))  # plant steps per control period
        self.lat = round(scn.camera.latency_s / dt)
        self.n_end = round(scn.duration_s / dt)
        self.max_hold = max(1, round(MAX_HOLD_S * scn.camera.rate_hz))
        self.jitter = round(scn.faults.latency_jitter_s / dt)
        self.course, self.occlusion = course, occlusion
        self.frng = frng  # faults draw apart from the image noise
        self.index = 0  # the course's current target
        self.e13 = self.e31 = math.nan
        self.reading = Reading()
        self.start_dist = self.closest = math.nan
        self.ahead: Callable | None = None
        self.pending: deque[tuple[int, float, float]] = deque()
        self.applied = 0  # queued commands the look-ahead applied (``RenderedSensing.ahead``)
        self.k = 0  # plant steps since the start
        self.holds = 0
        self.due_last = 0
        self.search: Search | None = None  # the search turn while there is one (``run.search``)
        self.t0 = 0.0  # when the law started: its clock counts from there (the end of a search)

    def retarget(self, pose: Pose, first: bool = False) -> None:
        """The divergence guard measures from ``pose`` toward the current target: its start
        distance at least the course's ``min_start_m``, and so the closest it came (but on the
        first target, which starts from the true distance)."""
        target = self.course.targets[self.index].pose
        dist = math.hypot(pose.x - target.x, pose.z - target.z)
        self.start_dist = max(dist, self.course.min_start_m)
        self.closest = dist if first else self.start_dist

    def queue(self, cmd: Command) -> None:
        """Queue the period's command to fall due a latency (with its jitter) later, never before
        the one queued last."""
        self.due_last = max(self.due_last, self.k + jittered_latency(self.lat, self.jitter, self.frng))
        self.pending.append((self.due_last, cmd.v, cmd.w))
