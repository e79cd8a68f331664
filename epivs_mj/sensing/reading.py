"""What a sensing hands the law each period (``Reading``), the sensing interface, and its failures.

Every sensing (``exact``, ``points``, ``rendered``) takes the start and target images once
(``start``), then measures the current image against them each period (``measure``). All epipoles
are x-coordinates in pixels relative to the image centre (the controller's belief of the principal
point).
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple, Protocol

import numpy as np

from epivs_mj.geometry import Camera, Pose
from epivs_mj.vision.fundamental import TOO_FEW, PairEstimate
from epivs_mj.vision.measures import Needs, zoom_shift

NAN = math.nan


class Problem(enum.Flag):
    """What kept a period's reading from measuring (``Reading.kind``; ``Reading.problem`` says it
    in words). Flags: one period may have several."""

    NONE = 0
    #: No frame this period (``faults.drop_prob``).
    DROPPED = enum.auto()
    #: The current image I2 and the target image I3 gave no epipoles (e23, e32 are NaN).
    TARGET = enum.auto()
    #: An image pair had too few correspondences to estimate (``fundamental.TOO_FEW``).
    TOO_FEW = enum.auto()


class Failure(str, enum.Enum):
    """Why a sensing ends the run (``SensingFailure.kind``); the value is the run's stop_reason."""

    #: The start's images (I1, I3), or what they share, hold too few features.
    TOO_FEW_FEATURES = "too_few_features"
    #: An image pair the law cannot start from (no parallax, a degenerate F).
    DEGENERATE_GEOMETRY = "degenerate_geometry"
    #: The current image tracks too few features.
    LOST_FEATURES = "lost_features"
    #: A route's key cannot be matched with the current view.
    LOST_KEY = "lost_key"


def rms_distance(pa: np.ndarray, pb: np.ndarray) -> float:
    """RMS of the distances between corresponding image points (N, 2) (px)."""
    return float(np.sqrt(np.mean(np.sum((np.asarray(pa) - np.asarray(pb)) ** 2, axis=1))))


def median_distance(pa: np.ndarray, pb: np.ndarray) -> float:
    """Median of the distances between corresponding image points (N, 2) (px): the match of
    generic features, a few of whose identities may be wrong at any time (an RMS is theirs)."""
    return float(np.median(np.hypot(*(np.asarray(pa) - np.asarray(pb)).T)))


class Reading(NamedTuple):
    """What one control period measured (pixels; NaN where not measured) and what it cost (ms)."""

    e23: float = NAN
    e32: float = NAN
    e12: float = NAN
    e21: float = NAN
    e22ar: float = NAN
    e2ar2: float = NAN
    n12: int = 0
    n23: int = 0
    n22ar: int = 0
    inliers12: int = 0
    inliers23: int = 0
    inliers22ar: int = 0
    #: RMS distance (px) between the current image's points and the same points in the target image
    #: I3: near 0 only at the target (the arrival check of ``controller.stop_image_px``).
    match23_px: float = NAN
    #: The I2-I3 pair has no parallax (a homography explains it, ``fundamental.NO_PARALLAX``):
    #: the current view is near C3 (``controller.step2_entry = "parallax"``).
    no_parallax23: bool = False
    render_ms: float = 0.0
    track_ms: float = 0.0
    estimate_ms: float = 0.0
    problem: str = ""
    #: What kept the period from measuring, as flags (``Problem``; ``problem`` says it in words).
    kind: Problem = Problem.NONE
    #: The camera pose the sensing measured (m, m, rad; NaN unless the law asks for it,
    #: ``measures.Needs.pose``): the true pose under exact sensing, PnP on the known 3D points
    #: otherwise (``measures.pnp_pose``).
    pose_x: float = NAN
    pose_z: float = NAN
    pose_phi: float = NAN
    #: Scale of I2 against I3 about the image centre (``measures.scale_error``; NaN unless the law
    #: asks for it, ``measures.Needs.scale``).
    scale23: float = NAN
    #: Zoom of I2 against I3 and its horizontal shift (px) once the zoom is removed
    #: (``measures.zoom_shift``; with ``scale23``).
    zoom23: float = NAN
    shift23: float = NAN

    def with_pose(self, pose: Pose | None) -> Reading:
        """This reading with the measured pose (NaN where ``pose`` is None)."""
        if pose is None:
            return self
        return self._replace(pose_x=pose.x, pose_z=pose.z, pose_phi=pose.phi)


