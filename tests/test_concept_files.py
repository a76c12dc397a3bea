"""Concept files: the version-1 JSON format, exact round trips, atomic writes, clear errors."""

import copy
import json
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fconcepts import concept_files
from fconcepts._version import __version__
from fconcepts.errors import InputError
from fconcepts.hierarchy import Hierarchy

Q51 = [[0.1, 0.3, -0.5], [-0.6, -0.3, -0.1], [0.3, 0.5, 0.1], [-0.1, 0.2, -0.3],
       [0.2, 0.7, -0.1]]
U51 = [[0.05, 0.1, 0.07], [0.12, 0.19, 0.2], [0.1, 0.05, 0.05], [0.25, 0.2, 0.1],
       [0.1, 0.1, 0.3]]


@pytest.fixture
def example():
    return Hierarchy.build((np.array(Q51), np.array(U51)), [0.3, 0.5, 0.7])


def assert_same(a, b):
    assert a.n_actions == b.n_actions and a.thresholds == b.thresholds
    assert a.metadata == b.metadata and a.n_levels == b.n_levels
    for la, lb in zip(a.levels, b.levels, strict=True):
        assert la.level == lb.level and la.eps == lb.eps and la.n_concepts == lb.n_concepts
        for ca, cb in zip(la.concepts, lb.concepts, strict=True):
            assert ca.id == cb.id and ca.weight == cb.weight
            for f in ("center_q", "center_u", "action_values", "children", "states"):
                va, vb = getattr(ca, f), getattr(cb, f)
                assert va.dtype == vb.dtype and np.array_equal(va, vb), f  # bit for bit


def test_format_exactly(example, tmp_path):
    path = concept_files.save(example, tmp_path / "h.json")
    doc = json.loads(path.read_text())
    assert list(doc) == ["format", "version", "n_actions", "thresholds", "metadata", "levels"]
    assert doc["format"] == "fconcepts.hierarchy" and doc["version"] == 1
    assert doc["n_actions"] == 3 and doc["thresholds"] == [0.3, 0.5, 0.7]
    assert doc["metadata"]["fconcepts_version"] == __version__
    assert doc["metadata"]["algorithm"] == "bsas" and doc["metadata"]["point_weights"] == "unit"
    lev = doc["levels"][0]
    assert list(lev) == ["level", "eps", "concepts"] and lev["level"] == 1 and lev["eps"] == 0.3
    c = lev["concepts"][0]
    assert list(c) == ["id", "center_q", "center_u", "action_values", "children", "states",
                       "weight"]
    assert c["children"] == [0, 3] and c["states"] == [0, 3]
    assert c["weight"] == 2 and isinstance(c["weight"], int)
    assert doc["levels"][2]["concepts"][0]["children"] == [0, 2]


def test_round_trip_exact(example, tmp_path):
    path = concept_files.save(example, tmp_path / "h.json")
    back = concept_files.load(path)
    assert_same(example, back)
    np.testing.assert_array_equal(back.to_arrays().center_u, example.to_arrays().center_u)
    # saving the loaded one gives the same bytes
    again = concept_files.save(back, tmp_path / "h2.json")
    assert again.read_bytes() == path.read_bytes()
    # extra metadata goes to the file, not into the hierarchy
    extra = concept_files.save_hierarchy(example, tmp_path / "h3.json", metadata={"case": "x"})
    assert concept_files.load_hierarchy(extra).metadata == {**example.metadata, "case": "x"}
    assert "case" not in example.metadata


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 60), st.integers(1, 5), st.booleans())
def test_round_trip_random(tmp_path_factory, seed, n, m, weighted):
    rng = np.random.default_rng(seed)
    q, u = rng.normal(size=(n, m)) * 10.0 ** rng.integers(-5, 5), rng.random((n, m))
    w = rng.random(n) + 0.1 if weighted else None
    h = Hierarchy.build((q, u, w), [0.1, 0.4, 1.0], order="shuffle", seed=seed,
                        concept_uncertainty="spread+centre")
    path = concept_files.save(h, tmp_path_factory.mktemp("rt") / "h.json")
    assert_same(h, concept_files.load(path))


