"""``fconcepts concepts build|show``: hierarchies of functional concepts from the command line.

``build`` reads points (``--points P.npz`` with ``q``, ``u`` and optionally ``weights``, taken as
given; or the same keys in a ``.json``), a Q-table (``--q-table T.npz`` with ``Q``, ``U``, ``C``,
normalised per SPEC 3) or the paper's Example 5.1 (``--example 5.1``), builds the hierarchy
(SPEC 6) and saves it as a concept file. ``show`` prints a concept file as a tree.
"""

from __future__ import annotations

import argparse
import json
import zipfile
from importlib import resources
from pathlib import Path

import numpy as np

from fconcepts import concept_files
from fconcepts.cli import parse_list
from fconcepts.clustering import ALGORITHMS, CONCEPT_UNCERTAINTIES, ORDERS
from fconcepts.errors import InputError, require
from fconcepts.functional import FunctionalPoints, points_from_arrays, points_from_qtable
from fconcepts.hierarchy import ACTION_VALUES, Concept, Hierarchy

EXAMPLES = {"5.1": "example_5_1.json"}
_MAX_LISTED = 12


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``concepts`` command group to the ``fconcepts`` parser."""
    concepts = subparsers.add_parser("concepts", help="build and show concept hierarchies",
                                     description="Hierarchies of functional concepts (SPEC 6).")
    sub = concepts.add_subparsers(dest="concepts_command", metavar="ACTION")
    sub.required = True

    b = sub.add_parser("build", help="cluster points or a Q-table into a concept file",
                       description="Build a hierarchy, one level per threshold, and save it.")
    src = b.add_mutually_exclusive_group(required=True)
    src.add_argument("--points", metavar="P.npz",
                     help="points q (n,m), u (n,m), optional weights (n,), taken as given "
                          "(.npz, or .json with the same keys)")
    src.add_argument("--q-table", metavar="T.npz",
                     help="a Q-table: Q, U, C of shape (S,m); states are normalised (SPEC 3)")
    src.add_argument("--example", choices=sorted(EXAMPLES),
                     help="the paper's Example 5.1 points (default thresholds 0.3,0.5,0.7)")
    b.add_argument("--thresholds", metavar="E1,E2,...",
                   help="increasing positive thresholds, one level each (required unless "
                        "--example)")
    b.add_argument("--out", required=True, metavar="H.json", help="concept file to write")
    b.add_argument("--algorithm", choices=ALGORITHMS, default="bsas")
    b.add_argument("--order", choices=ORDERS, default="given",
                   help="presentation order (shuffle: seeded, one permutation per level)")
    b.add_argument("--seed", type=int, default=None, help="seed of --order shuffle")
    b.add_argument("--action-values", choices=ACTION_VALUES, default="inherit",
                   help="inherit from the most compact child, or the centre (SPEC 6)")
    b.add_argument("--concept-uncertainty", choices=CONCEPT_UNCERTAINTIES, default="spread",
                   help="U_FC: eq. 12 spread, or spread plus the centre's uncertainty")
    b.add_argument("--skip-unmerged", action="store_true",
                   help="skip a level that merges nothing and go on with the next threshold")
    b.add_argument("--max-clusters", type=int, default=None, help="cluster cap per level")
    b.set_defaults(func=_build)

    s = sub.add_parser("show", help="print a concept file as a tree",
                       description="The hierarchy top down, with counts per level.")
    s.add_argument("file", metavar="H.json")
    s.add_argument("--depth", type=int, default=None,
                   help="levels to expand below the top (default: all)")
    s.add_argument("--decimals", type=int, default=3, help="decimals of the values shown")
    s.set_defaults(func=_show)


# ---- input files -------------------------------------------------------------------------------

_NPZ = "an .npz archive of arrays (numpy.savez)"
_ZIP_MAGIC, _NPY_MAGIC = b"PK", b"\x93NUMPY"


def _input_file(p: Path, what: str) -> bytes:
    """Refuse a path that is no regular, non-empty file, saying what it is instead of
    ``what``; return the file's first bytes."""
    require(p.exists(), f"{p}: no such file")
    require(not p.is_dir(), f"{p}: is a folder; expected {what}")
    require(p.is_file(), f"{p}: exists but is not a regular file (a device or a pipe?), so "
                         f"not a readable input file; expected {what}")
    try:
        with p.open("rb") as fh:
            head = fh.read(len(_NPY_MAGIC))
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror})") from None
    require(len(head) > 0, f"{p}: exists but is empty; expected {what}")
    return head


