"""Nearest neighbours among image points (``Tree``), for the grid steps and the neighbour check of
the identification and the tracker's tests of tracks against detections."""

from __future__ import annotations

import os

import numpy as np

# pykdtree queries through OpenMP, whose idle threads spin between the small queries of a frame
# (5x the CPU time, taken from the render worker): one thread unless the user asks for more.
os.environ.setdefault("OMP_NUM_THREADS", "1")
from pykdtree.kdtree import KDTree  # noqa: E402


class Tree:
    """Nearest neighbours among image points (N, 2): pykdtree's KD-tree (a millisecond to import,
    where scipy.spatial took 0.3-0.45 s of every rendered run's start), queried as scipy's."""

    def __init__(self, pts: np.ndarray):
        self.pts = np.ascontiguousarray(pts, dtype=np.float64).reshape(-1, 2)
        self._tree = KDTree(self.pts)

    def query(self, q: np.ndarray, k: int = 1,
              distance_upper_bound: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """(distances, indices) of the ``k`` nearest points to each of ``q`` (N, 2): shape (N,) for
        k = 1, (N, k) else; inf and ``len(self.pts)`` where none is within the bound."""
        q = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 2)
        return self._tree.query(q, k=k, distance_upper_bound=distance_upper_bound)

    def pairs(self, r: float, most: int = 4) -> np.ndarray:
        """(M, 2) index pairs i < j of points within ``r`` of each other (each point's ``most``
        nearest others: clusters of more points on one spot are not expected)."""
        k = min(len(self.pts), most + 1)
        if k < 2:
            return np.zeros((0, 2), dtype=int)
        d, j = self.query(self.pts, k=k, distance_upper_bound=np.nextafter(r, np.inf))
        i = np.broadcast_to(np.arange(len(self.pts))[:, None], j.shape)
        near = np.isfinite(d) & (i < j)
        return np.unique(np.column_stack((i[near], j[near])).astype(int), axis=0)
