"""Cross-key checks: what a scenario must hold to run that no single key can express
(``check_runnable``; one-line ``ScenarioError``)."""

from __future__ import annotations

import math
from pathlib import Path

from epivs_mj.config import auto
from epivs_mj.config.laws import PAPER_LAW
from epivs_mj.config.schema import ScenarioError, shown
from epivs_mj.config.tables import CODED_SCENES, MAX_ROUTE_M, Scenario, is_room_file
from epivs_mj.geometry import lens_reach


def check_runnable(scn: Scenario, where: str = "scenario") -> None:
    """Cross-key checks that a single key cannot express (one-line ``ScenarioError``)."""
    s = scn.start
    if scn.faults.hidden_key >= 0 and not scn.route.active:
        raise ScenarioError(f"{where}: faults.hidden_key: only a route run has keys ([route])")
    if scn.route.active:
        _check_route(scn, where)
    elif math.hypot(s.x, s.z) < 1e-9:
        raise ScenarioError(f"{where}: start: the start is at the target; nothing to do")
    elif math.hypot(s.x, s.z) > scn.limits.max_distance_m:
        raise ScenarioError(f"{where}: start: {math.hypot(s.x, s.z):g} m from the target, beyond "
                            f"limits.max_distance_m = {scn.limits.max_distance_m:g}")
    if s.x == 0.0 and not scn.route.active:
        raise ScenarioError(
            f"{where}: start.x: a start on the target's optical axis (x = 0) leaves depth "
            "unobservable from the epipoles (e12 = e13 all the way); move it off the axis")
    if scn.sensing == "rendered" and scn.plant != "mujoco":
        raise ScenarioError(f"{where}: sensing: 'rendered' needs plant = 'mujoco'")
    cam = scn.camera
    if abs(cam.principal_px[0]) > cam.width / 2 or abs(cam.principal_px[1]) > cam.height / 2:
        raise ScenarioError(f"{where}: camera.principal_px: {list(cam.principal_px)} lies outside the "
                            f"{cam.width}x{cam.height} image (at most half its width and height off "
                            "the centre)")
    _check_real_camera(scn, where)
    _check_scene(scn, where)
    if scn.faults.wheel_friction_scale != 1.0 and scn.plant != "mujoco":
        raise ScenarioError(f"{where}: faults.wheel_friction_scale: wheel slip needs plant = 'mujoco'")
    dt = scn.sim.timestep_s
    for key, span in (("camera.rate_hz", 1.0 / scn.camera.rate_hz),
                      ("camera.latency_s", scn.camera.latency_s)):
        n = span / dt
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or (key == "camera.rate_hz" and round(n) < 1):
            raise ScenarioError(
                f"{where}: {key}: {span:g} s is not a whole number of sim.timestep_s ({dt:g} s)")


def _check_route(scn: Scenario, where: str) -> None:
    """A route run: a path to teach or keys to repeat (not both), and the paper's law."""
    r = scn.route
    if r.waypoints and r.keys_dir:
        raise ScenarioError(f"{where}: route: give route.waypoints (teach, then repeat) or "
                            "route.keys_dir (repeat taught keys), not both")
    if r.waypoints:
        if len(r.waypoints) < 2:
            raise ScenarioError(f"{where}: route.waypoints: a path needs at least 2 points")
        legs = [math.dist(a, b) for a, b in zip(r.waypoints, r.waypoints[1:], strict=False)]
        if min(legs) < 1e-6:
            raise ScenarioError(f"{where}: route.waypoints: two consecutive points coincide")
        if sum(legs) < r.key_spacing_m:
            raise ScenarioError(f"{where}: route.waypoints: the path ({sum(legs):.2f} m) is shorter "
                                f"than route.key_spacing_m = {r.key_spacing_m:g}")
        if sum(legs) > MAX_ROUTE_M:
            raise ScenarioError(f"{where}: route.waypoints: the path ({sum(legs):.6g} m) is longer "
                                f"than {MAX_ROUTE_M:g} m")
    if r.keys_dir:
        if not (Path(r.keys_dir) / "keys.json").is_file():
            raise ScenarioError(f"{where}: route.keys_dir: {shown(r.keys_dir)} holds no keys.json "
                                "(write one with `epivs-mj teach`)")
        from epivs_mj.config.keys import RouteError, load

        try:
            load(r.keys_dir, images=scn.sensing == "rendered")
        except RouteError as exc:
            raise ScenarioError(f"{where}: route.keys_dir: {exc}") from None
    if scn.faults.hidden_key >= 0 and scn.sensing != "rendered":
        raise ScenarioError(f"{where}: faults.hidden_key: hiding a key's view needs sensing = "
                            "'rendered' (the ideal sensings take no key image)")
    if scn.controller.law != PAPER_LAW:
        raise ScenarioError(f"{where}: route: a route runs the paper's law (controller.law = "
                            f"{PAPER_LAW!r}), not {scn.controller.law!r}")


