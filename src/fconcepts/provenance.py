"""What produced a result: the code, the versions and the input files, as digests.

A result folder is resumed only when the runs in it were produced by what would produce them
now: the same protocol (``config.json``'s parameters, :mod:`fconcepts.reproduce`) and the same
*provenance record* (:func:`record`):

- ``versions``: fconcepts, Python and the dependencies that can change a number
  (:data:`NUMERIC_DEPENDENCIES`; matplotlib only draws, and figures are redrawn on every
  invocation);
- ``code``: :func:`code_digest`, a digest of the normalised code of the package (the rule is
  :func:`code_files`): the AST of each module without its docstrings, so a comment, a
  docstring or a reformatting changes nothing, while any change of code does;
- ``case_code``: the same digest of the module that defines a case's ``build`` function, when
  that module is not part of fconcepts (a user's own case, ``module:name``);
- ``inputs``: the SHA-256 of the *contents* of every input file of the protocol
  (:func:`input_digests`): the case's world options of kind ``"path"`` (the grid world's
  ``map``) and the ``concepts`` file, so that an edited file is not mistaken for the old one
  because its path is the same.

:func:`differences` names what differs between two records, in words for an error message.
The sweeps (issue 16) key their cells by the same digests.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import inspect
import platform
from collections.abc import Iterable
from fnmatch import fnmatch
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fconcepts._version import __version__
from fconcepts.errors import InputError

if TYPE_CHECKING:
    from fconcepts.cases import Case
    from fconcepts.experiments import ProtocolConfig

#: The dependencies whose version can change a number of a run (checked on resume).
NUMERIC_DEPENDENCIES = ("numpy", "numba", "llvmlite", "scipy", "gymnasium")

#: The package's files left out of :func:`code_digest` (patterns relative to the package's
#: folder): they parse the command line, draw, reduce finished runs to metrics, statistics,
#: tables and reports (all redone from the run files on every invocation, so a new reduction
#: applies to stored runs without recomputing them), benchmark, or hold the slow references
#: only tests and benchmarks use. Everything else, the kernels and every module they or the
#: runs depend on, counts; ``tests/test_provenance.py`` checks that no counted module imports
#: a left-out one at its top level.
EXCLUDED = ("cli.py", "cli_*.py", "__main__.py", "plots.py", "plots_*.py", "figures.py",
            "report.py", "metrics.py", "statistics.py", "survival.py", "transfer_metrics.py",
            "compare.py", "compare_*.py", "sensitivity.py", "sweep_report.py", "reference*.py",
            "worlds/render.py", "bench/*")

#: Package data that can enter a number (the built-in maps, the example points): digested
#: by their bytes.
DATA = ("worlds/maps/*.txt", "data/*.json", "data/*.npz")

_PACKAGE = Path(__file__).resolve().parent
_SHORT = 12  # hex digits of a digest shown in a message


# -- code ------------------------------------------------------------------------------------

def _strip_docstrings(tree: ast.AST) -> ast.AST:
    """``tree`` without the docstrings of its module, classes and functions."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:]
    return tree


def normalised_source(text: str, name: str = "<source>") -> str:
    """The normalised form of Python source: the dump of its AST without docstrings and
    without line and column numbers. Comments, docstrings, blank lines and formatting do not
    enter it; every change of code does.

    Parameters
    ----------
    text : str
        Python source.
    name : str
        The file named in a syntax error.

    Returns
    -------
    str
    """
    try:
        tree = ast.parse(text, filename=name)
    except SyntaxError as exc:
        raise InputError(f"{name}: not valid Python ({exc.msg}, line {exc.lineno})") from None
    return ast.dump(_strip_docstrings(tree), include_attributes=False)


def source_digest(text: str, name: str = "<source>") -> str:
    """SHA-256 (hex) of :func:`normalised_source` of ``text``."""
    return hashlib.sha256(normalised_source(text, name).encode()).hexdigest()


