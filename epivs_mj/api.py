"""The public Python API, for notebooks and scripts: load a scenario, run it, run a sweep.

The same things the ``epivs-mj`` command does, without its progress bar, signals and exit codes::

    from epivs_mj import api

    scn = api.load("lab_direct", {"camera.noise_px": 0.5, "seed": 3})  # a shipped name or a path
    metrics = api.run(scn, "runs/lab")      # log.csv, metrics.json, ... in runs/lab
    print(metrics["stop_reason"], metrics["final_error"]["position_m"])
    rows = api.sweep("studies/noise", "runs/noise", workers=2)  # one dict per run (results.csv)

Bad input raises ``ScenarioError`` with a one-line message, as the command prints it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import tomli_w

from epivs_mj.config import shipped
from epivs_mj.config.scenario import Scenario, ScenarioError, check_runnable, features_of
from epivs_mj.config.scenario import load as _load_file
from epivs_mj.config.tables import is_room_file
from epivs_mj.outputs import record

__all__ = ["Scenario", "ScenarioError", "load", "run", "sweep"]

Overrides = Mapping[str, Any] | Iterable[str]


def _override_items(overrides: Overrides) -> list[str]:
    """``KEY=VALUE`` strings (as ``--set`` takes them) from a mapping of dotted keys or from such
    strings."""
    if isinstance(overrides, Mapping):
        # a TOML value literal for each: tomli_w writes "v = <literal>"
        return [f"{k}={tomli_w.dumps({'v': v}).split('=', 1)[1].strip()}" for k, v in overrides.items()]
    return list(overrides)


def load(scenario: str | Path, overrides: Overrides = ()) -> Scenario:
    """The scenario of a file or a shipped name (``lab_direct``, ``paper/fig8_noise``), with
    ``overrides`` (dotted keys, as ``--set``: ``{"camera.noise_px": 0.5}`` or ``["seed=3"]``)
    applied, validated and checked runnable."""
    path = shipped.resolve(scenario)
    scn = _load_file(path, _override_items(overrides))
    check_runnable(scn, path.name)
    if is_room_file(scn.scene):
        check_room(scn, path.name)
    check_features(scn, path.name)
    return scn


def check_features(scn: Scenario, where: str) -> None:
    """A generic detector (``vision.features``) that this OpenCV build has; one-line error."""
    feats = features_of(scn)
    if scn.sensing != "rendered" or feats == "coded":
        return
    from epivs_mj.vision.keypoints import available

    if not available(feats):
        import cv2

        raise ScenarioError(f"{where}: vision.features: {feats!r} is not in this OpenCV "
                            f"({cv2.__version__}; OpenCV 5 moved AKAZE to "
                            "opencv-contrib-python-headless): use sift or orb, or install that")


def check_room(scn: Scenario, where: str) -> None:
    """A user's room (``scene = "room.xml"``) takes the robot, and its start is outside every
    geom with texture in view at the start and the target (``world.room``); one-line
    ``ScenarioError`` naming what is missing."""
    from epivs_mj.world.physics import World
    from epivs_mj.world.room import RoomError, check_start

    try:
        world = World(scn.camera.camera, scene=scn.scene)
        if not scn.route.active:
            check_start(world, scn.start.pose)
    except RoomError as exc:
        raise ScenarioError(f"{where}: scene: {exc}") from None


def run(scenario: Scenario | str | Path, out: str | Path, overrides: Overrides = (), *,
        plots: bool = False, video: bool = False) -> dict:
    """Run a scenario (a ``Scenario``, or what ``load`` takes) into the folder ``out`` and return
    its metrics (metrics.json). ``plots``: draw plots/ too; ``video``: write video.mp4."""
    from epivs_mj.run.loop import run as run_loop

    scn = scenario if isinstance(scenario, Scenario) else load(scenario, overrides)
    folder = record.prepare_out(out)
    metrics = run_loop(scn, folder, video=folder / "video.mp4" if video else None)
    if plots and metrics["steps"] > 0:
        from epivs_mj.outputs.plots import make_plots

        make_plots(folder)
    return metrics


def sweep(sweep_file: str | Path, out: str | Path, *, workers: int = 1,
          scheduler: str | None = None, retries: int = 2) -> list[dict]:
    """Run a sweep file (a path or a shipped name, ``studies/noise``) into ``out`` (results.csv,
    runs/, compare.md where the law varies) and return its rows; finished runs are skipped."""
    from epivs_mj.studies import sweep as sweeps

    path = shipped.resolve(sweep_file, "sweep")
    sw = sweeps.load_sweep(path)
    folder = record.prepare_out(out, "runs")
    record.write_atomic(folder / "sweep.toml", path.read_text())
    return sweeps.execute(sw, folder, workers, scheduler, retries=retries)
