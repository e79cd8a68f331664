"""The workspace of the rendered loop in the lab: the lab's starts less those whose first turn
leaves the target's view (``visibility.shared_corners`` measures it; tests/test_workspace.py)."""

from __future__ import annotations

import math

#: Largest bearing-plus-heading-offset (deg) of a rendered-workspace start; see ``rendered_workspace``.
RENDERED_TURN_DEG = 45.0


def rendered_workspace(x: float, z: float, heading_off_deg: float) -> bool:
    """Whether a lab start (x, z, phi = atan2(x, -z) + heading_off_deg) lies in the workspace of
    the rendered loop with the lab camera (alpha = 600 px, 56 deg across).

    The lab workspace (0.25 <= |x| <= 1.5 m, -4 <= z <= -1.2 m, |heading_off| <= 20 deg) less the
    starts whose first turn leaves the target's view: sigma of eq. (18) sends the e23 reference to
    the side opposite to e32, so the robot first turns to a heading of about
    |atan(x / z)| + |heading_off| (the bearing of the start seen from the target, plus the offset).
    Up to 45 deg the current image shares at least 80 corners with the target image along the
    law's whole path; beyond about 55 deg it shares none of the far board (tests/test_workspace.py).
    """
    bearing = math.degrees(math.atan2(abs(x), -z))
    return (0.25 <= abs(x) <= 1.5 and -4.0 <= z <= -1.2 and abs(heading_off_deg) <= 20.0
            and bearing + abs(heading_off_deg) <= RENDERED_TURN_DEG)
