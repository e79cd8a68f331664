"""The image front end of the rendered sensing: what gives the images' points their identities.

``CodedFront`` identifies the corners of the project's colour-coded squares (``identification``)
and tracks them (``tracker.Tracker``); ``GenericFront`` describes generic features (ORB, AKAZE,
SIFT: ``keypoints``) and takes their identities from the target image I3 (``generic``). Both give
(ids, OpenCV pixel positions) for I3 (``target``), a view (``view``), and the tracks of the current
image (``ids``, ``pts`` after ``start`` and ``update``); ``retarget`` takes a route's next key.
``front_of`` picks one for ``vision.features``.
"""

from __future__ import annotations

import numpy as np

from epivs_mj.vision.identification import detect_identified
from epivs_mj.vision.params import VisionParams
from epivs_mj.vision.tracker import Tracker


class _Tracks:
    """The current image's tracks of a front end: its tracker's ``ids``, ``pts`` and count."""

    tracker: Tracker  # or a generic.GenericTracker: the same ids, pts and len

    @property
    def ids(self) -> np.ndarray:
        return self.tracker.ids

    @property
    def pts(self) -> np.ndarray:
        return self.tracker.pts

    def __len__(self) -> int:
        return len(self.tracker)


class CodedFront(_Tracks):
    """The coded corners: identified by their squares' codes, tracked by ``Tracker``."""

    #: How its points are named in messages.
    points = "identified corners"

    def __init__(self, prm: VisionParams):
        self.prm = prm
        self.tracker = Tracker(prm)

    def target(self, img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The identified corners of the target image I3: ids (N,), positions (N, 2)."""
        i3 = detect_identified(img, self.prm)
        return np.fromiter(i3, int, len(i3)), np.array(list(i3.values()), dtype=float).reshape(-1, 2)

    def view(self, img: np.ndarray) -> dict[int, np.ndarray]:
        """{id: position} of the identified corners of a view (the tracks are left as they are)."""
        return detect_identified(img, self.prm)

    def start(self, img: np.ndarray) -> None:
        """A fresh tracker on ``img`` (I1)."""
        self.tracker = Tracker(self.prm)
        self.tracker.start(img)

    def update(self, img: np.ndarray) -> None:
        self.tracker.update(img)

    def retarget(self, img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A route's next key image as I3: its identified corners (the tracks keep their ids)."""
        return self.target(img)


class GenericFront(_Tracks):
    """Generic features of one detector (``kind``), identities from I3 (``generic.GenericTracker``)."""

    def __init__(self, kind: str, prm: VisionParams):
        from epivs_mj.vision.generic import GenericTracker

        self.kind = kind
        self.points = f"{kind} features"
        self.tracker = GenericTracker(kind, prm)

    def target(self, img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The described features of I3: ids 0..M-1 and their positions."""
        self.tracker.take_target(img)
        return self.tracker.target_ids, self.tracker.target_pts

    def view(self, img: np.ndarray) -> dict[int, np.ndarray]:
        """{id: position} of a view's features (those matched to I3 hold I3's ids); the tracks
        start on it."""
        self.start(img)
        return {int(i): p for i, p in zip(self.ids, self.pts, strict=True)}

    def start(self, img: np.ndarray) -> None:
        """The tracks start on ``img`` (I1), identified against I3 (kept)."""
        self.tracker.start(img)

    def update(self, img: np.ndarray) -> None:
        self.tracker.update(img)

    def first12(self) -> tuple[np.ndarray, np.ndarray]:
        """(keys, positions) of I1's features for the I1-I2 pairs (``GenericTracker.first12``)."""
        return self.tracker.first12()

    def tracks12(self) -> tuple[np.ndarray, np.ndarray]:
        """(keys, positions) of the current image's pairs with ``first12``: the tracks that hold
        an I1 feature matched by descriptor (``GenericTracker.tracks12``)."""
        return self.tracker.tracks12()

    def retarget(self, img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A route's next key image as I3: its features; the current tracks are identified against
        them (their ids change: read ``ids`` again)."""
        self.tracker.retarget(img)
        return self.tracker.target_ids, self.tracker.target_pts


def front_of(features: str, prm: VisionParams) -> CodedFront | GenericFront:
    """The front end of ``vision.features`` ("coded" or a generic detector, "auto" resolved)."""
    return CodedFront(prm) if features == "coded" else GenericFront(features, prm)
