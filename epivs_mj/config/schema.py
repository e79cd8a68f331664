"""Schema fields: one declaration per setting, with its default, one-line doc and checks.

Every validated setting of a scenario (``tables.Scenario``) and of the law (``gains.Gains``) is a
dataclass field made by ``setting``; ``validate`` reads the metadata to validate TOML input and
``key_table`` to write the table of docs/scenarios.md. Pure Python, no imports beyond the standard
library, so that the law's settings can be declared below everything else.
"""

from __future__ import annotations

from dataclasses import field
from typing import Any


class ScenarioError(ValueError):
    """A scenario file or override that cannot be used; the message is one line for the user."""


def shown(text: str) -> str:
    """User text for a one-line message: as it is when printable, else quoted with escapes."""
    return text if text.isprintable() else repr(text)


# Bounds that keep a run's time and memory finite (see docs/scenarios.md, "Bounds"). The paper's
# farthest start is 17 m from the target and its longest run 40 s; a Pioneer's camera sees a few
# tens of metres.
MAX_START_M = 100.0  #: |start.x|, |start.z| (m)
MAX_DISTANCE_M = 1000.0  #: believed distances, limits.max_distance_m (m)
MAX_DURATION_S = 3600.0  #: duration_s: one simulated hour (s)
MAX_LATENCY_S = 5.0  #: camera.latency_s, faults.latency_jitter_s (s)
MAX_GAIN = 1000.0  #: the law's gains (the paper's are 1 or 0.1)

#: The value of a setting that the law derives from the scenario (rate, latency) by a documented rule.
AUTO = "auto"

#: The bound checks ``setting`` takes, in the order they are checked, with their words.
BOUNDS = (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))


def setting(default: Any, doc: str, **check: Any) -> Any:
    """A schema field: default, one-line doc and checks.

    Checks: ``gt``, ``ge``, ``lt``, ``le`` (bounds), ``choices`` (strings), ``length`` (lists) and
    ``auto=True`` (the number may also be the string ``"auto"``).
    """
    meta = {"doc": doc, **check}
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)
