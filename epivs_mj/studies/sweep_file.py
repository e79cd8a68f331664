"""The sweep file: ``load_sweep`` reads and validates it into a ``Sweep``.

A sweep file names a base scenario and what varies::

    base = "../paper/fig8_noise.toml"   # relative to the sweep file, or absolute
    name = "noise"
    description = "the question the sweep answers"
    repeats = 3                         # seeds base_seed + 0, 1, 2 for every combination

    [grid]                              # every combination of these dotted keys runs
    camera.noise_px = [0.0, 0.5, 1.0]

    [random]                            # optional random starts, the same for every combination
    n = 40
    seed = 1
    x = [-1.5, 1.5]
    min_abs_x = 0.25                    # x is redrawn while |x| < min_abs_x
    z = [-4.0, -1.2]
    heading_off_deg = [-20.0, 20.0]     # phi = atan2(x, -z) + offset (0 = facing the target)

    [[starts]]                          # optional fixed starts (x, z, phi_deg jointly, which a
    name = "fig5_case1"                 # product [grid] cannot express); name is optional and
    x = 3.0                             # fills the start.name column
    z = -8.0
    phi_deg = 30.0

    [[conditions]]                      # optional named conditions: each sets several keys
    name = "webcam lens"                # at once (what a product [grid] cannot express); each
    camera.distortion = [-0.25, 0, 0, 0, 0]   # runs with every grid combination and start, and
    vision.undistort = "believed"       # its name fills the condition column

    [sets]                              # fixed overrides applied to every run
    controller.stop_px = 0.3

Every problem is a one-line ``ScenarioError``, and each value of the grid and the starts must be a
valid scenario value on its own (a typo fails the sweep, not every run).
"""

from __future__ import annotations

import copy
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from epivs_mj.config.scenario import ScenarioError, from_dict, schema_rows

_TOP_KEYS = ("base", "name", "description", "repeats", "grid", "random", "starts", "conditions",
             "sets")
_RANDOM_KEYS = ("n", "seed", "x", "min_abs_x", "z", "heading_off_deg")
_STARTS_KEYS = ("name", "x", "z", "phi_deg")
#: The dotted keys that ``[random]`` and ``[[starts]]`` set.
START_KEYS = ("start.x", "start.z", "start.phi_deg")


@dataclass(frozen=True)
class RandomStarts:
    """``[random]``: ``n`` starts drawn from ``numpy.random.default_rng(seed)``."""

    n: int
    seed: int
    x: tuple[float, float]
    z: tuple[float, float]
    heading_off_deg: tuple[float, float] = (0.0, 0.0)
    min_abs_x: float = 0.0

    def draw(self) -> list[tuple[float, float, float]]:
        """(x, z, phi_deg) for each start; x redrawn while |x| < min_abs_x."""
        import numpy as np

        rng = np.random.default_rng(self.seed)
        out = []
        for _ in range(self.n):
            x = float(rng.uniform(*self.x))
            while abs(x) < self.min_abs_x:
                x = float(rng.uniform(*self.x))
            z = float(rng.uniform(*self.z))
            off = float(rng.uniform(*self.heading_off_deg))
            phi = math.degrees(math.atan2(x, -z)) + off
            phi = phi - 360.0 * math.ceil((phi - 180.0) / 360.0)  # into (-180, 180]
            out.append((round(x, 4), round(z, 4), round(phi, 3)))
        return out


@dataclass(frozen=True)
class Start:
    """One ``[[starts]]`` table: a start pose, set jointly, with an optional label."""

    x: float
    z: float
    phi_deg: float
    name: str = ""