class SensingFailure(RuntimeError):
    """A sensing problem that ends the run: its ``kind`` (a ``Failure``) and a one-line message."""

    def __init__(self, kind: Failure | str, message: str):
        super().__init__(message)
        self.kind = Failure(kind)

    @property
    def reason(self) -> str:
        """The run's ``stop_reason``: the kind's value."""
        return self.kind.value


class TargetView(NamedTuple):
    """What the current view shares with the target image I3 (``Sensing.view``, the search turn of
    ``run.search``): how many features, where they lie (mean image x of them, px from the image
    centre; NaN with none) and whether they are enough to start the law from (``enough``)."""

    shared: int = 0
    side_px: float = NAN
    enough: bool = False


def believed_view(believed: Camera, c2: Pose, target: Pose, points: np.ndarray,
                  min_n: int) -> TargetView:
    """The rule of the ideal sensings (exact, points): the scene's ``points`` that the believed
    camera sees from the ``target`` and also sees from ``c2`` (in front of it, inside its image);
    ``enough`` from ``min_n`` of them on. The believed camera, not the true one: the law knows no
    other, and so the rule is the same for both sensings whatever the calibration error."""
    u3, v3 = believed.project(target, points)
    u2, v2 = believed.project(c2, points)
    both = v3 & v2
    n = int(both.sum())
    side = float(np.mean(u2[both, 0])) if n else NAN
    return TargetView(n, side, n >= min_n)


def problem_of(p23: PairEstimate, *others: PairEstimate | None) -> Problem:
    """The ``Problem`` flags of a period's pairs: I2-I3 (``p23``) and the ``others`` it estimated
    (None: not estimated this period)."""
    pairs = [p for p in (p23, *others) if p is not None]
    kind = Problem.NONE if p23.valid else Problem.TARGET
    if any(not p.valid and p.reason == TOO_FEW for p in pairs):
        kind |= Problem.TOO_FEW
    return kind


class Sensing(Protocol):
    """Measures epipoles among I1 (start), I2 (current), I3 (target) and I2ar (aligned).

    ``needs`` (``measures.Needs``, set by the loop from the law) asks for the measured pose and the
    I2-I3 scale error as well; by default neither is computed.
    """

    needs: Needs
    #: What went wrong in the machine and was mended (one line each, with the sim time), e.g. a
    #: render worker that died and was replaced; the run reports them (metrics.json ``faults``).
    incidents: list[str]
    #: Render workers that died and were replaced during the run.
    worker_restarts: int

    def start(self, c1: Pose) -> tuple[float, float]:
        """Take I3 at the target and I1 at ``c1``; return the constant epipoles (e13, e31)."""

    def measure(self, c2: Pose) -> Reading:
        """Take I2 at the current pose ``c2`` (true pose; ideal kinds only) and measure."""

    def store_aligned(self) -> None:
        """Keep the last current image as I2ar (end of step 1, eq. 22)."""

    def take_target(self, c1: Pose) -> None:
        """Take I3 at the target (the plant back at ``c1`` after); ``start`` then keeps it.
        ``SensingFailure(Failure.TOO_FEW_FEATURES)`` when I3 itself holds too few features."""

    def view(self, c2: Pose) -> TargetView:
        """What the current view at ``c2`` shares with I3 (after ``take_target``): the search
        turn's (``run.search``). Draws no noise: a start that sees the target runs as without it."""

    def start_here(self, c2: Pose) -> tuple[float, float, Reading]:
        """The search found the target's view: the last ``view``'s image becomes I1 (the plant is
        not moved); (e13, e31) and that image's reading as the first I2."""

    def retarget(self, key) -> tuple[float, float, Reading]:
        """Route runs (``epivs_mj.route.teach``): the next segment. The last current image becomes I1
        and ``key`` (a ``route.Key``) the target I3; returns the new (e13, e31) and the last
        image's reading against the new target. ``SensingFailure(Failure.LOST_KEY)`` when the key cannot
        be matched."""

    def target_match_px(self) -> float:
        """RMS distance (px) between the current image's points and the same points in the target
        image I3, NaN where it cannot be known (the arrival check of ``controller.stop_image_px``)."""


def zoom_fields(p2: np.ndarray, p3: np.ndarray) -> dict[str, float]:
    """``Reading`` fields zoom23, shift23 of matched I2, I3 points (``measures.zoom_shift``)."""
    zoom, shift = zoom_shift(p2, p3)
    return {"zoom23": zoom, "shift23": shift}
