"""Scenario files: TOML, validated against a typed schema; unknown keys are errors.

A scenario is a tree of frozen dataclasses (``Scenario``): every key, its type, default and range
is declared once, in ``tables`` (``[controller]``: ``laws`` and ``gains``), and
``docs/scenarios.md`` documents them (``key_table``). Every problem raises ``ScenarioError`` with
a one-line message naming the file, the dotted key and the problem. This module reads
(``load``, ``apply_override``, ``from_dict``: ``validate``) and writes (``to_dict``, ``dumps``)
scenarios, resolves a scenario's ``"auto"`` settings (``gains_of``, ``estimator_of``: ``auto``)
and offers the names of the modules beside it (``check_runnable``: ``runnable``).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import tomli_w

from epivs_mj.config import auto
from epivs_mj.config.gains import Gains
from epivs_mj.config.key_table import bounds_text, keys_markdown, schema_rows
from epivs_mj.config.laws import (
    LAW_DOCS,
    LAWS,
    PAPER_LAW,
    Becerra2008Spec,
    ControllerSpec,
    Mariottini2007Spec,
    PbvsSpec,
)
from epivs_mj.config.runnable import check_runnable
from epivs_mj.config.schema import (
    AUTO,
    MAX_DISTANCE_M,
    MAX_DURATION_S,
    MAX_LATENCY_S,
    MAX_START_M,
    ScenarioError,
    shown,
)
from epivs_mj.config.tables import (
    CODED_SCENES,
    MAX_ROUTE_M,
    SCENES,
    CameraSpec,
    FaultsSpec,
    GoalSpec,
    LimitsSpec,
    PointsSpec,
    RouteSpec,
    Scenario,
    SimSpec,
    StartSpec,
    VisionSpec,
    is_room_file,
)
from epivs_mj.config.validate import REPLACED, build

__all__ = [
    "AUTO", "LAWS", "LAW_DOCS", "MAX_DISTANCE_M", "MAX_DURATION_S", "MAX_LATENCY_S", "MAX_ROUTE_M",
    "MAX_START_M", "PAPER_LAW", "REPLACED", "SCENES", "Becerra2008Spec", "CameraSpec",
    "ControllerSpec", "FaultsSpec", "GoalSpec", "LimitsSpec", "Mariottini2007Spec", "PbvsSpec",
    "PointsSpec", "RouteSpec", "Scenario", "ScenarioError", "SimSpec", "StartSpec", "VisionSpec",
    "apply_override", "bounds_text", "check_runnable", "descriptors_of", "dumps", "estimator_of",
    "features_of",
    "from_dict",
    "gains_of", "keys_markdown", "load", "schema_rows", "to_dict",
]


# --- a scenario's "auto" settings ---------------------------------------------------------------


def gains_of(scn: Scenario) -> Gains:
    """The law's settings of ``[controller]``, with every ``"auto"`` resolved for the scenario's
    control rate and latency (``Gains.resolved``)."""
    return scn.controller.resolved(scn.camera.rate_hz, scn.camera.latency_s)


def estimator_of(scn: Scenario) -> str:
    """The epipole estimator a scenario's ``vision.estimator`` names, "auto" resolved
    (``auto.estimator``: planar on generic features)."""
    return auto.estimator(scn.vision.estimator, scn.sensing, scn.route.active,
                          features_of(scn) != "coded")


# --- reading ------------------------------------------------------------------------------------


def load(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override (``KEY=VALUE`` with dotted keys) and validate a scenario file."""
    path = Path(path)
    where = shown(path.name)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{shown(str(path))}: no such file") from None
    except OSError as exc:
        raise ScenarioError(f"{shown(str(path))}: cannot read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: TOML syntax error: {exc}") from None
    for item in overrides or []:
        apply_override(data, item, where)
    return from_dict(data, where, path.parent)


def apply_override(data: dict, item: str, where: str = "--set") -> None:
    """Apply one ``dotted.key=value`` override in place; the value is parsed as TOML when it can be."""
    if "=" not in item:
        raise ScenarioError(f"--set {shown(item)}: expected KEY=VALUE")
    key, raw = item.split("=", 1)
    key = key.strip()
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"--set {shown(key)}: {shown(p)} is not a table")
    node[parts[-1]] = value


def from_dict(data: dict, where: str = "scenario", base_dir: str | Path | None = None) -> Scenario:
    """Validate a parsed TOML tree into a ``Scenario``; a relative path of a user's room
    (``scene``) is taken relative to ``base_dir`` (the scenario file's folder) when it is there."""
    if isinstance(data, dict) and "start" in data and isinstance(data.get("route"), dict) and (
            data["route"].get("waypoints") or data["route"].get("keys_dir")):
        raise ScenarioError(f"{where}: start: a route run starts at the route's start; move it with "
                            "route.start_offset_m and route.start_offset_deg")
    scn = build(Scenario, data, where, "")
    if scn.scene not in SCENES and not is_room_file(scn.scene):
        raise ScenarioError(f"{where}: scene: must be one of {', '.join(map(repr, SCENES))} or the "
                            f"path of an MJCF room (.xml), got {shown(repr(scn.scene))}")
    if is_room_file(scn.scene) and base_dir is not None and not Path(scn.scene).is_absolute():
        near = Path(base_dir) / scn.scene
        if near.is_file():
            scn = dataclasses.replace(scn, scene=str(near.resolve()))
    return scn


def features_of(scn: Scenario) -> str:
    """What the rendered images are matched by: ``vision.features``, "auto" resolved
    (``auto.features``)."""
    return auto.features(scn.vision.features, scn.scene in CODED_SCENES)


def descriptors_of(scn: Scenario) -> str:
    """What generic features are described on: ``vision.descriptors``, "auto" resolved
    (``auto.descriptors``)."""
    return auto.descriptors(scn.vision.descriptors, scn.scene in CODED_SCENES)


# --- writing ------------------------------------------------------------------------------------


def to_dict(scn: Scenario) -> dict:
    """The resolved scenario as a TOML-ready tree (tuples become lists)."""

    def conv(v: Any) -> Any:
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v

    tree = conv(dataclasses.asdict(scn))
    if scn.route.active:  # a route starts at the route's start: [start] does not apply
        del tree["start"]
    return tree


def dumps(scn: Scenario) -> str:
    """TOML text of the resolved scenario (loads back to the same ``Scenario``)."""
    return tomli_w.dumps(to_dict(scn))
