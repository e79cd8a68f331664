"""Run records: ``log.csv`` written and flushed as the run goes, files replaced atomically.

The column list is a public contract (see docs/scenarios.md); columns are only ever added.
"""

from __future__ import annotations

import json
import math
import os
import secrets
from pathlib import Path
from typing import Any

#: log.csv columns, in order. Pose in m, m, rad; velocities in m/s, rad/s; epipoles in px.
COLUMNS = (
    "t", "x", "z", "phi", "v", "w", "v_raw", "w_raw", "step", "mode",
    "e13", "e31", "e23", "e32", "e12", "e21", "e22ar", "e2ar2", "e23_ref", "e32_ref",
    "wl_cmd", "wr_cmd", "wl", "wr",
    "n12", "n23", "n22ar", "inliers12", "inliers23", "inliers22ar", "match23_px",
)

#: timing.csv columns: wall-clock stage costs per control period (ms). Kept out of log.csv so that
#: the same scenario and seed give a byte-identical log.
TIMING_COLUMNS = ("t", "render_ms", "track_ms", "estimate_ms", "control_ms")


def fmt(value: Any) -> str:
    """A CSV cell: empty for None/NaN, repr-exact floats (so logs compare byte for byte)."""
    if isinstance(value, float):
        return "" if value != value else repr(value)  # NaN is the only float unequal to itself
    return "" if value is None else str(value)


class LogWriter:
    """Appends rows to a CSV file (``log.csv`` by default); flushes every ``flush_every`` rows."""

    def __init__(self, path: Path, columns: tuple[str, ...] = COLUMNS, flush_every: int = 50):
        self.path = path
        self.columns = columns
        self._f = open(path, "w", buffering=1 << 16)
        self._f.write(",".join(columns) + "\n")
        self._n = 0
        self._flush_every = flush_every

    def write(self, row: dict) -> None:
        get = row.get
        self._f.write(",".join([fmt(get(c)) for c in self.columns]) + "\n")
        self._n += 1
        if self._n % self._flush_every == 0:
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()


def _create_temp(path: Path) -> tuple[int, str]:
    """A new temporary file beside ``path``, opened for writing, with the mode a plain ``open``
    gives (0666 less the umask: 0644 under umask 022; ``tempfile.mkstemp`` would make it 0600)."""
    for _ in range(100):
        tmp = str(path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), tmp
        except FileExistsError:  # pragma: no cover - 2^32 names
            continue
    raise FileExistsError(f"{path.parent}: no free temporary name")  # pragma: no cover


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: never a torn file."""
    path = Path(path)
    fd, tmp = _create_temp(path)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: Path, data: dict) -> None:
    """Atomic, pretty JSON (NaN written as null)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    write_atomic(path, json.dumps(clean(data), indent=2, sort_keys=False) + "\n")


class OutputFolderError(ValueError):
    """An output folder that cannot be created or written (a user error: exit 2)."""


def prepare_out(out: str | Path, sub: str = "") -> Path:
    """Create the output folder ``out`` (and ``out/sub``) and check that it can be written."""
    path = Path(out)
    try:
        (path / sub).mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OutputFolderError(f"{out}: output folder cannot be written ({exc.strerror or exc})") from None
    return path
