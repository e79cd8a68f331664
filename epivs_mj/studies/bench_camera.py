"""The cost of a real camera's effects per onboard frame, for ``epivs-mj bench``.

Each effect alone, and the webcam of ``scenarios/rendered/webcam.toml`` with all of them, on the
MuJoCo plant turning and driving (so that blur and the rolling shutter have motion to warp): the
median wall time of ``plant.render("onboard")`` (the render, wider and with its depth where the
effect needs them, and ``RealCamera.frame``) less that of the ideal camera's frame.
"""

from __future__ import annotations

import time
from typing import Any

from epivs_mj.studies.bench_setup import median

#: The effects timed, each a ``CameraEffects`` keyword set; "all" is the webcam's.
EFFECTS: dict[str, dict[str, Any]] = {
    "lens (k1 -0.25)": {"distortion": (-0.25, 0.05, 0.0, 0.0, 0.0)},
    "exposure 15 ms": {"exposure_s": 0.015},
    "readout 25 ms": {"readout_s": 0.025},
    "light drift and flicker": {"drift_per_s": -0.01, "flicker_hz": 100.0, "flicker_amp": 0.1},
    "auto exposure": {"auto_exposure": True},
    "pixel noise": {"full_well_e": 6000.0, "read_noise_e": 4.0},
}
EFFECTS["all (webcam)"] = {k: v for e in EFFECTS.values() for k, v in e.items()}
#: The budget of all effects together (ms per frame).
BUDGET_MS = 3.0


def _frame_ms(effects, frames: int) -> float:
    """Median ms of one onboard frame of a plant with ``effects`` (None: the ideal camera)."""
    from epivs_mj.geometry import Camera, Pose
    from epivs_mj.world.plant_mujoco import MujocoPlant

    plant = MujocoPlant(Camera(640, 480, 6.0, 10.0), effects=effects)
    try:
        plant.reset(Pose(0.8, -2.5, 0.17))
        plant.set_command(0.2, 0.4)
        plant.step(50)
        plant.render("onboard")  # the GL context and the lens map, once
        times = []
        for _ in range(frames):
            plant.step(50)
            t0 = time.perf_counter()
            plant.render("onboard")
            times.append((time.perf_counter() - t0) * 1e3)
    finally:
        plant.close()
    return median(times)


def camera_costs(frames: int = 15) -> dict[str, Any]:
    """The ideal frame's ms and each effect's extra ms per frame (``EFFECTS``)."""
    from epivs_mj.world.real_camera import CameraEffects

    ideal = _frame_ms(None, frames)
    out: dict[str, Any] = {"ideal_frame_ms": ideal, "budget_ms": BUDGET_MS, "extra_ms": {}}
    for name, kw in EFFECTS.items():
        out["extra_ms"][name] = _frame_ms(CameraEffects(**kw), frames) - ideal
    out["all_within_budget"] = out["extra_ms"]["all (webcam)"] <= BUDGET_MS
    return out


def text(res: dict[str, Any]) -> list[str]:
    """The lines ``epivs-mj bench`` prints."""
    extra = ", ".join(f"{k} {v:+.2f}" for k, v in res["extra_ms"].items())
    verdict = "met" if res["all_within_budget"] else "MISSED"
    return [f"real camera, extra ms per onboard frame (ideal frame {res['ideal_frame_ms']:.2f} ms): "
            f"{extra}; all together vs budget {res['budget_ms']:g} ms -> {verdict}"]