#: The keys of a real camera's effects (``world.real_camera``), each off at its default.
REAL_CAMERA_KEYS = ("camera.distortion", "camera.exposure_s", "camera.readout_s",
                    "camera.auto_exposure", "camera.full_well_e", "camera.read_noise_e",
                    "light.scale", "light.dir_deg", "light.drift_per_s", "light.flicker_amp",
                    "target.light_scale", "target.light_dir_deg")


def real_camera_keys(scn: Scenario) -> list[str]:
    """The real-camera keys of ``scn`` that are not at their off default."""
    c, li, t = scn.camera, scn.light, scn.target
    on = {"camera.distortion": any(c.distortion), "camera.exposure_s": c.exposure_s > 0,
          "camera.readout_s": c.readout_s > 0, "camera.auto_exposure": c.auto_exposure,
          "camera.full_well_e": c.full_well_e > 0, "camera.read_noise_e": c.read_noise_e > 0,
          "light.scale": li.scale != 1.0, "light.dir_deg": li.dir_deg != 0.0,
          "light.drift_per_s": li.drift_per_s != 0.0,
          "light.flicker_amp": li.flicker_amp > 0 and li.flicker_hz > 0,
          "target.light_scale": t.light_scale != 1.0, "target.light_dir_deg": t.light_dir_deg != 0.0}
    return [k for k in REAL_CAMERA_KEYS if on[k]]


def _check_real_camera(scn: Scenario, where: str) -> None:
    """A real camera's effects act on rendered frames, within one frame period, and a lens whose
    radial map keeps growing out to the frame's corners (it would fold the image otherwise)."""
    keys = real_camera_keys(scn)
    if keys and scn.sensing != "rendered":
        raise ScenarioError(f"{where}: {keys[0]}: a real camera's effects act on rendered frames; "
                            "they need sensing = 'rendered'")
    c = scn.camera
    if c.read_noise_e > 0 and c.full_well_e <= 0:
        raise ScenarioError(f"{where}: camera.read_noise_e: read noise needs camera.full_well_e "
                            "(the electrons at 255) > 0")
    period = 1.0 / c.rate_hz
    for key in ("exposure_s", "readout_s"):
        if getattr(c, key) > period + 1e-12:
            raise ScenarioError(f"{where}: camera.{key}: {getattr(c, key):g} s is longer than a frame "
                                f"period (1 / camera.rate_hz = {period:g} s)")
    # the frame's farthest corner from the principal point, normalised by alpha
    corner = math.hypot((c.width - 1) / 2 + abs(c.principal_px[0]),
                        (c.height - 1) / 2 + abs(c.principal_px[1])) / c.camera.alpha
    for key, dist in (("camera.distortion", c.distortion),
                      ("controller.distortion", scn.controller.distortion)):
        reach = lens_reach(dist)
        if any(dist) and reach < corner:
            raise ScenarioError(
                f"{where}: {key}: {list(dist)} folds the image: the radius it maps to stops "
                f"growing at {reach * c.camera.alpha:.0f} px from the principal point, inside the "
                f"frame (its corners are {corner * c.camera.alpha:.0f} px out; k1 alone must be "
                f">= {-4.0 / (27.0 * corner ** 2):.3f} for this camera, or a k2 > 0 keeps it "
                "growing)")


def _check_scene(scn: Scenario, where: str) -> None:
    """A user's room exists and is driven by the MuJoCo plant; the codes are matched where the
    scene has them; PnP (pbvs) and the patterns' point cloud need coded boards."""
    coded = scn.scene in CODED_SCENES
    if is_room_file(scn.scene):
        if not Path(scn.scene).is_file():
            raise ScenarioError(f"{where}: scene: {shown(scn.scene)}: no such MJCF room file")
        if scn.plant != "mujoco":
            raise ScenarioError(f"{where}: scene: a user's room needs plant = 'mujoco'")
    feats = auto.features(scn.vision.features, coded)
    if feats == "coded" and not coded and scn.sensing == "rendered":
        raise ScenarioError(f"{where}: vision.features: 'coded' needs a scene with coded boards "
                            f"(lab or route), not {shown(repr(scn.scene))}; use orb, akaze, sift or "
                            "auto")
    if feats == "coded" and scn.vision.descriptors not in ("grey", "auto"):
        raise ScenarioError(f"{where}: vision.descriptors: {scn.vision.descriptors!r} describes "
                            "generic features (orb, akaze, sift); the coded corners are identified "
                            "by their codes (set vision.features)")
    if feats != "coded" and scn.sensing == "rendered" and scn.controller.law == "pbvs":
        raise ScenarioError(f"{where}: controller.law: pbvs measures its pose by PnP on the coded "
                            f"corners; vision.features = {feats!r} has no 3D points")
    if scn.points.cloud == "patterns" and not coded:
        raise ScenarioError(f"{where}: points.cloud: 'patterns' are the corners of coded boards; "
                            f"{shown(repr(scn.scene))} has none (use paper or auto)")
