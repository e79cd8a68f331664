"""What a run drives to (``Course``): the target C3 under the scenario's law, or a route's keys in
order under the route law (``laws.route.RouteLaw``: a route is a law over keys).

The loop (``epivs_mj.run.loop``) knows only this interface: where the run starts, its targets in
order, the law, how the law begins toward each target, what a lost view of the target means, and
what a course adds to the log and metrics. ``course_of`` picks the course of a scenario.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from epivs_mj.config.keys import Key, Route
from epivs_mj.config.scenario import Scenario, gains_of
from epivs_mj.geometry import TARGET, Pose
from epivs_mj.laws import Law, make_law
from epivs_mj.laws.route import RouteLaw
from epivs_mj.route.paths import distance_to_path, path_length
from epivs_mj.route.teach import aim, for_scenario
from epivs_mj.sensing.reading import Failure, Reading, SensingFailure


class Course:
    """One target, C3, under the scenario's law (``controller.law``)."""

    #: Extra log.csv columns.
    columns: tuple[str, ...] = ()

    def __init__(self, start: Pose, law: Law, targets: tuple[Key, ...] = (Key(0, TARGET),)):
        self.start, self.law, self.targets = start, law, targets

    @property
    def min_start_m(self) -> float:
        """The least distance (m) the divergence guard takes as a target's start distance."""
        return 0.0

    @property
    def length_m(self) -> float:
        """The distance (m) a path ratio is taken against: start to target, in a straight line."""
        return math.hypot(self.start.x, self.start.z)

    def aim(self, i: int, sensing, video) -> None:
        """Make target ``i`` the sensing's (and the video's) target: C3 is theirs already."""

    def begin(self, i: int, t: float, e13: float, e31: float, first: Reading) -> None:
        """The law starts toward target ``i`` at time ``t`` (``Law.reset``)."""
        self.law.reset(e13, e31, first)

    def lost(self, i: int, message: str) -> SensingFailure | None:
        """The failure that ends the run when target ``i``'s view is lost (``message``), or None
        when losing it is no failure of its own (the sensing's problem stands)."""
        return None

    def metrics(self, driven: np.ndarray, reached_s: list[float], current: int) -> dict:
        """What the course adds to metrics.json (``driven``: the path (N, 2) x, z)."""
        return {}


class RouteCourse(Course):
    """A taught route's keys in order under ``RouteLaw``, which moves on to the next key without
    stopping and stops at the last (``epivs_mj.laws.route``)."""

    columns = ("key",)

    def __init__(self, route: Route, law: RouteLaw, spacing_m: float):
        super().__init__(route.start, law, route.keys)
        self.route, self.spacing_m = route, spacing_m

    @property
    def min_start_m(self) -> float:
        """A segment's start distance is at least the key spacing."""
        return self.spacing_m

    @property
    def length_m(self) -> float:
        """The taught path's length."""
        return path_length(self.route.path)

    def aim(self, i: int, sensing, video) -> None:
        key = self.targets[i]
        if i == 0:
            aim(sensing, key)  # later keys: the sensing's ``retarget``
        if video is not None:
            video.aim(key)

    def begin(self, i: int, t: float, e13: float, e31: float, first: Reading) -> None:
        key = self.targets[i]
        self.law.begin(t, e13, e31, first, last=i == len(self.targets) - 1, odometry_m=key.odometry_m)

    def lost(self, i: int, message: str) -> SensingFailure:
        return SensingFailure(Failure.LOST_KEY, f"key {i}: {message}")

    def metrics(self, driven: np.ndarray, reached_s: list[float], current: int) -> dict:
        r = self.route
        dev = distance_to_path(driven, r.path[:, :2]) if len(driven) and len(r.path) else np.array(
            [math.nan])
        return {"route": {
            "keys_total": len(r.keys),
            "keys_reached": len(reached_s),
            "max_deviation_m": float(np.max(dev)),
            "length_m": path_length(r.path),
            "key": current,
            "reached_s": reached_s,
            "start": {"x_m": r.start.x, "z_m": r.start.z, "phi_deg": math.degrees(r.start.phi)},
        }}


def log_columns(scn: Scenario) -> tuple[str, ...]:
    """The extra log.csv columns of the scenario's course (``Course.columns``), known before the
    course is built (a route is taught or read first)."""
    return RouteCourse.columns if scn.route.active else Course.columns


def course_of(scn: Scenario, keys_out: Path | None = None) -> Course:
    """The course of a scenario: its ``[route]`` (taught or read, ``route.teach.for_scenario``; its
    keys written to ``keys_out``) when it has one, else C3 from ``[start]`` under
    ``controller.law``."""
    if not scn.route.active:
        return Course(scn.start.pose, make_law(scn))
    route = for_scenario(scn, keys_out)
    law = RouteLaw(gains_of(scn), scn.route, n_keys=len(route.keys))
    return RouteCourse(route, law, scn.route.key_spacing_m)
