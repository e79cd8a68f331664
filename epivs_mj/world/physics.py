"""The one wrapper around MuJoCo's model and data: named accessors only (dm_control style).

Frame mapping (the paper's target frame <-> MuJoCo world; the target camera C3 sits at the world
origin X = Y = 0 at camera height, looking along +X):

    paper z = X,  paper x = -Y,  paper y (down) = CAMERA_HEIGHT - Z,  paper phi = yaw about +Z.

A robot yawed by phi drives along (cos phi, sin phi) in (X, Y), i.e. along (-sin phi, cos phi) in
the paper's (x, z), as eq. (2) wants. The camera is on the vertical rotation axis (above the axle
midpoint), so the robot's and the camera's planar poses coincide; ``camera_pose`` reads the
camera itself. MuJoCo cameras look along their -z with image x right and image y up; the onboard
camera's image x is the robot's -Y (its right), which the paper's image x is.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # mujoco reads it once, at import (see rendering.py)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from epivs_mj.config import shipped  # noqa: E402
from epivs_mj.geometry import Camera, Pose  # noqa: E402
from epivs_mj.world.boards import CAMERA_HEIGHT  # noqa: E402
from epivs_mj.world.plant import AXLE_TRACK, WHEEL_RADIUS  # noqa: E402

__all__ = ["CAMERA_HEIGHT", "World", "is_room_file", "models_dir", "scene_path", "paper_to_mujoco",
           "mujoco_to_paper"]

ONBOARD = "onboard"
OVERVIEW = "overview"
_WHEELS = ("left_wheel", "right_wheel")
_WHEEL_GEOMS = ("left_wheel", "right_wheel")


def models_dir() -> Path:
    """The ``models/`` folder (``$EPIVS_MJ_MODELS`` overrides it): in a checkout, an editable
    install or a wheel (``shipped.models_dir``)."""
    return shipped.models_dir()


#: The scene file of each world a scenario's ``scene`` names (``patterns.layout`` gives its boards;
#: the gallery has none: natural textures only).
SCENE_FILES = {"lab": "scene.xml", "route": "scene_route.xml", "gallery": "scene_gallery.xml"}


def is_room_file(scene: str | Path) -> bool:
    """Whether ``scene`` names a user's own room (an MJCF file without the robot): any path
    ending in ".xml" (``room.robot_in_room`` attaches the robot to it)."""
    return str(scene).endswith(".xml")


def scene_path(scene: str = "lab") -> Path:
    """Path of the world ``scene`` names: ``models/p3dx/scene.xml`` (the lab),
    ``models/p3dx/scene_route.xml`` (the route room), ``models/p3dx/scene_gallery.xml`` (the
    gallery), or, for a path ending in ".xml", that file (a user's room, ``is_room_file``)."""
    if is_room_file(scene):
        return Path(scene).expanduser()
    try:
        return models_dir() / "p3dx" / SCENE_FILES[scene]
    except KeyError:
        raise ValueError(f"unknown scene {scene!r} (one of {', '.join(SCENE_FILES)}, or a room "
                         "file ending in .xml)") from None


def paper_to_mujoco(points: np.ndarray) -> np.ndarray:
    """Paper-frame points (N, 3) = (x, y down, z) to MuJoCo world (X, Y, Z) = (z, -x, h - y)."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    return np.column_stack((p[:, 2], -p[:, 0], CAMERA_HEIGHT - p[:, 1]))


def mujoco_to_paper(points: np.ndarray) -> np.ndarray:
    """MuJoCo world points (N, 3) to the paper frame (x, y down, z) = (-Y, h - Z, X)."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    return np.column_stack((-p[:, 1], CAMERA_HEIGHT - p[:, 2], p[:, 0]))


class World:
    """MuJoCo model + data of a scene (``scene_path(scene)``, or the file ``path``) with named
    accessors for the robot and its camera. A ``scene`` ending in ".xml" is a user's room without
    the robot: ``room.robot_in_room`` attaches it (``room.RoomError`` when it cannot)."""

    def __init__(self, camera: Camera | None = None, *, path: str | Path | None = None,
                 timestep: float | None = None, wheel_friction_scale: float = 1.0,
                 scene: str = "lab"):
        self.scene = scene
        if path is None and is_room_file(scene):
            from epivs_mj.world.room import robot_in_room  # a user's room: the robot attached

            self.model = robot_in_room(scene)
        else:
            self.model = mujoco.MjModel.from_xml_path(str(path or scene_path(scene)))
        if timestep is not None:
            self.model.opt.timestep = timestep
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, ONBOARD)
        self._root = m.joint("root")
        self._wheel_joints = [m.joint(n) for n in _WHEELS]
        self._actuators = [m.actuator(n) for n in _WHEELS]
        self._wheel_geoms = [m.geom(n).id for n in _WHEEL_GEOMS]
        self._friction0 = m.geom_friction[self._wheel_geoms].copy()
        self._cmd = (0.0, 0.0)
        self._saved: dict[int, mujoco.MjData] = {}  # snapshot buffers, by slot
        self._warn0 = np.zeros(len(self.data.warning), dtype=int)
        if camera is not None:
            self.set_camera(camera)
        self.set_wheel_friction_scale(wheel_friction_scale)
        self._rest_z = self._settle_height()
        self.set_pose(Pose(0.0, 0.0, 0.0))

    # --- configuration ---------------------------------------------------------------------

    @property
    def timestep(self) -> float:
        """Physics timestep (s)."""
        return float(self.model.opt.timestep)

    def set_camera(self, camera: Camera) -> None:
        """Give the onboard camera the intrinsics of ``camera`` exactly (sensor-size form).

        sensorsize = (W, H) * pixel, focal = f, principal offset = -principal_px * pixel (m), so
        alpha = f / pixel and the principal point sits principal_px from the image centre. The
        signs were measured: a positive MuJoCo offset moves the image content toward -x (left)
        and toward -y (up, in the paper's y-down image), so both offsets are negated.
        """
        pix = camera.pixel_um * 1e-6
        f = camera.focal_mm * 1e-3
        x0, y0 = camera.principal_px
        c = self._cam
        self.model.cam_resolution[c] = (camera.width, camera.height)
        self.model.cam_sensorsize[c] = (camera.width * pix, camera.height * pix)
        self.model.cam_intrinsic[c] = (f, f, -x0 * pix, -y0 * pix)
        self.model.cam_fovy[c] = math.degrees(2.0 * math.atan(0.5 * camera.height / camera.alpha))
        self.camera = camera

    def set_wheel_friction_scale(self, scale: float) -> None:
        """Scale the sliding friction of both driven wheels (fault injection); 1 is nominal."""
        fr = self._friction0.copy()
        fr[:, 0] *= scale
        self.model.geom_friction[self._wheel_geoms] = fr

    def camera_height(self) -> float:
        """Height of the onboard camera above the floor in the model (m), at the current state."""
        return float(self.data.cam_xpos[self._cam][2])

    # --- state -----------------------------------------------------------------------------

    def _settle_height(self) -> float:
        """Resting height of the root frame on the floor (m): let the robot settle once."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._root.qposadr[0] + 2] = 0.001
        mujoco.mj_forward(self.model, self.data)
        for _ in range(int(round(1.0 / self.timestep))):
            mujoco.mj_step(self.model, self.data)
        return float(self.data.qpos[self._root.qposadr[0] + 2])

    def set_pose(self, pose: Pose) -> None:
        """Place the robot so that its camera is at ``pose`` (paper frame), at rest, time 0."""
        mujoco.mj_resetData(self.model, self.data)
        a = self._root.qposadr[0]
        self.data.qpos[a : a + 3] = (pose.z, -pose.x, self._rest_z)
        self.data.qpos[a + 3 : a + 7] = (math.cos(pose.phi / 2), 0.0, 0.0, math.sin(pose.phi / 2))
        self._cmd = (0.0, 0.0)
        self.data.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._warn0 = self.data.warning.number.copy()

    def qpos(self) -> np.ndarray:
        """A copy of the generalised positions: all that an image of the state depends on."""
        return self.data.qpos.copy()

    def snapshot(self, slot: int = 0) -> tuple[mujoco.MjData, tuple[float, float]]:
        """The whole state (a copy of the data, and the held command), for ``restore``; one at a
        time in each ``slot`` (its buffer is reused)."""
        if slot not in self._saved:
            self._saved[slot] = mujoco.MjData(self.model)
        saved = self._saved[slot]
        mujoco.mj_copyData(saved, self.model, self.data)
        return saved, self._cmd

    def restore(self, snap: tuple[mujoco.MjData, tuple[float, float]]) -> None:
        """Return to a ``snapshot`` exactly: stepping on from it repeats the same numbers."""
        saved, self._cmd = snap
        mujoco.mj_copyData(self.data, self.model, saved)

    def camera_pose(self) -> Pose:
        """True planar pose of the onboard camera in the paper frame, from its xpos / xmat."""
        p = self.data.cam_xpos[self._cam]
        fwd = -self.data.cam_xmat[self._cam].reshape(3, 3)[:, 2]  # camera looks along its -z
        return Pose(float(-p[1]), float(p[0]), math.atan2(fwd[1], fwd[0]))

    def body_velocity(self) -> tuple[float, float]:
        """(v, w) of the robot: forward speed (m/s) along its heading and yaw rate (rad/s)."""
        a = self._root.dofadr[0]
        lin = self.data.qvel[a : a + 3]  # world frame for a free joint
        w = float(self.data.qvel[a + 5])  # angular velocity is in the body frame; z ~ world z
        phi = self.camera_pose().phi
        return float(lin[0] * math.cos(phi) + lin[1] * math.sin(phi)), w

    @property
    def time(self) -> float:
        """Simulated time since the last ``set_pose`` (s)."""
        return float(self.data.time)

    # --- actuation -------------------------------------------------------------------------

    def set_command(self, v: float, w: float) -> None:
        """Body command (v m/s, w rad/s) -> wheel speeds by differential-drive inverse
        kinematics, (v -+ w L / 2) / r, each clipped to its actuator's ctrlrange."""
        self._cmd = (float(v), float(w))
        left = (v - 0.5 * AXLE_TRACK * w) / WHEEL_RADIUS
        right = (v + 0.5 * AXLE_TRACK * w) / WHEEL_RADIUS
        for act, q in zip(self._actuators, (left, right), strict=True):
            lo, hi = self.model.actuator_ctrlrange[act.id]
            self.data.ctrl[act.id] = min(max(q, lo), hi)

    def wheel_speeds(self) -> tuple[float, float, float, float]:
        """(left commanded, right commanded, left achieved, right achieved) wheel speeds (rad/s).

        Commanded values are after clipping to the ctrlrange.
        """
        cmd = [float(self.data.ctrl[a.id]) for a in self._actuators]
        got = [float(self.data.qvel[j.dofadr[0]]) for j in self._wheel_joints]
        return cmd[0], cmd[1], got[0], got[1]

    def wheel_speed_limit(self) -> float:
        """Largest wheel speed an actuator accepts (rad/s)."""
        return float(np.min(np.abs(self.model.actuator_ctrlrange[[a.id for a in self._actuators]])))

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps under the held controls.

        ``mj_step`` leaves positions (xpos, cam_xpos) computed before its last integration, one step
        stale; ``mj_forward`` brings them to the new state so poses and renders are current.
        """
        mujoco.mj_step(self.model, self.data, nstep=int(n))
        mujoco.mj_forward(self.model, self.data)

    def warnings(self) -> list[str]:
        """Names of the MuJoCo warnings that fired since the last ``set_pose`` (e.g. 'BADQACC')."""
        fired = np.flatnonzero(self.data.warning.number > self._warn0)  # one array read
        return [mujoco.mjtWarning(i).name.removeprefix("mjWARN_") for i in fired]
