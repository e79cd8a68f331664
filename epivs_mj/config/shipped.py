"""The data the package ships: ``models/`` and ``scenarios/``, and shipped scenarios by name.

In a checkout (and an editable install) both folders sit beside the package, at the top of the
repository; a wheel carries them inside the package (``epivs_mj/models``, ``epivs_mj/scenarios``,
mapped there by ``[tool.setuptools.package-dir]`` in pyproject.toml). A shipped scenario's name is
its path under ``scenarios/`` without ``.toml`` (``paper/fig8_noise``), or its file name alone
where that is unique (``lab_direct``). Files whose top level has a ``base`` key are sweeps.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

from epivs_mj.config.schema import ScenarioError, shown

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_PACKAGE = Path(__file__).resolve().parents[1]  # epivs_mj/


def data_dir(name: str) -> Path:
    """``models`` or ``scenarios``: inside the installed package, else at the repository's top."""
    inside = _PACKAGE / name
    return inside if inside.is_dir() else _PACKAGE.parent / name


def models_dir() -> Path:
    """The ``models/`` folder (``$EPIVS_MJ_MODELS`` overrides it)."""
    env = os.environ.get("EPIVS_MJ_MODELS")
    return Path(env) if env else data_dir("models")


def scenarios_dir() -> Path:
    """The shipped ``scenarios/`` folder."""
    return data_dir("scenarios")


@dataclass(frozen=True)
class Entry:
    """One shipped file: its name, ``scenario`` or ``sweep``, its description and path."""

    name: str
    kind: str
    description: str
    path: Path


def catalog() -> list[Entry]:
    """Every shipped scenario and sweep, sorted by name."""
    root = scenarios_dir()
    entries = []
    for path in sorted(root.rglob("*.toml")):
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError):  # pragma: no cover - shipped files parse (tested)
            continue
        desc = data.get("description", "")
        desc = " ".join(desc.split()) if isinstance(desc, str) else ""
        kind = "sweep" if "base" in data else "scenario"
        entries.append(Entry(path.relative_to(root).with_suffix("").as_posix(), kind, desc, path))
    return entries


def resolve(arg: str | Path, kind: str = "scenario") -> Path:
    """A file path as given when it exists, else the shipped ``kind`` of that name.

    Raises ``ScenarioError`` (one line) when it is neither a file nor a shipped name.
    """
    path = Path(arg)
    if path.is_file():
        return path
    name = str(arg).removesuffix(".toml")
    same = [e for e in catalog() if e.kind == kind]
    hits = [e for e in same if e.name == name] or [e for e in same if e.name.rsplit("/", 1)[-1] == name]
    if len(hits) == 1:
        return hits[0].path
    if len(hits) > 1:
        names = ", ".join(e.name for e in hits)
        raise ScenarioError(f"{shown(str(arg))}: more than one shipped {kind} has that name ({names}); "
                            "name one")
    raise ScenarioError(f"{shown(str(arg))}: no such file, nor a shipped {kind} (`epivs-mj scenarios` "
                        "lists them)")
