"""Running figures of a run for metrics.json (``Stats``)."""

from __future__ import annotations

import math

import numpy as np

from epivs_mj.config.scenario import Scenario
from epivs_mj.geometry import TARGET, Pose, wrap_angle
from epivs_mj.laws.command import Command
from epivs_mj.route.course import Course
from epivs_mj.sensing.reading import Problem, Reading


class Stats:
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
        self.search_s = 0.0  # when the law started: the end of a search turn (run.search), else 0
        self.notes: list[str] = []  # the run's one-line notes beside the law's (metrics.json)
        self.t_e22ar: float | None = None
        self.path = self.reverse = 0.0
        self._last_pose: Pose | None = None
        self.min_matches: int | None = None
        self.inlier_ratios: list[float] = []  # I2-I3 inliers / correspondences, each period
        self.course: Course | None = None
        self.target_index = 0  # the course's current target
        self.reached_at: list[tuple[int, float]] = []  # (target, t) as each target is reached
        self.driven: list[tuple[float, float]] = []  # the path, once per control period

    def reached(self, index: int, t: float) -> None:
        """Target ``index`` of the course reached at time ``t``."""
        self.reached_at.append((index, t))

    def travel(self, pose: Pose) -> None:
        """Add the chord from the last pose to ``pose`` (sampled once per control period) to the path
        length, and to the reverse distance when it points backwards: its component along the
        heading halfway between the two poses (for a unicycle arc, the chord's own direction) is
        negative."""
        last, self._last_pose = self._last_pose, pose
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
        if reading.kind & Problem.DROPPED:
            return
        n = int(reading.n23)
        self.min_matches = n if self.min_matches is None else min(self.min_matches, n)
        if n > 0 and math.isfinite(reading.inliers23):
            self.inlier_ratios.append(float(reading.inliers23) / n)

    def commanded(self, t: float, cmd: Command) -> None:
        """The law's command of the period at ``t``: when step 2 began (I2ar stored, eq. 22) and
        when its rotation switched to e22ar."""
        if cmd.store_aligned:
            self.t_step2 = t
        if cmd.mode == "depth_e22ar" and self.t_e22ar is None:
            self.t_e22ar = t

    def add(self, cmd: Command) -> None:
        self.steps += 1
        self.max_v = max(self.max_v, abs(cmd.v))
        self.max_w = max(self.max_w, abs(cmd.w))
        self.max_v_raw = max(self.max_v_raw, abs(cmd.v_raw))
        self.max_w_raw = max(self.max_w_raw, abs(cmd.w_raw))
        self.saturated += cmd.v != cmd.v_raw or cmd.w != cmd.w_raw
        if self._w_prev is not None:
            self.tv_w += abs(cmd.w - self._w_prev)
        self._w_prev = cmd.w

    def timing(self, converged: bool) -> dict[str, float | None]:
        """How long the law took: ``settle_s``, the time to its stop (None unless the run
        converged); ``search_s``, the search turn before the law started (0: none); ``step1_s``,
        from the law's start to step 2 (None when step 2 never began); ``step2_s``, from there to
        the stop."""
        settle = self.sim_time if converged else None
        step1 = self.t_step2 - self.search_s if self.t_step2 is not None else None
        step2 = settle - self.t_step2 if settle is not None and self.t_step2 is not None else None
        return {"search_s": self.search_s, "step1_s": step1, "step2_s": step2, "settle_s": settle}

    def metrics(self, scn: Scenario, reason: str, message: str, wall: float) -> dict:
        p, c = self.pose, self.course
        goal = c.targets[-1].pose if c is not None else TARGET  # None: ended before its course
        pos = math.hypot(p.x - goal.x, p.z - goal.z)
        head = abs(math.degrees(wrap_angle(p.phi - goal.phi)))
        d0 = c.length_m if c is not None else math.hypot(scn.start.x, scn.start.z)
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
            **self.timing(reason == "converged"),
            "t_e22ar_s": self.t_e22ar,
            "path_length_m": self.path,
            "path_ratio": self.path / d0 if d0 > 0.0 else None,
            "reverse_m": self.reverse,
            # exact sensing matches no points: no count to report
            "min_target_matches": None if scn.sensing == "exact" else self.min_matches,
            "inlier_ratio23": (float(np.median(self.inlier_ratios))
                               if scn.sensing != "exact" and self.inlier_ratios else None),
            "seed": scn.seed,
            "sensing": scn.sensing,
            "plant": scn.plant,
        }
        if c is not None:
            out.update(c.metrics(np.array(self.driven).reshape(-1, 2),
                                 [t for _, t in self.reached_at], self.target_index))
        return out
