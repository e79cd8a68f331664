"""Run records: ``log.csv`` written and flushed as the run goes, files replaced atomically.

The column list is a public contract (see docs/scenarios.md); columns are only ever added.

A write that fails (a full disk, an I/O error, a read-only or vanished folder) raises
:class:`WriteError`, an ``OSError`` whose text is one line, ``cannot write PATH: REASON``. What was
written before stays readable: a :class:`LogWriter` writes whole rows or none (it truncates its
file back to the last whole row and writes nothing more), and :func:`write_atomic` leaves the
complete file or none (never a torn one, nor its temporary).
"""

from __future__ import annotations

import errno
import json
import math
import os
import secrets
from collections.abc import Callable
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


class WriteError(OSError):
    """A file that could not be written: ``errno``, ``strerror`` and ``filename`` (the path meant,
    never a temporary); its text is one line, ``cannot write PATH: REASON``."""

    def __str__(self) -> str:
        return f"cannot write {self.filename}: {self.strerror}"


def write_error(exc: OSError, path: Path | str) -> WriteError:
    """``exc``, raised while writing ``path``, as a :class:`WriteError` naming ``path``."""
    if isinstance(exc, WriteError):
        return exc
    return WriteError(exc.errno, exc.strerror or str(exc), str(path))


def _write_all(fd: int, data: bytes) -> int:
    """Write ``data`` to ``fd``; the bytes written. An ``OSError`` carries them as ``written``."""
    view, done = memoryview(data), 0
    try:
        while done < len(data):
            done += os.write(fd, view[done:])
    except OSError as exc:
        exc.written = done
        raise
    return done


class LogWriter:
    """Appends rows to a CSV file (``log.csv`` by default); writes them every ``flush_every`` rows.

    Rows are written whole or not at all: a write that fails truncates the file back to the end
    of the last whole row on it, closes it and raises :class:`WriteError`; the writer then writes
    nothing more (``write`` and ``close`` do nothing, ``failed`` holds the error). A file removed
    while the run writes it (its folder deleted) fails so too, at the next write.
    """

    def __init__(self, path: Path, columns: tuple[str, ...] = COLUMNS, flush_every: int = 50):
        self.path = path
        self.columns = columns
        self.failed: WriteError | None = None
        try:
            self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        except OSError as exc:
            raise write_error(exc, path) from None
        self._rows = [",".join(columns) + "\n"]  # not yet written
        self._offset = 0  # the file's size: whole rows only
        self._n = 0
        self._flush_every = flush_every

    def write(self, row: dict) -> None:
        if self._fd < 0:  # failed (or closed): nothing more
            return
        get = row.get
        self._rows.append(",".join([fmt(get(c)) for c in self.columns]) + "\n")
        self._n += 1
        if self._n % self._flush_every == 0:
            self.flush()

    def flush(self) -> None:
        """Write the rows not yet written."""
        if self._fd < 0 or not self._rows:
            return
        rows, self._rows = self._rows, []
        data = "".join(rows).encode()
        try:
            self._offset += _write_all(self._fd, data)
            if os.fstat(self._fd).st_nlink == 0:  # removed (its folder deleted): writes go nowhere
                raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT))
        except OSError as exc:
            self._fail(exc, rows, getattr(exc, "written", 0))

    def _fail(self, exc: OSError, rows: list[str], written: int) -> None:
        """Truncate the file to the whole ``rows`` of the ``written`` bytes, close it and raise."""
        keep = self._offset
        for r in rows:
            n = len(r.encode())
            if written < n:
                break
            keep, written = keep + n, written - n
        try:
            os.ftruncate(self._fd, keep)  # frees blocks: works on a full disk
        except OSError:
            pass
        self._close_fd()
        self.failed = write_error(exc, self.path)
        raise self.failed from None

    def _close_fd(self) -> None:
        fd, self._fd = self._fd, -1
        try:
            os.close(fd)
        except OSError:
            pass

    def close(self) -> None:
        """Write what is left, sync and close; safe to call again (or after a failure)."""
        if self._fd < 0:
            return
        self.flush()
        try:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = -1
        except OSError as exc:
            self._close_fd()
            self.failed = write_error(exc, self.path)
            raise self.failed from None


def open_run(out: Path, scenario: str, columns: tuple[str, ...],
             writer: type[LogWriter] = LogWriter) -> tuple[LogWriter, LogWriter]:
    """A run's records: its folder ``out``, ``scenario.toml`` (the text ``scenario``), and the
    ``writer`` of log.csv (``columns``) and of timing.csv. :class:`WriteError` (nothing left
    open) when one of them cannot be written."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(exc, out) from None
    write_atomic(out / "scenario.toml", scenario)
    log = writer(out / "log.csv", columns)
    try:
        return log, writer(out / "timing.csv", TIMING_COLUMNS)
    except BaseException:
        log.close()
        raise


def close_all(*closers: Callable[[], object]) -> WriteError | None:
    """Call each of ``closers`` (a writer's ``close``), whether or not one before failed; the first
    :class:`WriteError` they raised, None if none did."""
    first = None
    for close in closers:
        try:
            close()
        except WriteError as exc:
            first = first or exc
    return first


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


def write_atomic(path: Path, text: str | bytes) -> None:
    """Write ``text`` to ``path`` through a temporary file, fsync and a rename: the whole file or
    none, never a torn one; the temporary is removed when it fails (:class:`WriteError`)."""
    path = Path(path)
    data = text.encode() if isinstance(text, str) else text
    tmp = None
    try:
        fd, tmp = _create_temp(path)
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise write_error(exc, path) from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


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
