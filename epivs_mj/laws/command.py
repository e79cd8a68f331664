"""What a law commands each period, and the saturation of (v, w) to what the robot can do.

Every law returns a ``Command``: v, w, their values before saturation, the step and mode, the
references of e23 and e32 (for the log), ``stop`` once its stop condition holds and
``store_aligned`` when the sensing must store I2ar (eq. 22).
"""

from __future__ import annotations

from typing import NamedTuple


class Command(NamedTuple):
    """The law's output for one period, with what a log needs to explain it."""

    v: float
    w: float
    v_raw: float
    w_raw: float
    step: int
    mode: str
    e23_ref: float
    e32_ref: float
    stop: bool = False
    store_aligned: bool = False

    @classmethod
    def halt(cls, step: int, mode: str, e23_ref: float = 0.0, e32_ref: float = 0.0) -> Command:
        """Stand still (v = w = 0, before saturation too) in ``mode`` of ``step``: a hold, a wait."""
        return cls(0.0, 0.0, 0.0, 0.0, step, mode, e23_ref, e32_ref)

    @classmethod
    def stopped(cls, step: int, e23_ref: float = 0.0, e32_ref: float = 0.0) -> Command:
        """The law's stop: standing still in mode ``stop`` of ``step``, with ``stop`` set."""
        return cls(0.0, 0.0, 0.0, 0.0, step, "stop", e23_ref, e32_ref, stop=True)


def saturate_wheels(v: float, w: float, v_max: float, w_max: float) -> tuple[float, float]:
    """w clipped to +-w_max, then v to what a differential drive's wheels have left:
    |v| / v_max + |w| / w_max <= 1 (each wheel turns at (v -+ w L / 2) / r, and v_max, w_max are
    what one wheel speed gives in translation and in rotation)."""
    w = max(-w_max, min(w_max, w))
    room = v_max * (1.0 - abs(w) / w_max)
    return max(-room, min(room, v)), w


def saturate(v: float, w: float, v_max: float, w_max: float) -> tuple[float, float]:
    """Scale (v, w) together so |v| <= v_max and |w| <= w_max, keeping the curvature w / v."""
    r = max(1.0, abs(v) / v_max, abs(w) / w_max)
    return v / r, w / r
