"""The cost of the image front ends per frame, for ``epivs-mj bench``: the coded corners beside
each generic detector (``vision.front``), in the lab and in the gallery.

A scripted drive (0.3 m/s, 0.05 rad/s, 10 Hz) of the MuJoCo plant from (0.8, -2.5, 10 deg): the
target image I3 and I1 taken as a run takes them, then each frame's ``front.update`` (tracking,
re-detection, identities) timed; the median ms per frame and the tracks that hold an I3 identity
at the end. The frames are rendered once per scene and shared by the front ends.
"""

from __future__ import annotations

import time
from typing import Any

from epivs_mj.config import auto
from epivs_mj.config.schema import AUTO
from epivs_mj.config.tables import CODED_SCENES
from epivs_mj.studies.bench_setup import median

#: (scene, features) pairs timed; the coded corners need the lab's codes.
FRONTS = (("lab", "coded"), ("lab", "sift"), ("lab", "orb"), ("lab", "akaze"), ("gallery", "sift"),
          ("gallery", "orb"), ("gallery", "akaze"))


def _frames(scene: str, n: int) -> tuple[Any, list]:
    """I3 and ``n`` + 1 onboard frames of the scripted drive in ``scene``."""
    from epivs_mj.geometry import TARGET, Camera, Pose
    from epivs_mj.world.plant_mujoco import MujocoPlant

    plant = MujocoPlant(Camera(640, 480, 6.0, 10.0), scene=scene)
    try:
        plant.reset(TARGET)
        i3 = plant.render("onboard")
        plant.reset(Pose(0.8, -2.5, 0.17))
        plant.set_command(0.3, 0.05)
        frames = [plant.render("onboard")]
        for _ in range(n):
            plant.step(50)
            frames.append(plant.render("onboard"))
    finally:
        plant.close()
    return i3, frames


def front_costs(frames: int = 20) -> dict[str, Any]:
    """{"scene/features": {"update_ms": median, "target_ids": n}} over a drive of ``frames``."""
    from epivs_mj.vision.front import front_of
    from epivs_mj.vision.keypoints import available
    from epivs_mj.vision.params import VisionParams

    out: dict[str, Any] = {}
    shots = {s: _frames(s, frames) for s in {s for s, _ in FRONTS}}
    for scene, feats in FRONTS:
        if feats != "coded" and not available(feats):
            continue
        i3, imgs = shots[scene]
        desc = auto.descriptors(AUTO, scene in CODED_SCENES)  # as a scenario's default
        front = front_of(feats, VisionParams(layout=scene, descriptors=desc))
        i3_ids = set(front.target(i3)[0].tolist())
        front.start(imgs[0])
        times = []
        for img in imgs[1:]:
            t0 = time.perf_counter()
            front.update(img)
            times.append((time.perf_counter() - t0) * 1e3)
        held = len(set(front.ids.tolist()) & i3_ids)
        out[f"{scene}/{feats}"] = {"update_ms": median(times), "target_ids": held}
    return out


def text(res: dict[str, Any]) -> list[str]:
    """The line ``epivs-mj bench`` prints."""
    cells = ", ".join(f"{k} {v['update_ms']:.1f} ({v['target_ids']} I3 ids)" for k, v in res.items())
    return [f"image front end, ms per frame (tracking, re-detection, identities): {cells}"]
