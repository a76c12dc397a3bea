"""Every number unchanged: ``fconcepts compare all --runs 20`` with every condition of the
redesign reproduces, bit for bit, the digests stored before the redesign (``tests/digests.py``).

The stored file ``tests/data/digests_compare.json`` was written by the code as it stood before
the redesign issue; a refactoring that moves any number of any per-run array, of the source's
tables, of any concept or of any metric fails here, naming what moved. Its "metrics" part was
stored again with the statistics issue (13), which changed the metrics on purpose (paired BCa
intervals from one resampling, new rows, Holm); the runs, sources and concepts it reduces are
those stored before the redesign, unchanged.
"""

import json
from pathlib import Path

import pytest

from digests import numbers
from fconcepts.cli import main

STORED = Path(__file__).with_name("data") / "digests_compare.json"


@pytest.fixture(scope="module")
def compare_all(tmp_path_factory):
    out = tmp_path_factory.mktemp("digests")
    # the conditions stored (those of the redesign); conditions added since are tested apart
    stored = json.loads(STORED.read_text())["gridworld"]["runs"]
    conditions = sorted({k.split("/")[0] for k in stored})
    assert main(["compare", "all", "--runs", "20", "--jobs", "2", "--no-figures",
                 "--conditions", ",".join(conditions), "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("case", ["gridworld", "taxi"])
def test_compare_all_reproduces_the_stored_digests(compare_all, case):
    stored = json.loads(STORED.read_text())[case]
    now = numbers(compare_all / case)
    for part in ("runs", "source", "hierarchy", "metrics"):
        assert set(now[part]) == set(stored[part]), part
        moved = sorted(k for k in stored[part] if now[part][k] != stored[part][k])
        assert not moved, f"{case} {part}: these numbers moved: {moved[:10]}"
