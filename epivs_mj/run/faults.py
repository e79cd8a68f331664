"""Fault injection (scenario ``[faults]``): dropped frames, latency jitter, wheel slip, occlusion.

Every draw comes from the run's seeded generator, so a faulty run is as reproducible as a clean one.
"""

from __future__ import annotations

import numpy as np


class Occlusion:
    """A rectangle of the onboard image, in fractions of width and height, hidden for a time window.

    ``active`` is set by the loop each period; while it is, ``mask`` drops the projected points
    inside the box (``points`` sensing) and ``paint`` fills it with flat grey (rendered images).
    """

    def __init__(self, box: tuple[float, float, float, float], window: tuple[float, float],
                 width: int, height: int):
        u0, v0, u1, v1 = box
        self.window = window
        self.active = False
        # Pixel bounds, in image coordinates with the origin at the top-left corner.
        self.px = (u0 * width, v0 * height, u1 * width, v1 * height)
        self.size = (width, height)

    @property
    def empty(self) -> bool:
        u0, v0, u1, v1 = self.px
        return u1 <= u0 or v1 <= v0 or self.window[1] <= self.window[0]

    def update(self, t: float) -> None:
        """Switch on inside the time window [t0, t1]."""
        self.active = not self.empty and self.window[0] <= t <= self.window[1]

    def mask(self, uv: np.ndarray, visible: np.ndarray) -> np.ndarray:
        """Visibility with the points inside the box removed (uv centre-relative, (N, 2))."""
        if not self.active:
            return visible
        w, h = self.size
        u = uv[:, 0] + w / 2.0
        v = uv[:, 1] + h / 2.0
        u0, v0, u1, v1 = self.px
        inside = (u >= u0) & (u <= u1) & (v >= v0) & (v <= v1)
        return visible & ~inside

    def paint(self, image: np.ndarray) -> np.ndarray:
        """The image with the box filled in flat grey (a copy; the input is left alone)."""
        if not self.active:
            return image
        u0, v0, u1, v1 = (int(round(p)) for p in self.px)
        out = image.copy()
        out[v0:v1, u0:u1] = 128
        return out


def jittered_latency(base_steps: int, jitter_steps: int, rng: np.random.Generator) -> int:
    """Latency of one command in plant steps: the base plus a uniform draw in [0, jitter]."""
    if jitter_steps <= 0:
        return base_steps
    return base_steps + int(rng.integers(0, jitter_steps + 1))
