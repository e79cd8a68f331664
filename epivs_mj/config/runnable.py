"""Cross-key checks: what a scenario must hold to run that no single key can express
(``check_runnable``; one-line ``ScenarioError``)."""

from __future__ import annotations

import math
from pathlib import Path

from epivs_mj.config.laws import PAPER_LAW
from epivs_mj.config.schema import ScenarioError, shown
from epivs_mj.config.tables import MAX_ROUTE_M, Scenario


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
