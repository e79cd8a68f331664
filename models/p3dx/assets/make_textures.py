"""Paint the board textures of scene.xml from epivs_mj.patterns (the single source of truth).

Run from anywhere: ``python models/p3dx/assets/make_textures.py``. Writes ``board_<name>.png``
beside this script, one texel block of TEXELS x TEXELS per square, row 0 of the image = top row of
the board as seen from the front, column 0 = its left edge. Needs numpy and opencv.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from epivs_mj import patterns  # noqa: E402

#: Texels per square side.
TEXELS = 16


def board_image(k: int) -> np.ndarray:
    """RGB uint8 image (rows*TEXELS, cols*TEXELS, 3) of board ``k``."""
    grid = patterns.square_colours(k)
    rgb = np.round(patterns.PALETTE[grid] * 255.0).astype(np.uint8)
    return np.repeat(np.repeat(rgb, TEXELS, axis=0), TEXELS, axis=1)


def main() -> None:
    for k, b in enumerate(patterns.BOARDS):
        path = HERE / f"board_{b.name}.png"
        cv2.imwrite(str(path), cv2.cvtColor(board_image(k), cv2.COLOR_RGB2BGR))
        print(path)


if __name__ == "__main__":
    main()
