"""When step 2 has arrived: a quantity within its tolerance over the last periods, and the noise
floor of those periods that scales the automatic stop (``stop_px = "auto"``)."""

from __future__ import annotations

import math
from collections import deque

#: Periods of step 2 over which the noise of xi12, xi21 is estimated for the auto stop.
NOISE_WINDOW = 8
#: A window whose noise floor is below this fraction of the tolerance is quiet: the stop reads its
#: last value, not its mean.
QUIET = 1.0 / 3.0


def reached(x: float, xs: deque, tol: float, cap: float) -> bool:
    """A stop condition under noise: the mean of the window ``xs`` within
    min(max(tol, 2 sigma / sqrt(n)), cap) and the current ``x`` within min(max(tol, 3 sigma), cap),
    sigma the ``noise_floor`` of the window; in a quiet window (four values or more, sigma below
    ``QUIET`` tol) the current ``x`` within ``tol``."""
    sigma = noise_floor(xs)
    if len(xs) >= 4 and sigma < QUIET * tol:
        # No noise to average out: the window's mean only lags a signal still coming in (at 5 Hz
        # its 8 periods are 1.6 s, and the mean of a decay at k0 = 1 / s is 2.5 times its last value).
        return abs(x) < tol
    mean = sum(xs) / len(xs)
    return (abs(mean) < min(max(tol, 2.0 * sigma / math.sqrt(len(xs))), cap)
            and abs(x) < min(max(tol, 3.0 * sigma), cap))


def noise_floor(xs: deque) -> float:
    """Robust std of the noise on a slowly varying signal (px): 1.4826 MAD of its second
    differences / sqrt(6) (a second difference of white noise has variance 6 sigma^2); 0 for fewer
    than four samples."""
    if len(xs) < 4:
        return 0.0
    v = list(xs)
    d2 = sorted(abs(v[i + 1] - 2.0 * v[i] + v[i - 1]) for i in range(1, len(v) - 1))
    n = len(d2)
    med = d2[n // 2] if n % 2 else 0.5 * (d2[n // 2 - 1] + d2[n // 2])
    return 1.4826 * med / math.sqrt(6.0)


def px_per_m(alpha: float, a1: float, a2: float, d12: float) -> float:
    """How many px xi12 = e12 - e13 moves per metre of depth near the target: alpha sin(a2) /
    (|d12| cos^2(a1)), a1 = phi1 - psi12, a2 = phi2 - psi12 (eq. 19, through the first row of the
    step-2 Jacobian)."""
    return alpha * abs(math.sin(a2)) / (abs(d12) * math.cos(a1) ** 2)
