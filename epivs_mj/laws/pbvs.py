"""Position-based baseline: the measured pose into the polar-coordinate posture regulator of
Aicardi, Casalino, Bicchi and Balestrino, "Closed loop steering of unicycle-like vehicles via
Lyapunov techniques", IEEE Robotics & Automation Magazine 2(1), 1995.

The pose is what the sensing measures (``measures.Needs.pose``): the true pose under exact sensing,
OpenCV's solvePnP on the known 3D points (the paper's cloud, or the identified pattern corners of
the rendered images) with the controller's believed camera otherwise. No epipole is used.

The regulator, in a frame with X forward (the target's optical axis) and Y to the left of the
goal, heading theta_r: here X = z, Y = -x, theta_r = phi, since eq. (2) gives
Y' = -x' = sin(phi) v and X' = z' = cos(phi) v. With the distance e = |C2 C3|, the direction of the
goal seen from the robot theta = atan2(-Y, -X) = atan2(x, -z) and alpha = theta - phi:

    e' = -v cos(alpha),  alpha' = -w + v sin(alpha) / e,  theta' = v sin(alpha) / e,

and the law

    v = gamma e cos(alpha),  w = k alpha + gamma (cos(alpha) sin(alpha) / alpha) (alpha + h theta)

makes V = (e^2 + alpha^2 + h theta^2) / 2 decrease as V' = -gamma cos^2(alpha) e^2 - k alpha^2
(gamma, k, h > 0). The time derivatives are checked against finite differences of the kinematics
(2) in tests/test_laws.py. (v, w) are saturated together (``controller.saturate``). The run stops
when the measured distance and heading are within ``controller.pbvs.stop_m`` and ``stop_deg``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from epivs_mj.config.scenario import Scenario
from epivs_mj.geometry import Pose, alpha_x, wrap_angle
from epivs_mj.laws.command import Command, saturate
from epivs_mj.laws.law import Law
from epivs_mj.sensing.reading import Reading
from epivs_mj.vision.measures import Needs


class Polar(NamedTuple):
    """Aicardi's polar coordinates of a pose: distance e, alpha = theta - phi, theta."""

    e: float
    alpha: float
    theta: float


def polar(p: Pose) -> Polar:
    """(e, alpha, theta) of the pose ``p`` about the target C3 = (0, 0, 0) (see the module)."""
    theta = math.atan2(p.x, -p.z)
    return Polar(math.hypot(p.x, p.z), wrap_angle(theta - p.phi), theta)


def regulator(q: Polar, gamma: float, k: float, h: float) -> tuple[float, float]:
    """(v, w) of the Aicardi et al. law for the polar coordinates ``q``."""
    a = q.alpha
    sinc = math.sin(a) / a if abs(a) > 1e-9 else 1.0
    v = gamma * q.e * math.cos(a)
    w = k * a + gamma * math.cos(a) * sinc * (a + h * q.theta)
    return v, w


class Pbvs(Law):
    """Measured pose -> Aicardi et al. (1995) -> (v, w)."""

    stop_message = "the stop condition of controller.law = pbvs holds"

    def __init__(self, alpha_e: float, gamma: float, k: float, h: float, stop_m: float,
                 stop_deg: float, v_max: float, w_max: float):
        self.needs = Needs(pose=True, alpha_e=alpha_e)
        self.gamma, self.k, self.h = gamma, k, h
        self.stop_m, self.stop_rad = stop_m, math.radians(stop_deg)
        self.v_max, self.w_max = v_max, w_max
        self._last = Command.halt(1, "hold", math.nan, math.nan)

    def reset(self, e13: float, e31: float, first: Reading) -> None:
        """Nothing to keep from the epipoles; the first pose must have been measured."""
        del e13, e31
        if not all(map(math.isfinite, (first.pose_x, first.pose_z, first.pose_phi))):
            raise ValueError("pbvs: the sensing measured no pose at the start")
        self._last = Command.halt(1, "hold", math.nan, math.nan)

    def __call__(self, t: float, r: Reading) -> Command:
        p = Pose(r.pose_x, r.pose_z, r.pose_phi)
        if not all(map(math.isfinite, p)):
            return self._last._replace(mode="hold")
        q = polar(p)
        if q.e < self.stop_m and abs(wrap_angle(p.phi)) < self.stop_rad:
            return Command.stopped(1, math.nan, math.nan)
        v, w = regulator(q, self.gamma, self.k, self.h)
        vs, ws = saturate(v, w, self.v_max, self.w_max)
        self._last = Command(vs, ws, v, w, 1, "polar", math.nan, math.nan)
        return self._last


def needs(scn: Scenario) -> Needs:
    c = scn.controller
    return Needs(pose=True, alpha_e=alpha_x(c.focal_mm, c.pixel_um))


def make(scn: Scenario) -> Pbvs:
    c, p = scn.controller, scn.controller.pbvs
    return Pbvs(alpha_x(c.focal_mm, c.pixel_um), p.gamma, p.k, p.h, p.stop_m, p.stop_deg,
                c.v_max, math.radians(c.w_max_deg))