@dataclass(frozen=True)
class Condition:
    """One ``[[conditions]]`` table: a name and the dotted keys it sets together."""

    name: str
    sets: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file."""

    path: Path
    base: Path
    base_data: dict
    name: str
    description: str = ""
    repeats: int = 1
    grid: dict[str, list] = field(default_factory=dict)
    random: RandomStarts | None = None
    sets: dict[str, Any] = field(default_factory=dict)
    starts: tuple[Start, ...] = ()
    conditions: tuple[Condition, ...] = ()

    def condition_list(self) -> list[Condition | None]:
        """The ``[[conditions]]`` in file order; [None] when there are none."""
        return list(self.conditions) or [None]

    def start_list(self) -> list[tuple[float, float, float, str] | None]:
        """(x, z, phi_deg, name) of every start: ``[[starts]]``, then random; [None] when neither."""
        fixed = [(s.x, s.z, s.phi_deg, s.name) for s in self.starts]
        drawn = [(*xzp, "") for xzp in self.random.draw()] if self.random else []
        return (fixed + drawn) or [None]


def _flatten(tree: dict, prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables to dotted keys (``camera.noise_px``); leaves are anything but a table."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _set(data: dict, dotted: str, value: Any) -> None:
    node = data
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value


def _pair(value: Any, where: str, key: str) -> tuple[float, float]:
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  for v in value))
    if not ok or value[0] > value[1]:
        raise ScenarioError(f"{where}: {key}: must be [lo, hi] with lo <= hi, got {value!r}")
    return float(value[0]), float(value[1])


def _int(value: Any, where: str, key: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ScenarioError(f"{where}: {key}: must be an integer >= {lo}, got {value!r}")
    return value


def _random(raw: Any, where: str) -> RandomStarts:
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: random: must be a table")
    for k in raw:
        if k not in _RANDOM_KEYS:
            raise ScenarioError(f"{where}: random.{k}: unknown key (known: {', '.join(_RANDOM_KEYS)})")
    for k in ("n", "x", "z"):
        if k not in raw:
            raise ScenarioError(f"{where}: random.{k}: missing")
    rs = RandomStarts(
        n=_int(raw["n"], where, "random.n", 1), seed=_int(raw.get("seed", 0), where, "random.seed", 0),
        x=_pair(raw["x"], where, "random.x"), z=_pair(raw["z"], where, "random.z"),
        heading_off_deg=_pair(raw.get("heading_off_deg", [0.0, 0.0]), where, "random.heading_off_deg"),
        min_abs_x=float(raw.get("min_abs_x", 0.0)))
    if rs.z[1] > -0.1:
        raise ScenarioError(f"{where}: random.z: starts must be behind the target (z <= -0.1, as "
                            f"start.z), got {rs.z}")
    if max(abs(rs.x[0]), abs(rs.x[1])) <= rs.min_abs_x:
        raise ScenarioError(f"{where}: random.min_abs_x: no x in {list(rs.x)} has |x| >= {rs.min_abs_x}")
    return rs


def _starts(raw: Any, where: str) -> tuple[Start, ...]:
    """``[[starts]]``: a non-empty array of tables with x, z, phi_deg (numbers) and an optional name."""
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        raise ScenarioError(f"{where}: starts: must be a non-empty array of tables ([[starts]])")
    out = []
    for i, t in enumerate(raw):
        at = f"starts[{i}]"
        for k in t:
            if k not in _STARTS_KEYS:
                raise ScenarioError(f"{where}: {at}.{k}: unknown key (known: {', '.join(_STARTS_KEYS)})")
        vals = []
        for k in ("x", "z", "phi_deg"):
            v = t.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"{where}: {at}.{k}: must be a finite number, got {v!r}")
            vals.append(float(v))
        name = t.get("name", "")
        if not isinstance(name, str):
            raise ScenarioError(f"{where}: {at}.name: must be a string, got {name!r}")
        out.append(Start(*vals, name=name))
    return tuple(out)


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file; every problem is a one-line ``ScenarioError``."""
    path = Path(path)
    where = path.name
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: TOML syntax error: {exc}") from None
    for k in raw:
        if k not in _TOP_KEYS:
            raise ScenarioError(f"{where}: {k}: unknown key (known: {', '.join(_TOP_KEYS)})")
    if "base" not in raw or not isinstance(raw["base"], str):
        raise ScenarioError(f"{where}: base: missing (the path of the base scenario)")
    for k in ("name", "description"):
        if k in raw and not isinstance(raw[k], str):
            raise ScenarioError(f"{where}: {k}: must be a string, got {raw[k]!r}")
    base = Path(raw["base"])
    base = base if base.is_absolute() else (path.parent / base)
    try:
        base_data = tomllib.loads(base.read_text())
    except OSError:
        raise ScenarioError(f"{where}: base: {raw['base']}: no such scenario file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: base: {base.name}: TOML syntax error: {exc}") from None
    tables = _dotted_tables(raw, where)
    grid = tables["grid"]
    for k, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{where}: grid.{k}: must be a non-empty list of values, got {values!r}")
    conditions = _conditions(raw["conditions"], where) if "conditions" in raw else ()
    rnd = _random(raw["random"], where) if "random" in raw else None
    starts = _starts(raw["starts"], where) if "starts" in raw else ()
    if rnd is not None or starts:
        clash = [k for k in START_KEYS if k in grid or k in tables["sets"]
                 or any(k in c.sets for c in conditions)]
        by = "[random]" if rnd is not None else "[[starts]]"
        if clash:
            raise ScenarioError(f"{where}: {clash[0]}: set by {by}; remove it from "
                                "[grid]/[sets]/[[conditions]]")
    for c in conditions:
        both = [k for k in c.sets if k in grid]
        if both:
            raise ScenarioError(f"{where}: conditions {c.name!r}: {both[0]} is in [grid] too")
    sw = Sweep(path=path, base=base, base_data=base_data, name=raw.get("name", path.stem),
               description=raw.get("description", ""),
               repeats=_int(raw.get("repeats", 1), where, "repeats", 1),
               grid=grid, random=rnd, sets=tables["sets"], starts=starts, conditions=conditions)
    _check_values(sw, where)
    return sw