def _read_npz(path: str, required: tuple[str, ...], optional: tuple[str, ...] = (),
              what: str = _NPZ) -> dict[str, np.ndarray]:
    p = Path(path)
    head = _input_file(p, what)
    require(not head.startswith(_NPY_MAGIC), f"{p}: a single .npy array, not an .npz archive; "
                                             f"save the arrays by name with numpy.savez "
                                             f"(expected {what})")
    require(head.startswith(_ZIP_MAGIC), f"{p}: exists but is not a readable .npz archive: it "
                                         "does not start as a zip archive does (a text "
                                         f"file?); expected {what}")
    try:
        z = np.load(p, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise InputError(f"{p}: not an .npz archive (a single .npy array?); save the arrays "
                             "with numpy.savez")
        with z:
            arrays = {k: z[k] for k in z.files}
    except InputError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{p}: exists but is not a readable .npz archive, truncated or "
                         f"corrupt? ({exc})") from None
    except Exception as exc:
        # A damaged archive fails in many more ways (an "encrypted" or unknown compression
        # flag, a shape too large for memory, ...): each is a corrupt file, never a traceback.
        raise InputError(f"{p}: exists but is not a readable .npz archive, truncated or "
                         f"corrupt? ({type(exc).__name__}: {exc})") from None
    missing = [k for k in required if k not in arrays]
    want = ", ".join(required) + "".join(f", optional {k}" for k in optional)
    require(not missing, f"{p}: missing array {', '.join(map(repr, missing))} (found: "
                         f"{', '.join(sorted(arrays)) or 'none'}); expected {want}")
    return {k: arrays[k] for k in required + optional if k in arrays}


def _read_json_points(path: Path) -> dict[str, object]:
    _input_file(path, "a JSON points file (an object with keys q, u and optionally weights)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InputError(f"{path}: not valid JSON, truncated or corrupt? ({exc})") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    require(isinstance(doc, dict) and "q" in doc and "u" in doc,
            f"{path}: expected a JSON object with keys q, u and optionally weights")
    return {k: doc[k] for k in ("q", "u", "weights") if k in doc}


def _with_source(source: str, fn, *args) -> FunctionalPoints:
    try:
        return fn(*args)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None


def _load_input(args: argparse.Namespace) -> tuple[FunctionalPoints, list[float] | None, str]:
    if args.example:
        res = resources.files("fconcepts") / "data" / EXAMPLES[args.example]
        doc = json.loads(res.read_text(encoding="utf-8"))
        return points_from_arrays(doc["q"], doc["u"]), doc["thresholds"], \
            f"example {args.example}"
    if args.points:
        p = Path(args.points)
        arrays = _read_json_points(p) if p.suffix == ".json" else \
            _read_npz(args.points, ("q", "u"), ("weights",), "a points file: .npz with "
                      "arrays q, u and optionally weights, or .json")
        pts = _with_source(str(p), points_from_arrays, arrays["q"], arrays["u"],
                           arrays.get("weights"))
        return pts, None, f"points {p}"
    arrays = _read_npz(args.q_table, ("Q", "U", "C"), (), "a Q-table: .npz with arrays Q, "
                       "U and C")
    pts = _with_source(args.q_table, points_from_qtable, arrays["Q"], arrays["U"], arrays["C"])
    print(f"{args.q_table}: {pts.n_input} states, {pts.n_dropped} dropped (no visited action "
          f"or ||Q_s|| = 0), {pts.n_points} functional points")
    return pts, None, f"q-table {args.q_table}"


