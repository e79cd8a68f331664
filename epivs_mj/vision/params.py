"""The settings of the rendered sensing's corner pipeline (``VisionParams``): detection, colour-code
identification and Lucas-Kanade tracking. The scenario's ``[vision]`` table reaches them through
``sensing.rendered.params_of``."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class VisionParams:
    """Settings of the corner pipeline (pixels unless stated)."""

    max_corners: int = 2000
    quality: float = 0.02  # goodFeaturesToTrack quality level (fraction of the best response)
    min_distance: float = 5.0
    subpix_half: int = 5  # cornerSubPix half window, (2 h + 1)^2 px (5: 0.10 px median, 3: 0.12)
    lk_window_px: int = 11
    lk_levels: int = 3
    lk_iterations: int = 30  # forward Lucas-Kanade: most iterations per pyramid level
    lk_eps_px: float = 0.01  # and the step (px at that level) below which a level ends
    lk_predict: bool = True  # start the forward pass at each track's last displacement (``flow``)
    fb_max_px: float = 0.5
    colour_tol: float = 0.15  # largest RGB residual (in [0, 1]) of a square colour classification
    min_gain: float = 0.5  # shading of the palette colours the classifier accepts (MuJoCo lighting)
    max_gain: float = 1.2
    max_gain_ratio: float = 1.15  # largest ratio of the gains of the 4 squares around one corner
    redetect_every: int = 3  # frames between re-detections / re-identifications (1 = every frame)
    redetect_lost: int = 4  # a frame whose tracking drops more tracks than this is re-detected
    redetect_unverified: int = 20  # and so is one that keeps more unverified tracks than this
    check_every: int = 0  # also identify every track again every this many frames (0: never)
    layout: str = "lab"  # the pattern layout whose codes identify corners (``layouts.layout``)
    descriptors: str = "grey"  # generic features described on: grey, or opponent (colour) channels


#: The default settings, the default argument of every function of the pipeline (frozen).
DEFAULT_PARAMS = VisionParams()
