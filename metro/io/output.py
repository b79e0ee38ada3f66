"""Writing outputs safely: atomic (temp file + rename), never overwriting without ``force``.

A command checks every output with :func:`check_writable` before it starts work, and writes
each with :func:`write_text_atomic`, so a failure leaves no partial or overwritten file behind.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

import metro
from metro.errors import OutputExistsError


def check_writable(path: str | Path, force: bool) -> Path:
    """Raise :class:`OutputExistsError` if ``path`` exists and ``force`` is false."""
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; use --force to overwrite it")
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish_mode(path: str | Path, directory: bool = False) -> None:
    # mkstemp/mkdtemp create private (0600/0700) entries; results are meant to be shared.
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def write_text_atomic(path: str | Path, text: str, force: bool = False) -> Path:
    """Write ``text`` to ``path`` via a temp file in the same folder and an atomic rename."""
    path = check_writable(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        _publish_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_bytes_atomic(path: str | Path, data: bytes, force: bool = False) -> Path:
    """Binary twin of :func:`write_text_atomic`."""
    path = check_writable(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        _publish_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def to_json_text(obj: dict) -> str:
    """JSON with full-precision floats (Python's repr round-trips exactly)."""
    return json.dumps(obj, indent=2, allow_nan=False, default=_json_default) + "\n"


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def write_json_atomic(path: str | Path, obj: dict, force: bool = False) -> Path:
    return write_text_atomic(path, to_json_text(obj), force)


def write_points_csv(path: str | Path, ids: Sequence[str], values: np.ndarray,
                     columns: Sequence[str], force: bool = False,
                     comments: Sequence[str] = ()) -> Path:
    """Write ``id,<columns>`` rows at full precision (repr floats), ids in the given order."""
    buf = io.StringIO()
    for line in comments:
        buf.write(f"# {line}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["id", *columns])
    for pid, row in zip(ids, np.asarray(values, dtype=np.float64), strict=True):
        writer.writerow([pid, *(repr(float(v)) for v in row)])
    return write_text_atomic(path, buf.getvalue(), force)


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def provenance(inputs: Sequence[str | Path] = (), argv: Sequence[str] | None = None) -> dict:
    """Who made a result, when, how, from what: metro version, command line, UTC time, sha256s."""
    return {
        "metro_version": metro.__version__,
        "command_line": list(sys.argv if argv is None else argv),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "inputs": [{"path": str(p), "sha256": sha256_file(p)} for p in inputs],
    }


class OutputDir:
    """Build a results folder in a temp sibling and move it into place only on success.

    >>> import tempfile, pathlib
    >>> root = pathlib.Path(tempfile.mkdtemp())
    >>> with OutputDir(root / "out", force=False) as tmp:
    ...     _ = (tmp / "a.txt").write_text("x")
    >>> sorted(p.name for p in (root / "out").iterdir())
    ['a.txt']
    """

    def __init__(self, path: str | Path, force: bool):
        self.path = check_writable(path, force)
        self.tmp: Path | None = None

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        _publish_mode(self.tmp, directory=True)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self.tmp is not None
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        if self.path.exists():  # --force was given: replace the old folder as a whole
            old = self.path.with_name(f".{self.path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            self.path.rename(old)
            self.tmp.rename(self.path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            self.tmp.rename(self.path)