# ---- commands ----------------------------------------------------------------------------------

def _build(args: argparse.Namespace) -> int:
    require(args.thresholds is not None or args.example,
            "--thresholds is required, e.g. --thresholds 0.3,0.5,0.7")
    thresholds = None if args.thresholds is None else \
        list(parse_list(args.thresholds, "--thresholds"))
    pts, default_thresholds, source = _load_input(args)
    thresholds = default_thresholds if thresholds is None else thresholds
    h = Hierarchy.build(pts, thresholds, algorithm=args.algorithm, order=args.order,
                        seed=args.seed, action_values=args.action_values,
                        concept_uncertainty=args.concept_uncertainty,
                        skip_unmerged=args.skip_unmerged, max_clusters=args.max_clusters)
    h.metadata["source"] = source
    out = concept_files.save(h, args.out)
    counts = ", ".join(f"L{lev.level}(eps {lev.eps:g}): {lev.n_concepts}" for lev in h.levels)
    print(f"{pts.n_points} points -> {h.n_levels} levels, concepts per level {counts}; "
          f"saved {out}")
    return 0


def _fmt(v: np.ndarray, decimals: int) -> str:
    return "[" + ", ".join(f"{x:.{decimals}f}" for x in v) + "]"


def _ids(ids: np.ndarray, prefix: str) -> str:
    shown = ", ".join(f"{prefix}{i}" for i in ids[:_MAX_LISTED])
    more = len(ids) - _MAX_LISTED
    return shown + (f", ... (+{more} more)" if more > 0 else "")


def _concept_line(c: Concept, level: int, decimals: int) -> str:
    kids = _ids(c.children, "row ") if level == 1 else _ids(c.children, f"L{level - 1}.")
    return (f"L{level}.{c.id}  weight {c.weight:g}  centre {_fmt(c.center_q, decimals)}  "
            f"U {_fmt(c.center_u, decimals)}  action_values {_fmt(c.action_values, decimals)}  "
            f"children: {kids}")


def _tree(h: Hierarchy, level: int, c: Concept, depth: int, indent: str, decimals: int,
          lines: list[str]) -> None:
    lines.append(indent + _concept_line(c, level, decimals))
    if level > 1 and depth > 0:
        below = h.levels[level - 2]
        for i in c.children:
            _tree(h, level - 1, below.concepts[int(i)], depth - 1, indent + "    ", decimals,
                  lines)


def _show(args: argparse.Namespace) -> int:
    require(args.decimals >= 0, "--decimals must be >= 0")
    require(args.depth is None or args.depth >= 0, "--depth must be >= 0")
    h = concept_files.load(args.file)
    n_rows = sum(len(c.states) for c in h.levels[0].concepts)
    meta = ", ".join(f"{k}={h.metadata[k]}" for k in ("source", "algorithm", "order", "seed",
                                                        "action_values", "concept_uncertainty")
                     if k in h.metadata)
    lines = [f"{args.file}: {n_rows} states, {h.n_actions} actions, H = {h.n_levels} levels "
             f"(thresholds {', '.join(f'{t:g}' for t in h.thresholds)})",
             "concepts per level: " + ", ".join(f"level {lev.level} (eps {lev.eps:g}): "
                                                f"{lev.n_concepts}" for lev in h.levels),
             f"top concept: L{h.n_levels}.{h.top_concept().id}"]
    if meta:
        lines.append(f"parameters: {meta}")
    depth = h.n_levels if args.depth is None else args.depth
    for c in h.levels[-1].concepts:
        _tree(h, h.n_levels, c, depth, "", args.decimals, lines)
    print("\n".join(lines))
    return 0
