"""The run video's frame: the sizes of its panels, strip, inset and key image, and its palette
(RGB), font and line type (cv2)."""

from __future__ import annotations

import cv2

PANEL_W, PANEL_H, STRIP_H = 640, 480, 112
FRAME_SIZE = (2 * PANEL_W, PANEL_H + STRIP_H)  # (width, height) of every frame
INSET_W, INSET_H = 200, 150  # the top-down inset of the tracking view
INSET_TITLE_H = 18  # its title line, above the map
KEY_W, KEY_H = 192, 144  # a route's current key image, in the onboard panel
# RGB colours.
RED, BLUE, GREEN, YELLOW = (220, 40, 40), (40, 90, 230), (30, 160, 50), (250, 210, 20)
WHITE, BLACK, GREY, DARK = (255, 255, 255), (0, 0, 0), (150, 150, 150), (40, 40, 40)
LIGHT_BLUE, LIGHT_GREEN, LIGHT_RED = (90, 170, 255), (80, 220, 100), (255, 90, 90)  # on dark
BOX_ALPHA = 0.65  # opacity of the dark box under labels
FONT = cv2.FONT_HERSHEY_SIMPLEX
AA = cv2.LINE_AA
