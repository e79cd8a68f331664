"""A user's own room (an MJCF file without the robot) with the project's P3-DX attached.

``robot_in_room(path)`` loads the room with ``mujoco.MjSpec``, attaches the robot of
``models/p3dx/p3dx.xml`` to its world body at the origin (empty prefix: the robot's names stay
those of the lab, so ``physics.World``'s named accessors work), compiles, and checks what would
make a run meaningless. ``check_start`` (for a ``World``) and ``check_plant_start`` (for a
``MujocoPlant``) check a start pose at reset time. Every failure is a ``RoomError`` of one line.

The room's frame is the lab's: the target camera C3 sits at the origin, 0.40 m above the floor,
looking along +X (paper z = X, x = -Y); starts lie behind it (X < 0). The room needs a floor under
the origin, a light, and textured surfaces in view. The robot's ``<option>`` integrator and
timestep replace the room's (the wheel servos and contacts are tuned for them).
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from epivs_mj.config import shipped
from epivs_mj.config.schema import ScenarioError
from epivs_mj.geometry import TARGET, Pose

__all__ = ["MAX_PENETRATION_M", "MIN_KEYPOINTS", "RoomError", "check_plant_start", "check_start",
           "count_keypoints", "robot_contacts", "robot_in_room", "robot_xml"]

#: A robot geom deeper than this in a room geom (other than a floor plane) is "inside" it (m).
MAX_PENETRATION_M = 0.01
#: Fewest ORB keypoints (``count_keypoints``) an onboard view at the start and the target needs.
MIN_KEYPOINTS = 50
#: The robot's root body; the bodies of its subtree are the robot.
ROBOT_BODY = "p3dx"


class RoomError(ScenarioError):
    """A user's room cannot hold the robot or a run; the message is one line naming what is
    missing."""


def robot_xml() -> Path:
    """The robot alone: ``models/p3dx/p3dx.xml``."""
    return shipped.models_dir() / "p3dx" / "p3dx.xml"


def _line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _names(spec: mujoco.MjSpec) -> dict[str, set[str]]:
    """Named elements of ``spec`` by kind (the world body left out)."""
    kinds = ("bodies", "joints", "geoms", "sites", "cameras", "lights", "actuators", "sensors",
             "materials", "textures", "meshes", "tendons")
    out = {}
    for kind in kinds:
        names = {e.name for e in getattr(spec, kind) if e.name}
        names.discard("world")
        out[kind] = names
    return out


_SINGULAR = {"bodies": "body", "joints": "joint", "geoms": "geom", "sites": "site",
             "cameras": "camera", "lights": "light", "actuators": "actuator", "sensors": "sensor",
             "materials": "material", "textures": "texture", "meshes": "mesh", "tendons": "tendon"}


#: The robot's names that World looks up first: a room holding them holds a robot.
_KEY_NAMES = (("joints", "root"), ("cameras", "onboard"), ("bodies", ROBOT_BODY))


def _load_room(path: Path) -> mujoco.MjSpec:
    if not path.is_file():
        raise RoomError(f"room {path}: no such file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RoomError(f"room {path} is not MJCF: XML parse error: {_line(exc)}") from None
    if root.tag != "mujoco":
        raise RoomError(f"room {path} is not MJCF: its root element is <{root.tag}>, not <mujoco>")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # noqa: BLE001 - mujoco raises ValueError; any failure is the file's
        raise RoomError(f"room {path} is not MJCF: {_line(exc)}") from None


def _check_room(spec: mujoco.MjSpec, robot: mujoco.MjSpec, name: str) -> None:
    mine, theirs = _names(spec), _names(robot)
    clash = [(k, n) for k in theirs for n in sorted(theirs[k] & mine[k])]
    clash = [f"{_SINGULAR[k]} '{n}'" for k, n in sorted(clash, key=lambda c: c not in _KEY_NAMES)]
    if clash:
        more = f" and {len(clash) - 4} more" if len(clash) > 4 else ""
        raise RoomError(f"room {name} already holds a robot (or names of its): "
                        f"{', '.join(clash[:4])}{more}; remove it, epivs-mj attaches "
                        "models/p3dx/p3dx.xml itself")
    head = spec.visual.headlight
    headlit = head.active != 0 and (np.any(np.asarray(head.ambient) > 0)
                                    or np.any(np.asarray(head.diffuse) > 0))
    if not spec.lights and not headlit:
        raise RoomError(f"room {name} has no light: add a <light> (or a <visual><headlight> "
                        "with non-zero ambient or diffuse)")
    if not any(t for m in spec.materials for t in m.textures):
        raise RoomError(f"room {name} has no texture: no <material> with a texture (the onboard "
                        "camera needs textured surfaces in view)")


def robot_in_room(room_xml: str | Path) -> mujoco.MjModel:
    """The compiled model of the room ``room_xml`` with the P3-DX attached at the origin (its
    names unchanged), or a ``RoomError``: the file is missing or not MJCF, it already holds a robot
    (or elements named like the robot's), it has no light or no texture, it does not compile with
    the robot, there is no floor under the origin, or the robot at the target (the origin, facing
    +X) is inside a room geom."""
    path = Path(room_xml).expanduser()
    spec = _load_room(path)
    robot = mujoco.MjSpec.from_file(str(robot_xml()))
    _check_room(spec, robot, path.name)
    spec.option.integrator = robot.option.integrator
    spec.option.timestep = robot.option.timestep
    handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda _msg: None)  # "empty prefix ... saved": we never save it
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            spec.attach(robot, prefix="", frame=spec.worldbody.add_frame())
            model = spec.compile()
    except Exception as exc:  # noqa: BLE001
        raise RoomError(f"room {path.name} does not compile with the robot: {_line(exc)}") from None
    finally:
        mujoco.set_mju_user_warning(handler)
    data = mujoco.MjData(model)
    _check_floor(model, data, path.name)
    mujoco.mj_resetData(model, data)
    mujoco.mj_forward(model, data)
    hits = robot_contacts(model, data)
    if hits:
        raise RoomError(f"room {path.name}: the robot at the target (the origin, facing +X) is "
                        f"inside {_hits_text(hits)}")
    return model


def _robot_geoms(model: mujoco.MjModel) -> np.ndarray:
    """(ngeom,) bool: the geoms of the robot's bodies."""
    root = model.body(ROBOT_BODY).id
    return model.body_rootid[model.geom_bodyid] == root


def _is_floor(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> bool:
    """A plane facing up: the floor, which the wheels stand on."""
    return (model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
            and data.geom_xmat[g].reshape(3, 3)[2, 2] > 0.99)


def _check_floor(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> None:
    """Sink the robot 5 mm at the origin: both wheels must touch something."""
    mujoco.mj_resetData(model, data)
    root = model.joint("root").qposadr[0]
    data.qpos[root + 2] = -0.005
    mujoco.mj_forward(model, data)
    wheels = {model.geom(n).id for n in ("left_wheel", "right_wheel")}
    robot = _robot_geoms(model)
    touched = set()
    for c in data.contact[: data.ncon]:
        g1, g2 = int(c.geom[0]), int(c.geom[1])
        for a, b in ((g1, g2), (g2, g1)):
            if a in wheels and not robot[b]:
                touched.add(a)
    if touched != wheels:
        raise RoomError(f"room {name} has no floor under the origin (the target): add a plane "
                        "geom at Z = 0 that collides (contype/conaffinity 1)")


def robot_contacts(model: mujoco.MjModel, data: mujoco.MjData,
                   max_penetration_m: float = MAX_PENETRATION_M) -> list[tuple[str, float]]:
    """(room geom name, penetration m) of each room geom, other than a floor plane, that a robot
    geom penetrates deeper than ``max_penetration_m`` in the state of ``data`` (after
    ``mj_forward``), deepest first."""
    robot = _robot_geoms(model)
    deepest: dict[int, float] = {}
    for c in data.contact[: data.ncon]:
        g1, g2 = int(c.geom[0]), int(c.geom[1])
        if robot[g1] == robot[g2] or -c.dist <= max_penetration_m:
            continue
        other = g2 if robot[g1] else g1
        if _is_floor(model, data, other):
            continue
        deepest[other] = max(deepest.get(other, 0.0), float(-c.dist))
    named = [(model.geom(g).name or f"geom #{g}", d) for g, d in deepest.items()]
    return sorted(named, key=lambda t: -t[1])


def _hits_text(hits: list[tuple[str, float]]) -> str:
    return ", ".join(f"geom '{n}' ({100 * d:.0f} cm deep)" for n, d in hits[:3])


def count_keypoints(image: np.ndarray) -> int:
    """ORB keypoints (``cv2.ORB_create(nfeatures=2000)``) of an RGB or gray uint8 image: how much
    texture a view holds (at most 2000)."""
    import cv2

    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    return len(cv2.ORB_create(nfeatures=2000).detect(gray, None))


def _pose_text(pose: Pose) -> str:
    return f"(x {pose.x:.2f} m, z {pose.z:.2f} m, phi {math.degrees(pose.phi):.0f} deg)"


def check_start(world, pose: Pose, *, render: Callable[[], np.ndarray] | None = None,
                min_keypoints: int = MIN_KEYPOINTS,
                max_penetration_m: float = MAX_PENETRATION_M) -> None:
    """Check the start ``pose`` (paper frame) of a ``physics.World`` in a room; raise ``RoomError``
    when the robot there is inside a room geom (deeper than ``max_penetration_m``, floor planes
    aside), or when the onboard view at the target or at the start holds fewer than
    ``min_keypoints`` ORB keypoints. ``render`` returns the onboard image (RGB) of the world's
    current state (default: a ``rendering.Renderer`` of the world's model, closed after). Leaves
    the world reset at ``pose`` (``World.set_pose``)."""
    world.set_pose(pose)
    hits = robot_contacts(world.model, world.data, max_penetration_m)
    if hits:
        raise RoomError(f"the start {_pose_text(pose)} is inside {_hits_text(hits)}")
    if min_keypoints <= 0:
        return
    own = None
    if render is None:
        from epivs_mj.world.rendering import Renderer

        own = Renderer(world.model)

        def render() -> np.ndarray:
            return own.render(world.data, "onboard")

    try:
        for where, p in (("the target", TARGET), (f"the start {_pose_text(pose)}", pose)):
            world.set_pose(p)
            n = count_keypoints(render())
            if n < min_keypoints:
                raise RoomError(f"too little texture in view at {where}: {n} ORB keypoints, "
                                f"fewer than {min_keypoints}")
    finally:
        world.set_pose(pose)
        if own is not None:
            own.close()


def check_plant_start(plant, pose: Pose, **kwargs) -> None:
    """``check_start`` for a ``MujocoPlant`` (its world and renderer; an active occlusion fault is
    left out of the check); leaves the plant reset at ``pose``."""
    saved, plant.occlusion = plant.occlusion, None
    try:
        check_start(plant.world, pose, render=lambda: plant.render("onboard"), **kwargs)
    finally:
        plant.occlusion = saved
