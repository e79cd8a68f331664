"""The colours of the squares around an image corner: sampled at the square centres
(``square_samples``) and classified to the nearest palette colour up to a shading gain
(``classify``); the palettes are those of ``world.coding``."""

from __future__ import annotations

import numpy as np

from epivs_mj.vision.params import DEFAULT_PARAMS, VisionParams
from epivs_mj.world.coding import PALETTE

#: |c|^2 of each palette colour (0 for black), which are lit (not black), and the divisor of the
#: gains (|c|^2, 1 for black: its gain is set to 0).
_PAL_CC = np.einsum("kj,kj->k", PALETTE, PALETTE)
_PAL_LIT = _PAL_CC > 0
_PAL_DIV = np.where(_PAL_LIT, _PAL_CC, 1.0)

#: The 4 squares around a corner, top-left, top-right, bottom-left, bottom-right: their centres
#: are p + a h + b v for these (a, b).
_SQUARE_A = np.array([-0.5, 0.5, -0.5, 0.5])[None, :, None]
_SQUARE_B = np.array([-0.5, -0.5, 0.5, 0.5])[None, :, None]


def classify(samples: np.ndarray,
             prm: VisionParams = DEFAULT_PARAMS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest palette colour of RGB samples (..., 3) in [0, 1], up to a shading gain.

    Returns (index into ``coding.PALETTE``, residual, gain), each of shape samples.shape[:-1].
    The gain of a colour is the least-squares one, clipped to [min_gain, max_gain]; black (a zero
    vector) has none (NaN) and matches only dark samples.
    """
    s = np.asarray(samples, dtype=float)
    flat = s.reshape(-1, 3)
    # In place where it can be: the (M, K) temporaries are large enough that each new one costs
    # its page faults.
    dots = flat @ PALETTE.T  # (M, K): s . c
    g = np.divide(dots, _PAL_DIV)
    np.clip(g, prm.min_gain, prm.max_gain, out=g)
    g[:, ~_PAL_LIT] = 0.0
    # |s - g c|^2 = |s|^2 - 2 g s.c + g^2 |c|^2, for all colours at once
    sq = np.multiply(g, 2.0)
    sq *= dots
    np.subtract(np.einsum("ij,ij->i", flat, flat)[:, None], sq, out=sq)
    g2 = np.multiply(g, g, out=dots)
    g2 *= _PAL_CC
    sq += g2
    res = np.sqrt(np.maximum(sq, 0.0, out=sq), out=sq)
    best = np.argmin(res, axis=1)
    rows = np.arange(len(flat))
    gains = np.where(_PAL_LIT[best], g[rows, best], np.nan)
    shape = s.shape[:-1]
    return best.reshape(shape), res[rows, best].reshape(shape), gains.reshape(shape)


def square_samples(rgb: np.ndarray, p: np.ndarray, h: np.ndarray, v: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] (N, 4, 3) at the nearest pixels of the 4 square centres around the corners
    p (N, 2) with grid steps h, v (N, 2); NaN outside the image."""
    q = p[:, None, :] + _SQUARE_A * h[:, None, :] + _SQUARE_B * v[:, None, :]
    hgt, wid = rgb.shape[:2]
    qi = np.rint(q.reshape(-1, 2)).astype(np.intp)
    x, y = qi[:, 0], qi[:, 1]
    inside = (x >= 0) & (x < wid) & (y >= 0) & (y < hgt)
    out = np.full((len(qi), 3), np.nan)
    out[inside] = rgb.reshape(-1, 3)[y[inside] * wid + x[inside]] / 255.0
    return out.reshape(len(p), 4, 3)
