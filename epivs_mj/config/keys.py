"""The keys file of a taught route: ``keys.json`` and its key images.

A route is a start pose and keys 0..n-1, each an image taken while the robot drove the taught path,
and its true pose (kept for evaluation and for the ideal sensings only; the rendered loop uses the
images alone). ``epivs_mj.route.teach`` writes the file, a scenario's ``route.keys_dir`` names one.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from epivs_mj.geometry import Pose, wrap_angle
from epivs_mj.outputs import record


class Key(NamedTuple):
    """One key of a route: its index, true pose (scene frame), image (RGB, or None), and the
    path the teach drove to it from the key before (or the start), as its odometry measured it."""

    index: int
    pose: Pose
    image: np.ndarray | None = None
    odometry_m: float = math.nan


class Route(NamedTuple):
    """A taught route: the start pose, the keys, and the taught path (N, 3) x, z, phi."""

    start: Pose
    keys: tuple[Key, ...]
    path: np.ndarray


class RouteError(ValueError):
    """A keys folder that cannot be used (one line for the user)."""


def _pose_dict(p: Pose) -> dict:
    return {"x_m": p.x, "z_m": p.z, "phi_deg": math.degrees(wrap_angle(p.phi))}


def _pose_of(d: dict) -> Pose:
    return Pose(float(d["x_m"]), float(d["z_m"]), math.radians(float(d["phi_deg"])))


def write(route: Route, folder: Path, scn=None) -> Path:
    """``folder/keys.json`` (start, one entry per key: index, image file, true pose as x_m, z_m,
    phi_deg, kept for evaluation only; the taught path) and ``folder/key_NNN.png``."""
    import cv2

    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise record.write_error(exc, folder) from None
    entries = []
    for k in route.keys:
        name = ""
        if k.image is not None:
            name = f"key_{k.index:03d}.png"  # imwrite's bytes; a failure named (record.WriteError)
            _, png = cv2.imencode(".png", cv2.cvtColor(k.image, cv2.COLOR_RGB2BGR))
            record.write_atomic(folder / name, png.tobytes())
        entries.append({"index": k.index, "image": name, **_pose_dict(k.pose),
                        "odometry_m": k.odometry_m})
    doc = {"start": _pose_dict(route.start), "keys": entries,
           "path": [[float(p[0]), float(p[1])] for p in route.path]}
    if scn is not None:
        doc["scene"] = scn.scene
        doc["key_spacing_m"] = scn.route.key_spacing_m
        doc["key_turn_deg"] = scn.route.key_turn_deg
        doc["camera"] = {"width": scn.camera.width, "height": scn.camera.height,
                         "focal_mm": scn.camera.focal_mm, "pixel_um": scn.camera.pixel_um}
    record.write_json(folder / "keys.json", doc)
    return folder / "keys.json"


def load(folder: str | Path, images: bool) -> Route:
    """The route of ``folder/keys.json`` (with the key images when ``images``)."""
    import cv2

    folder = Path(folder)
    try:
        doc = json.loads((folder / "keys.json").read_text())
        keys = []
        for i, e in enumerate(doc["keys"]):
            img = None
            if images:
                if not e.get("image"):
                    raise RouteError(f"{folder}/keys.json: key {i} has no image (taught without "
                                     "rendering); teach it again with sensing = 'rendered'")
                bgr = cv2.imread(str(folder / e["image"]), cv2.IMREAD_COLOR)
                if bgr is None:
                    raise RouteError(f"{folder / e['image']}: missing or not an image")
                img = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            odo = e.get("odometry_m")
            keys.append(Key(int(e.get("index", i)), _pose_of(e), img,
                            float(odo) if odo is not None else math.nan))
        path = np.array([[p[0], p[1], 0.0] for p in doc.get("path", [])]).reshape(-1, 3)
        start = _pose_of(doc["start"])
    except FileNotFoundError:
        raise RouteError(f"{folder}: no keys.json (write one with `epivs-mj teach`)") from None
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as exc:
        if isinstance(exc, RouteError):
            raise
        raise RouteError(f"{folder}/keys.json: malformed ({type(exc).__name__}: {exc})") from None
    if not keys:
        raise RouteError(f"{folder}/keys.json: no keys")
    return Route(start, tuple(keys), path)


def blanked(key: Key) -> Key:
    """``key`` with its view hidden (``faults.hidden_key``, rendered sensing): a uniform grey
    image, which shares no corner with any view."""
    img = np.full_like(key.image, 128) if key.image is not None else None
    return key._replace(image=img)