def _dotted_tables(raw: dict, where: str) -> dict[str, dict[str, Any]]:
    """``[grid]`` and ``[sets]`` as dotted keys, each a key of the scenario schema."""
    tables = {}
    for t in ("grid", "sets"):
        if t in raw and not isinstance(raw[t], dict):
            raise ScenarioError(f"{where}: {t}: must be a table")
        tables[t] = _known(_flatten(raw.get(t, {})), where, t)
    return tables


def _known(dotted: dict[str, Any], where: str, table: str) -> dict[str, Any]:
    """``dotted`` when each key is a key of the scenario schema; else a one-line error."""
    known = {row[0] for row in schema_rows()}
    for k in dotted:
        if k not in known:
            import difflib

            near = difflib.get_close_matches(k, known, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise ScenarioError(f"{where}: {table}.{k}: unknown scenario key{hint}")
    return dotted


def _conditions(raw: Any, where: str) -> tuple[Condition, ...]:
    """``[[conditions]]``: a non-empty array of tables, each a unique name and scenario keys."""
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        raise ScenarioError(f"{where}: conditions: must be a non-empty array of tables "
                            "([[conditions]])")
    out: list[Condition] = []
    for i, t in enumerate(raw):
        name = t.get("name")
        if not isinstance(name, str) or not name:
            raise ScenarioError(f"{where}: conditions[{i}].name: must be a non-empty string, got "
                                f"{name!r}")
        if any(c.name == name for c in out):
            raise ScenarioError(f"{where}: conditions[{i}].name: {name!r} is given twice")
        sets = _known(_flatten({k: v for k, v in t.items() if k != "name"}), where,
                      f"conditions[{i}]")
        out.append(Condition(name, sets))
    return tuple(out)


def _check_values(sw: Sweep, where: str) -> None:
    """Each value alone must be a valid scenario value: a typo fails the sweep, not every run."""
    base_plus_sets = overridden(sw.base_data, sw.sets)
    from_dict(copy.deepcopy(base_plus_sets), f"{where}: {sw.base.name} with [sets]")
    for k, values in sw.grid.items():
        for v in values:
            from_dict(overridden(base_plus_sets, {k: v}), f"{where}: grid {k} = {cell(v)}")
    for c in sw.conditions:
        from_dict(overridden(base_plus_sets, c.sets), f"{where}: conditions {c.name!r}")
    for i, s in enumerate(sw.starts):
        over = dict(zip(START_KEYS, (s.x, s.z, s.phi_deg), strict=True))
        from_dict(overridden(base_plus_sets, over), f"{where}: starts[{i}]")


def overridden(data: dict, overrides: dict[str, Any]) -> dict:
    """A deep copy of ``data`` with the dotted ``overrides`` set."""
    out = copy.deepcopy(data)
    for k, v in overrides.items():
        _set(out, k, v)
    return out


def cell(v: Any) -> Any:
    """A results.csv cell for a grid value (lists as TOML-like ``[5.0, 0.0]``)."""
    if isinstance(v, list):
        return "[" + ", ".join(str(x) for x in v) + "]"
    return v