def code_files(package: Path | None = None) -> list[Path]:
    """The files of the package that :func:`code_digest` covers: every ``.py`` file but
    :data:`EXCLUDED`, and the data files :data:`DATA`, sorted by their relative path."""
    root = Path(package) if package is not None else _PACKAGE
    out = []
    for p in root.rglob("*"):
        rel = p.relative_to(root).as_posix()
        if not p.is_file() or "__pycache__" in p.parts:
            continue
        code = p.suffix == ".py" and not any(fnmatch(rel, pat) for pat in EXCLUDED)
        if code or any(fnmatch(rel, pat) for pat in DATA):
            out.append(p)
    return sorted(out, key=lambda p: p.relative_to(root).as_posix())


def digest_files(files: Iterable[Path], root: Path) -> str:
    """One SHA-256 (hex) over ``files`` (paths relative to ``root`` included): the normalised
    source of a ``.py`` file, the bytes of any other."""
    h = hashlib.sha256()
    for p in files:
        rel = p.relative_to(root).as_posix()
        body = normalised_source(p.read_text(encoding="utf-8"), rel).encode() \
            if p.suffix == ".py" else p.read_bytes()
        h.update(f"{rel}\0{len(body)}\0".encode())
        h.update(body)
    return h.hexdigest()


@functools.cache
def code_digest() -> str:
    """The digest of the code that produces results (:func:`code_files`, normalised by
    :func:`normalised_source`), computed once per process.

    Returns
    -------
    str
        SHA-256, 64 hex digits. It depends on the Python version too (the AST's form), which
        :func:`record` records anyway.
    """
    return digest_files(code_files(), _PACKAGE)


def case_code(case: Case) -> dict[str, str] | None:
    """The module and digest of the code of a case defined outside fconcepts (the module of
    its ``build`` function); None for a built-in case (in :func:`code_digest`). A module
    whose source cannot be found (defined interactively) has the digest ``"unavailable"``."""
    module = inspect.getmodule(case.build)
    name = getattr(module, "__name__", "?")
    if name == "fconcepts" or name.startswith("fconcepts."):
        return None
    try:
        path = inspect.getsourcefile(case.build)
        text = Path(path).read_text(encoding="utf-8") if path else None
    except (OSError, TypeError):
        text = None
    return {"module": name, "sha256": "unavailable" if text is None else source_digest(text)}


# -- input files ------------------------------------------------------------------------------

def input_files(cfg: ProtocolConfig) -> dict[str, str]:
    """The input files of a protocol, by name: each world option of kind ``"path"`` that is
    set (``map``) and ``concepts``. A case whose option names a file declares it so
    (:class:`fconcepts.cases.CaseOption`, ``kind="path"``)."""
    from fconcepts.worlds.gridmap import map_file  # a shipped map's name: its package file

    out = {name: str(map_file(value) if name == "map" else value)
           for name, value in cfg.options.items()
           if value is not None and cfg.spec.options[name].kind == "path"}
    if cfg.concepts is not None:
        out["concepts"] = str(cfg.concepts)
    return out


def file_digest(path: str | Path, what: str = "input") -> str:
    """SHA-256 (hex) of the bytes of a file; ``what`` names it in the error of an unreadable
    one."""
    p = Path(path)
    h = hashlib.sha256()
    try:
        with p.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except FileNotFoundError:
        raise InputError(f"{what} file {p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{what} file {p}: is a folder, expected a file") from None
    except OSError as exc:
        raise InputError(f"{what} file {p}: cannot read: {exc.strerror}") from None
    return h.hexdigest()


def input_digests(cfg: ProtocolConfig) -> dict[str, str]:
    """SHA-256 (hex) of the contents of every input file of ``cfg`` (:func:`input_files`),
    by name (``{"map": ..., "concepts": ...}``)."""
    return {name: file_digest(path, "concept" if name == "concepts" else name)
            for name, path in input_files(cfg).items()}


