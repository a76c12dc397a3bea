"""Atomic writes and their leftovers: the one place where fconcepts writes a file.

Every output (``.npz`` arrays, JSON, text, figures) is written into a temporary file in the
destination's folder, flushed and fsynced, then renamed over the destination, so that a file
is either absent, its old content, or complete, whatever interrupts the write (Ctrl-C,
SIGTERM, kill -9, a full disk). Temporary files are named ``.<name>.<pid>-<random>.tmp``
(never like a result), so a half-written file is never read; :func:`remove_stale_temporaries`
removes those whose writing process is gone.
"""

from __future__ import annotations

import json
import logging
import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

# ".<name>.<pid>-<random>.tmp" (this module), or ".<name>.<pid>.tmp" (fconcepts before 0.2)
TEMPORARY = re.compile(r"^\..+\.(\d+)(?:-[A-Za-z0-9_]+)?\.tmp$")


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None], binary: bool) -> Path:
    """Write through ``write(fh)`` into a temporary file, fsync, then rename it to ``path``.

    On any error (an interrupt included) the temporary file is removed and ``path`` is left
    as it was. Returns ``path``.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}-",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_savez(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> Path:
    """Write an ``.npz`` of ``arrays`` atomically."""
    return atomic_write(path, lambda fh: np.savez(fh, **arrays), binary=True)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write a text file (UTF-8) atomically."""
    return atomic_write(path, lambda fh: fh.write(text), binary=False)


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


def atomic_save_figure(fig, path: str | os.PathLike, **savefig: Any) -> Path:
    """Save a matplotlib figure atomically, in the format of ``path``'s suffix."""
    path = Path(path)
    fmt = savefig.pop("format", path.suffix.lstrip(".") or "png")
    return atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, **savefig), binary=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's process (or a pid we cannot check): leave its file
    return True


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files in ``folder`` whose writing process no longer exists.

    A kill -9 during an atomic write leaves its temporary file behind; it is never read, so
    this is tidying only. Files of live processes, and any file not named like a temporary,
    are left alone. Returns the files removed.
    """
    removed: list[Path] = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for p in folder.iterdir():
        m = TEMPORARY.match(p.name)
        if m and p.is_file() and not _alive(int(m.group(1))):
            try:
                p.unlink()
                removed.append(p)
            except OSError:  # gone meanwhile, or not ours to remove: harmless either way
                pass
    if removed:
        log.info("removed %d leftover temporary file(s) in %s", len(removed), folder)
    return removed
