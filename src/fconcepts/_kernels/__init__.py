"""Private numba kernels. They take and return arrays, scalars and named tuples of them (the
bundles of :mod:`fconcepts._kernels.bundles`); see the public API.

**Numba's cache, keyed on every kernel's source.** Numba stamps a cached function with its own
file's contents only, not with the files of the functions it calls and inlines: edit
``sparse_filter.py`` alone and the learning kernel, whose file did not change, would be loaded
from the cache with the old filter compiled into it (a crash, or numbers from code that no
longer exists). So the kernels are cached in a directory named after a digest of all of this
package's sources (:func:`kernel_sources_digest`), ``numba-<digest>`` in this package's
``__pycache__`` (in ``$NUMBA_CACHE_DIR`` when it is set; in the user's cache directory when the
package's own is not writable): any edit of any kernel compiles every kernel afresh. The
``KEEP`` most recently used of these directories are kept, older ones removed. The setting
applies to the kernels only: numba's own is restored once they are imported, which is why this
module imports them all.
"""

import hashlib
import os
import shutil
from pathlib import Path

import numba

KEEP = 8  # cache directories of other kernel sources kept (about 7 MB each)
_HERE = Path(__file__).resolve().parent


def kernel_sources_digest(folder=_HERE) -> str:
    """A digest of the kernels' sources: every ``*.py`` of ``folder``, names and contents
    (never time stamps), in name order."""
    h = hashlib.sha256()
    for path in sorted(Path(folder).glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


def kernel_cache_dir(folder=_HERE, user_dir: str = "") -> Path:
    """Where the kernels of ``folder`` are cached: ``numba-<digest>`` under ``user_dir``
    (``$NUMBA_CACHE_DIR``) if given, else under ``folder/__pycache__`` if writable, else
    under the user's cache directory (``$XDG_CACHE_HOME`` or ``~/.cache``, ``fconcepts``)."""
    if user_dir:
        base = Path(user_dir)
    else:
        base = Path(folder) / "__pycache__"
        if not _writable(base):
            base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "fconcepts"
    return base / f"numba-{kernel_sources_digest(folder)}"


def prune_cache_dirs(current: Path, keep: int = KEEP) -> list[Path]:
    """Remove the ``numba-*`` siblings of ``current`` beyond the ``keep`` most recently
    modified (``current`` itself is never removed); returns the removed ones."""
    try:
        others = [p for p in current.parent.glob("numba-*") if p.is_dir() and p != current]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return []
    gone = others[keep:]
    for p in gone:
        shutil.rmtree(p, ignore_errors=True)
    return gone


def _import_kernels():
    import importlib
    import pkgutil

    saved = numba.config.CACHE_DIR
    target = kernel_cache_dir(_HERE, saved)
    try:
        target.mkdir(parents=True, exist_ok=True)
        prune_cache_dirs(target)
    except OSError:
        pass  # numba then falls back to its own locations, as without this module
    numba.config.CACHE_DIR = str(target)
    try:
        for info in pkgutil.iter_modules(__path__):
            importlib.import_module(f"{__name__}.{info.name}")
    finally:
        numba.config.CACHE_DIR = saved


_import_kernels()
