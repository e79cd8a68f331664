"""The image sensor of a real camera: its gain (fixed or auto exposure), the light it sees over
the run, shot and read noise, and 8-bit quantisation. numpy and OpenCV on arrays.

A frame's linear signal is the ideal render's value (0-255) times the light's intensity factor
(``light_factor``: drift and flicker) times the gain. The sensor turns it into electrons, 255
being the full well ``full_well_e``: shot noise is Poisson in the electrons (drawn as its
Gaussian limit, exact to well under a grey level from a few electrons on), read noise is
Gaussian with std ``read_noise_e`` (the unit draws from ``PixelNoise``'s bank); the value is
clipped at the full well and rounded to 8 bits.
So a pixel of mean value m has the variance (255 / full_well_e) m + (255 read_noise_e /
full_well_e)^2 + 1/12 (grey levels^2), the last term the rounding's.

Auto exposure holds the frame's mean luminance (ITU-R BT.601 luma) at ``AE_TARGET``: the gain
moves toward target / mean(luma at gain 1) as a first-order lag of time constant
``settle_s``, within [1/8, 8]. A still camera (a frame at time 0 after a reset: I1, I3) has
settled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

#: The mean grey level (of 255) auto exposure holds: 18 % grey in sRGB.
AE_TARGET = 118.0
#: The gain range of the auto exposure.
AE_GAIN = (1.0 / 8.0, 8.0)
_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


def light_factor(t: float, drift_per_s: float = 0.0, flicker_hz: float = 0.0,
                 flicker_amp: float = 0.0) -> float:
    """The light's intensity at run time ``t`` (s) as a factor of its start's: a linear drift
    (at least 0) times a sinusoidal flicker."""
    drift = max(0.0, 1.0 + drift_per_s * t)
    return drift * (1.0 + flicker_amp * math.sin(2.0 * math.pi * flicker_hz * t))


@dataclass
class AutoExposure:
    """The gain of an auto-exposing camera (``update`` once a frame); ``gain`` 1 until then."""

    settle_s: float = 0.5
    gain: float = 1.0
    _t: float | None = None

    def update(self, image: np.ndarray, t: float, light: float = 1.0) -> float:
        """The gain for the frame of linear signal ``light`` times ``image`` (H, W, 3) at time
        ``t`` (s): settled at a frame at or before the last one's time (a reset), else a lag
        toward the wanted gain."""
        luma = light * float(np.dot(cv2.mean(image)[:3], _LUMA))
        wanted = min(max(AE_TARGET / max(luma, 1e-6), AE_GAIN[0]), AE_GAIN[1])
        if self._t is None or t <= self._t:
            self.gain = wanted
        else:
            self.gain += (wanted - self.gain) * (1.0 - math.exp(-(t - self._t) / self.settle_s))
        self._t = t
        return self.gain


class PixelNoise:
    """Unit normal draws for a frame's pixel values, from a bank made once: twice a frame's values
    of OpenCV normals (``cv2.randn``, seeded from ``rng``), read at an offset drawn from ``rng``
    each frame. Each frame's draws are independent unit normals; two frames' are the same bank at
    two random offsets, so a pixel's draws in two frames are independent too (a draw per pixel
    value each frame cost 4-5 ms on this project's machine, the bank's view nothing)."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self._bank: np.ndarray | None = None

    def draw(self, shape: tuple[int, ...]) -> np.ndarray:
        n = int(np.prod(shape))
        if self._bank is None or len(self._bank) < 2 * n:
            self._bank = np.empty((1, 2 * n), np.float32)  # one channel: randn's scalar std
            cv2.setRNGSeed(int(self.rng.integers(2**31 - 1)))  # would set the first one only
            cv2.randn(self._bank, 0.0, 1.0)
            self._bank = self._bank.ravel()
        start = int(self.rng.integers(0, len(self._bank) - n + 1))
        return self._bank[start:start + n].reshape(shape)


def sensor_readout(signal: np.ndarray, full_well_e: float, read_noise_e: float,
                   noise: PixelNoise, scale: float = 1.0) -> np.ndarray:
    """uint8 frame of the linear signal ``scale`` times ``signal`` (grey levels 0-255 at the full
    well; the light and the gain in ``scale``): shot and read noise when ``full_well_e`` > 0 (unit
    draws from ``noise``), clipped and rounded (see the module)."""
    s = np.multiply(signal, np.float32(scale), dtype=np.float32)  # new: the caller's is left as it is
    if full_well_e > 0.0:
        e_per_level = np.float32(full_well_e / 255.0)
        np.clip(s, 0.0, 255.0, out=s)
        s *= e_per_level  # electrons
        std = cv2.sqrt(s + np.float32(read_noise_e) ** 2)
        std *= noise.draw(s.shape)
        s += std
        s /= e_per_level
    np.maximum(s, 0.0, out=s)
    return cv2.convertScaleAbs(s)  # rounded to the nearest level, saturated at 255
