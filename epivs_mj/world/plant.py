"""Plants: what moves when the controller commands (v, w).

Every plant offers the same small interface (``Plant``); the loop owns the clock and only ever calls
``reset``, ``set_command``, ``step`` and the read accessors. ``KinematicPlant`` is the unicycle of
eq. (2), integrated exactly for piecewise-constant inputs. The MuJoCo robot lives in
``epivs_mj.world.plant_mujoco``.
"""

from __future__ import annotations

import math
from typing import Protocol

from epivs_mj.geometry import Pose


class Plant(Protocol):
    """The interface the loop drives. Times in seconds, angles in radians, speeds in SI."""

    timestep: float

    def reset(self, pose: Pose) -> None:
        """Place the camera at ``pose`` (target frame of eq. 2), at rest, time 0."""

    def set_command(self, v: float, w: float) -> None:
        """Hold the body command (v m/s, w rad/s) until the next call."""

    def step(self, n: int) -> None:
        """Advance ``n`` timesteps under the held command."""

    def pose(self) -> Pose:
        """True camera pose in the target frame."""

    def wheel_speeds(self) -> tuple[float, float, float, float]:
        """(left commanded, right commanded, left achieved, right achieved) wheel speeds (rad/s)."""

    def warning(self) -> str | None:
        """A named physics problem since reset (e.g. a MuJoCo warning), or None."""

    def close(self) -> None:
        """Release resources."""


#: Pioneer 3-DX wheel radius and axle track (m), used to report wheel speeds of the ideal plant.
WHEEL_RADIUS = 0.0975
AXLE_TRACK = 0.33


def wheel_speeds_from_command(v: float, w: float, radius: float = WHEEL_RADIUS,
                              track: float = AXLE_TRACK) -> tuple[float, float]:
    """Differential-drive inverse kinematics: (left, right) wheel speeds (rad/s) for (v, w)."""
    return (v - 0.5 * track * w) / radius, (v + 0.5 * track * w) / radius


class KinematicPlant:
    """The unicycle of eq. (2): x' = -sin(phi) v, z' = cos(phi) v, phi' = w.

    Integrated in closed form (circular arcs) over each call of ``step``, so the result does not
    depend on the timestep; ``timestep`` only sets the grid on which commands may change.
    """

    def __init__(self, timestep: float = 0.001):
        self.timestep = timestep
        self.occlusion = None  # no camera: nothing to occlude
        self._x = self._z = self._phi = 0.0
        self._v = self._w = 0.0

    def reset(self, pose: Pose) -> None:
        self._x, self._z, self._phi = float(pose.x), float(pose.z), float(pose.phi)
        self._v = self._w = 0.0

    def set_command(self, v: float, w: float) -> None:
        self._v, self._w = float(v), float(w)

    def step(self, n: int) -> None:
        dt = n * self.timestep
        v, w, phi = self._v, self._w, self._phi
        if abs(w * dt) < 1e-9:
            self._x -= math.sin(phi + 0.5 * w * dt) * v * dt
            self._z += math.cos(phi + 0.5 * w * dt) * v * dt
        else:
            phi1 = phi + w * dt
            self._x += v / w * (math.cos(phi1) - math.cos(phi))
            self._z += v / w * (math.sin(phi1) - math.sin(phi))
        self._phi = phi + w * dt

    def pose(self) -> Pose:
        return Pose(self._x, self._z, self._phi)

    def wheel_speeds(self) -> tuple[float, float, float, float]:
        left, right = wheel_speeds_from_command(self._v, self._w)
        return left, right, left, right

    def warning(self) -> str | None:
        return None

    def close(self) -> None:
        pass

