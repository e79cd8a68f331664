"""Geometry of planar paths: headings along a leg, distances to a polyline, lengths."""

from __future__ import annotations

import math

import numpy as np


def heading_along(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Heading phi of a robot driving from a to b: (-sin phi, cos phi) along b - a (eq. 2)."""
    return math.atan2(-(b[0] - a[0]), b[1] - a[1])



def distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (m) of each point (N, 2) to the polyline ``path`` (M, 2)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    q = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(q) == 1:
        return np.linalg.norm(p - q[0], axis=1)
    a, b = q[:-1], q[1:]
    ab = b - a
    len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("nij,ij->ni", p[:, None, :] - a[None], ab) / len2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(p[:, None, :] - nearest, axis=2), axis=1)


def path_length(path: np.ndarray) -> float:
    """Length (m) of a path (N, >= 2) of x, z rows."""
    p = np.asarray(path, dtype=float)[:, :2]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0
