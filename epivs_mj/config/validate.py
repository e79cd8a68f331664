"""Validating a parsed TOML tree against the tables' declarations (``schema.setting``).

``build`` turns a table into its frozen dataclass, key by key: unknown keys (with the nearest
known one), replaced keys (``REPLACED``), types, bounds, choices and list lengths each raise a
one-line ``ScenarioError`` naming the file and the dotted key. ``[controller]``'s profile sets the
defaults of the keys a file does not give (``gains.PROFILE_DEFAULTS``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable
from typing import Any, NoReturn

from epivs_mj.config.gains import PROFILE_DEFAULTS, Gains
from epivs_mj.config.schema import AUTO, BOUNDS, ScenarioError, shown

#: Keys that were replaced: the one line a file that still uses them gets.
REPLACED = {
    "controller.step2_early_frac": "controller.step2_entry = \"parallax\" (step 2 once I2-I3 has no "
                                   "parallax; a pair without epipoles counts from T_s/2 on)",
    "controller.step2_no_parallax": "controller.step2_entry = \"parallax\"",
}


def build(cls: type, data: Any, where: str, prefix: str) -> Any:
    """The dataclass ``cls`` from the TOML table ``data`` (keys under ``prefix``, e.g.
    ``"controller."``), its sub-tables built in turn; the keys not given keep their defaults."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: {prefix.rstrip('.')}: must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if issubclass(cls, Gains):  # the profile sets the defaults of the keys the file does not give
        profile = check(data.get("profile", "robust"), "robust", fields["profile"].metadata, where,
                        prefix + "profile")
        data = {**PROFILE_DEFAULTS[profile], **data}
    kwargs = {}
    for key, value in data.items():
        dotted = prefix + key
        if dotted in REPLACED:
            raise ScenarioError(f"{where}: {dotted}: this key was replaced by {REPLACED[dotted]}")
        if key not in fields:
            near = difflib.get_close_matches(key, fields, n=1)
            hint = f" (did you mean '{prefix}{near[0]}'?)" if near else ""
            raise ScenarioError(f"{where}: {shown(dotted)}: unknown key{hint}")
        f = fields[key]
        sub = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            kwargs[key] = build(type(sub), value, where, dotted + ".")
        else:
            default = f.default if f.default is not dataclasses.MISSING else sub
            kwargs[key] = check(value, default, f.metadata, where, dotted)
    return cls(**kwargs)


def check(value: Any, default: Any, meta: dict, where: str, key: str) -> Any:
    """One key's ``value`` against its declaration: the type of ``default`` and the checks in
    ``meta``. Returns the value as the dataclass holds it (a number as a float, a list as a tuple,
    ``"auto"`` as it is)."""
    def fail(problem: str) -> NoReturn:
        raise ScenarioError(f"{where}: {key}: {problem}")

    if meta.get("auto"):  # a number, or "auto": derived by the law's documented rule
        if value == AUTO:
            return value
        default = 0.0

    if isinstance(default, bool):
        if not isinstance(value, bool):
            fail(f"must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            fail(f"must be an integer, got {value!r}")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = 'a number or "auto"' if meta.get("auto") else "a number"
            fail(f"must be {kind}, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            fail(f"must be finite, got {value}")
    elif isinstance(default, str):
        return _check_choice(value, meta, fail)
    elif isinstance(default, tuple):
        return _check_pairs(value, meta, fail) if meta.get("pairs") else _check_list(value, meta, fail)
    problem = out_of_bounds(value, meta)
    if problem:
        fail(f"{problem}, got {value}")
    return value


def _check_choice(value: Any, meta: dict, fail: Callable[[str], NoReturn]) -> str:
    """A string key: a string, one of ``meta["choices"]`` where it has them."""
    if not isinstance(value, str):
        fail(f"must be a string, got {value!r}")
    choices = meta.get("choices")
    if choices and value not in choices:
        near = difflib.get_close_matches(value, choices, n=1)
        hint = f" (did you mean '{near[0]}'?)" if near else ""
        fail(f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}{hint}")
    return value


def _check_pairs(value: Any, meta: dict, fail: Callable[[str], NoReturn]) -> tuple:
    """A list of [x, z] pairs (``pairs=True``): finite numbers, each coordinate within the bounds."""
    if not isinstance(value, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in p) for p in value):
        fail(f"must be a list of [x, z] pairs of finite numbers, got {value!r}")
    for p in value:
        for v in p:
            problem = out_of_bounds(v, meta)
            if problem:
                fail(f"every coordinate {problem}, got {value!r}")
    return tuple((float(p[0]), float(p[1])) for p in value)


def _check_list(value: Any, meta: dict, fail: Callable[[str], NoReturn]) -> tuple:
    """A list of ``meta["length"]`` finite numbers, each within the bounds."""
    n = meta.get("length")
    if not isinstance(value, list) or (n is not None and len(value) != n):
        fail(f"must be a list of {n} numbers, got {value!r}")
    items = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            fail(f"must be a list of {n} finite numbers, got {value!r}")
        items.append(float(v))
    for v in items:
        problem = out_of_bounds(v, meta)
        if problem:
            fail(f"every item {problem}, got {value!r}")
    return tuple(items)


def out_of_bounds(value: float, meta: dict) -> str:
    """'must be >= 0.1' for the first bound of ``meta`` that ``value`` breaks, else ''."""
    for op, word in BOUNDS:
        if op in meta:
            b = meta[op]
            if not {"gt": value > b, "ge": value >= b, "lt": value < b, "le": value <= b}[op]:
                return f"must be {word} {b}"
    return ""