def test_atomic_write(example, tmp_path):
    path = tmp_path / "h.json"
    path.write_text("old")
    concept_files.save(example, path)
    assert os.listdir(tmp_path) == ["h.json"]  # no temporary file left
    example.metadata["bad"] = object()  # not JSON: nothing written, the old file kept
    good = path.read_bytes()
    with pytest.raises(InputError, match="cannot be written as JSON"):
        concept_files.save(example, path)
    assert path.read_bytes() == good and os.listdir(tmp_path) == ["h.json"]
    with pytest.raises(InputError, match="does not exist"):
        concept_files.save(example, tmp_path / "nope" / "h.json")


# ---- corrupt files: each problem named, with the file -------------------------------------------


def mutate(doc, fn):
    d = copy.deepcopy(doc)
    fn(d)
    return d


def c0(d, level=0, j=0):
    return d["levels"][level]["concepts"][j]


CASES = [
    (lambda d: d.update(format="something.else"), "format.*not an fconcepts hierarchy"),
    (lambda d: d.update(version=2), "version.*reads version 1"),
    (lambda d: d.pop("n_actions"), "missing field 'n_actions'"),
    (lambda d: d.pop("levels"), "missing field 'levels'"),
    (lambda d: d.pop("metadata"), "missing field 'metadata'"),
    (lambda d: d.update(thresholds=[0.5, 0.3]), "thresholds.*increasing"),
    (lambda d: d.update(levels=[]), "levels: must be a non-empty list"),
    (lambda d: d["levels"][0].pop("eps"), r"levels\[0\]: missing field 'eps'"),
    (lambda d: d["levels"][1].update(level=3), r"levels\[1\].level: must be 2"),
    (lambda d: d["levels"][1].update(eps=0.4), "not one of the thresholds"),
    (lambda d: c0(d).pop("center_u"), r"concepts\[0\]: missing field 'center_u'"),
    (lambda d: c0(d).update(center_q=[0.1, 0.2]), "center_q: must be a list of n_actions = 3"),
    (lambda d: c0(d).update(center_u=[0.1, -0.2, 0.0]), "center_u: must be >= 0"),
    (lambda d: c0(d).update(action_values=[0.1, "x", 0.0]), "action_values: must hold numbers"),
    (lambda d: c0(d).update(id=5), "id: must equal its position 0"),
    (lambda d: c0(d).update(weight=0), "weight: must be a positive"),
    (lambda d: c0(d).update(weight=3), "weight: must equal the number of states, 2"),
    (lambda d: c0(d).update(states=[0, 4]), "children and states must be the same"),
    (lambda d: c0(d).update(children=[3, 0], states=[3, 0]), "strictly increasing"),
    (lambda d: c0(d, 0, 1).update(children=[0], states=[0]), "shares input rows"),
    (lambda d: c0(d, 1, 0).update(children=[0, 7]), "refers to concept 7"),
    (lambda d: c0(d, 1, 1).update(children=[0]), "already belongs to another concept"),
    (lambda d: c0(d, 2, 1).update(states=[1, 2]), "union of its children's states"),
    (lambda d: c0(d, 2, 0).update(weight=5), "sum of its children's weights"),
    (lambda d: d["levels"][2]["concepts"].pop(1), "is no concept's child"),
    (lambda d: c0(d).update(children=[]), "children: must be a non-empty list"),
]


@pytest.mark.parametrize("fn, words", CASES)
def test_bad_documents(example, tmp_path, fn, words):
    doc = mutate(concept_files.to_dict(example), fn)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=words) as info:
        concept_files.load(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("text, words", [
    ("", "not valid JSON"),
    ('{"format": "fconcepts.hierarchy", "version": 1, "n_a', "truncated or corrupt"),
    ("[1, 2]", "must be a JSON object"),
])
def test_bad_text(tmp_path, text, words):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(InputError, match=words):
        concept_files.load(path)


def test_nan_and_infinity_rejected(example, tmp_path):
    text = concept_files._dumps(concept_files.to_dict(example))
    path = tmp_path / "nan.json"
    first = repr(float(example.levels[0].concepts[0].center_q[0]))
    for token in ("NaN", "Infinity", "-Infinity"):
        path.write_text(text.replace(first, token, 1))
        with pytest.raises(InputError, match=f"{token} is not allowed"):
            concept_files.load(path)


def test_not_a_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        concept_files.load(tmp_path / "missing.json")
    with pytest.raises(InputError, match="is a folder"):
        concept_files.load(tmp_path)
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InputError, match="not UTF-8"):
        concept_files.load(binary)
