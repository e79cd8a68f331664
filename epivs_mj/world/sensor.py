"""The image sensor of a real camera: its gain (fixed or auto exposure), the light it sees over
the run, shot and read noise, and 8-bit quantisation. Pure numpy.

A frame's linear signal is the ideal render's value (0-255) times the light's intensity factor
(``light_factor``: drift and flicker) times the gain. The sensor turns it into electrons, 255
being the full well ``full_well_e``: shot noise is Poisson in the electrons (drawn as its
Gaussian limit, exact to well under a grey level from a few electrons on), read noise is
Gaussian with std ``read_noise_e``; the value is clipped at the full well and rounded to 8 bits.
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


def sensor_readout(signal: np.ndarray, full_well_e: float, read_noise_e: float,
                   rng: np.random.Generator) -> np.ndarray:
    """uint8 frame of the linear ``signal`` (float, grey levels 0-255 at the full well): shot and
    read noise when ``full_well_e`` > 0, clipped and rounded (see the module). The unit normal
    draws are OpenCV's (``cv2.randn``, a few times faster than numpy's), seeded from ``rng``
    once a frame."""
    s = np.array(signal, dtype=np.float32)  # a copy: the caller's signal is left as it is
    if full_well_e > 0.0:
        e_per_level = np.float32(full_well_e / 255.0)
        np.clip(s, 0.0, 255.0, out=s)
        s *= e_per_level  # electrons
        std = cv2.sqrt(s + np.float32(read_noise_e) ** 2)
        unit = np.empty((s.shape[0], s.size // s.shape[0]), np.float32)  # one channel: randn's
        cv2.setRNGSeed(int(rng.integers(2**31 - 1)))  # scalar std would set the first one only
        cv2.randn(unit, 0.0, 1.0)
        unit = unit.reshape(s.shape)
        s += std * unit
        s /= e_per_level
    np.maximum(s, 0.0, out=s)
    return cv2.convertScaleAbs(s)  # rounded to the nearest level, saturated at 255
