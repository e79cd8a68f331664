"""The table of every scenario key (key, type, default, range, doc) for docs/scenarios.md, read
from the tables' declarations; ``epivs-mj keys`` prints it."""

from __future__ import annotations

import dataclasses
from typing import Any

from epivs_mj.config.schema import BOUNDS
from epivs_mj.config.tables import Scenario


def _type_name(v: Any, meta: dict | None = None) -> str:
    if (meta or {}).get("auto"):
        return 'number or "auto"'
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            tuple: "a list"}.get(type(v), type(v).__name__)


def _num(b: float) -> str:
    return str(int(b)) if float(b).is_integer() and abs(b) < 1e15 else f"{b:.6g}"


def bounds_text(meta: dict) -> str:
    """The range of a key for the docs: '[0.1, 1000]', '> 0', '>= 8' or ''."""
    lo = next(((op, meta[op]) for op in ("gt", "ge") if op in meta), None)
    hi = next(((op, meta[op]) for op in ("lt", "le") if op in meta), None)
    if lo and hi:
        return f"{'(' if lo[0] == 'gt' else '['}{_num(lo[1])}, {_num(hi[1])}{')' if hi[0] == 'lt' else ']'}"
    if lo or hi:
        op, b = lo or hi
        return f"{dict(BOUNDS)[op]} {_num(b)}"
    return ""


def schema_rows() -> list[tuple[str, str, Any, str, str]]:
    """(dotted key, type, default, doc, range) for every key, for docs/scenarios.md."""
    rows = []

    def walk(cls: type, prefix: str) -> None:
        for f in dataclasses.fields(cls):
            sub = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
            if dataclasses.is_dataclass(sub):
                walk(type(sub), prefix + f.name + ".")
                continue
            default = f.default if f.default is not dataclasses.MISSING else sub
            rows.append((prefix + f.name, _type_name(default, f.metadata), default,
                         f.metadata.get("doc", ""), bounds_text(f.metadata)))

    walk(Scenario, "")
    return rows


def keys_markdown() -> str:
    """The table of every scenario key for docs/scenarios.md (``epivs-mj keys`` prints it)."""
    lines = ["| key | type | default | range | meaning |", "|---|---|---|---|---|"]
    for key, typ, default, doc, rng in schema_rows():
        if isinstance(default, str):
            default = f'"{default}"'
        elif isinstance(default, tuple):
            default = list(default)
            rng = f"each in {rng}" if rng else ""
        lines.append(f"| `{key}` | {typ} | `{default}` | {rng} | {doc.replace('|', '&#124;')} |")
    return "\n".join(lines) + "\n"
