"""The sensing a scenario names: exact, points (the paper's cloud or the scene's corners) or
rendered (with its render worker)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from epivs_mj.config import auto
from epivs_mj.config.scenario import Scenario
from epivs_mj.config.tables import CODED_SCENES
from epivs_mj.geometry import Camera
from epivs_mj.sensing.exact import ExactSensing
from epivs_mj.sensing.points import PointsSensing, paper_points
from epivs_mj.sensing.reading import Sensing
from epivs_mj.vision.measures import EPIPOLES_ONLY, Needs
from epivs_mj.world.plant import Plant

if TYPE_CHECKING:
    from epivs_mj.world.render_worker import RenderWorker


def point_cloud(scn: Scenario) -> np.ndarray:
    """The 3D points of ``sensing = "points"``: the paper's cloud or the MuJoCo scene's corners."""
    coded = scn.scene in CODED_SCENES
    if auto.point_cloud(scn.points.cloud, scn.plant, scn.route.active, coded) == "paper":
        return paper_points()
    from epivs_mj.world.corners import pattern_corners
    from epivs_mj.world.layouts import layout

    return pattern_corners(layout(scn.scene))


def make_sensing(scn: Scenario, plant: Plant, rng: np.random.Generator,
                 worker: RenderWorker | None | str = "auto", needs: Needs = EPIPOLES_ONLY) -> Sensing:
    """The sensing the scenario names; a rendered one with ``worker`` (``"auto"``: started here,
    ``render_worker.for_scenario``), which it owns from now on. ``needs``: the most the run's law
    may ask of it (``laws.needs_of``): exact sensing keeps the scene's points for a zoom."""
    cam = scn.camera.camera
    c = scn.controller
    believed = Camera(cam.width, cam.height, c.focal_mm, c.pixel_um)  # the search's rule (``view``)
    if scn.sensing == "exact":
        want = c.stop_image_px > 0.0 or needs.scale or scn.route.active or c.search
        points = point_cloud(scn) if want else None
        return ExactSensing(cam, scn.camera.noise_px, rng, points, believed)
    if scn.sensing == "points":
        est = auto.points_estimator(scn.vision.estimator, scn.route.active)
        return PointsSensing(cam, point_cloud(scn), scn.camera.noise_px, rng, method=est,
                             alpha_e=c.alpha_e, believed=believed)
    if worker == "auto":
        worker = render_worker_of(scn)  # first: it starts while the vision imports
    try:
        from epivs_mj.sensing.rendered import RenderedSensing

        return RenderedSensing(scn, plant, rng, worker)
    except BaseException:
        if worker is not None:
            worker.close()
        raise


def render_worker_of(scn: Scenario) -> RenderWorker | None | str:
    """A rendered scenario's render worker (``render_worker.for_scenario``, started now), else
    ``"auto"`` (``make_sensing`` decides)."""
    if scn.sensing != "rendered":
        return "auto"
    from epivs_mj.world.render_worker import for_scenario

    return for_scenario(scn, scn.sim.timestep_s)
