"""The sensing's plain-data interface: a period's ``Problem`` flags, the ``Failure`` kinds, and what
the loop decides from them (no sentence is matched)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from epivs_mj.geometry import Camera, Pose
from epivs_mj.sensing.points import PointsSensing, paper_points
from epivs_mj.sensing.reading import Failure, Problem, SensingFailure, problem_of
from epivs_mj.vision.fundamental import NO_PARALLAX, TOO_FEW, PairEstimate

OK = PairEstimate(1.0, 2.0, 50, 50, True)
FEW = PairEstimate(math.nan, math.nan, 3, 0, False, TOO_FEW)
FLAT = PairEstimate(math.nan, math.nan, 50, 0, False, NO_PARALLAX)


@pytest.mark.parametrize(("pairs", "kind"), [
    ((OK, OK, None), Problem.NONE),
    ((FLAT, OK, None), Problem.TARGET),
    ((FEW, OK, None), Problem.TARGET | Problem.TOO_FEW),
    ((OK, FEW, None), Problem.TOO_FEW),  # I1-I2 too few: the target's view is still there
    ((OK, OK, FEW), Problem.TOO_FEW),
])
def test_problem_flags_of_a_periods_pairs(pairs, kind):
    assert problem_of(*pairs) == kind


def test_a_failure_kind_is_a_stop_reason_and_an_unknown_one_is_refused():
    exc = SensingFailure(Failure.LOST_KEY, "key 3: I1-I3: too few")
    assert exc.kind is Failure.LOST_KEY and exc.reason == "lost_key" and str(exc).startswith("key 3")
    assert SensingFailure("too_few_features", "x").kind is Failure.TOO_FEW_FEATURES
    with pytest.raises(ValueError):
        SensingFailure("too few features", "a sentence is no kind")


def test_points_sensing_flags_a_target_out_of_view():
    """Looking away from the paper's cloud, I2-I3 has too few correspondences: TARGET | TOO_FEW."""
    cam = Camera()
    s = PointsSensing(cam, paper_points(), 0.0, np.random.default_rng(0))
    s.start(Pose(1.0, -6.0, 0.1))
    assert s.measure(Pose(1.0, -5.5, 0.1)).kind == Problem.NONE
    away = s.measure(Pose(1.0, -5.5, math.pi))  # facing away from every point
    assert away.kind == Problem.TARGET | Problem.TOO_FEW and away.problem.startswith("I2-I3")