# -- the record --------------------------------------------------------------------------------

def versions(extra: tuple[str, ...] = ()) -> dict[str, str]:
    """fconcepts, Python and :data:`NUMERIC_DEPENDENCIES` (then ``extra``) with their
    versions ("missing" for a package not installed)."""
    out = {"fconcepts": __version__, "python": platform.python_version()}
    for name in (*NUMERIC_DEPENDENCIES, *extra):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def record(cfg: ProtocolConfig) -> dict[str, Any]:
    """What produces the results of ``cfg`` besides its parameters (JSON-ready): ``versions``,
    ``code`` (:func:`code_digest`), ``case_code`` (:func:`case_code`) and ``inputs``
    (``{name: {"path": ..., "sha256": ...}}``, :func:`input_digests`)."""
    digests = input_digests(cfg)
    return {"versions": versions(), "code": code_digest(), "case_code": case_code(cfg.spec),
            "inputs": {name: {"path": path, "sha256": digests[name]}
                       for name, path in input_files(cfg).items()}}


def _short(digest: str | None) -> str:
    return "none" if digest is None else digest[:_SHORT]


def differences(stored: dict[str, Any], current: dict[str, Any]) -> list[str]:
    """What differs between a stored record and the current one, one phrase each
    ("other code (code digest: stored 3f2a9b1c0d4e, now 9b1c77aa0f12)"); empty when they
    agree."""
    out = []
    old_v, new_v = stored.get("versions") or {}, current.get("versions") or {}
    for name in dict.fromkeys([*new_v, *old_v]):
        if old_v.get(name) != new_v.get(name):
            out.append(f"another {name} (stored {old_v.get(name, 'none')}, now "
                       f"{new_v.get(name, 'none')})")
    if stored.get("code") != current.get("code"):
        out.append(f"other code (code digest: stored {_short(stored.get('code'))}, now "
                   f"{_short(current.get('code'))})")
    old_c, new_c = stored.get("case_code"), current.get("case_code")
    if old_c != new_c:
        module = (new_c or old_c or {}).get("module", "?")
        out.append(f"other code of the case's module {module} (digest: stored "
                   f"{_short((old_c or {}).get('sha256'))}, now "
                   f"{_short((new_c or {}).get('sha256'))})")
    old_i, new_i = stored.get("inputs") or {}, current.get("inputs") or {}
    for name in dict.fromkeys([*new_i, *old_i]):
        a, b = old_i.get(name) or {}, new_i.get(name) or {}
        if a.get("sha256") != b.get("sha256"):
            path = b.get("path") or a.get("path")
            what = "concept file" if name == "concepts" else f"{name} file"
            out.append(f"other contents of the {what} {path} (sha256: stored "
                       f"{_short(a.get('sha256'))}, now {_short(b.get('sha256'))})")
    return out


def phrase(items: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def stamp_differences(stored: dict[str, Any] | None, current: dict[str, Any]) -> str | None:
    """Why a result stamped ``stored`` is not one of ``current`` (stamps are
    ``{"protocol": ..., "provenance": record}``), as the predicate of a sentence ("was
    produced with other code (...)"); None when they agree."""
    if stored == current:
        return None
    if not isinstance(stored, dict) or not isinstance(stored.get("provenance"), dict):
        return ("carries no record of the code and input files that produced it (written by "
                "an earlier fconcepts, or not by fconcepts)")
    old_p, new_p = stored.get("protocol") or {}, current.get("protocol") or {}
    changed = sorted(k for k in dict.fromkeys([*new_p, *old_p]) if old_p.get(k) != new_p.get(k))
    if changed:
        return f"holds results of other parameters (differing: {', '.join(changed)})"
    diffs = differences(stored["provenance"], current["provenance"])
    return f"was produced with {phrase(diffs)}" if diffs else \
        "carries another record of what produced it"
