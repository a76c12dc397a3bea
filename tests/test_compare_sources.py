"""``compare --sources K``: one protocol with K sources, the tables pooled over them with a
nested bootstrap (sources, then runs), so that one source is not treated as the world."""

import csv

import pytest

from fconcepts.cli import main
from fconcepts.statistics import NESTED

TINY = ["--runs", "4", "--episodes", "12", "--source-episodes", "300", "--no-figures",
        "--jobs", "1", "--resamples", "200", "--conditions", "none,hierarchy"]


def read(path):
    with open(path) as fh:
        return {(r["condition"], r["metric"]): r for r in csv.DictReader(fh)}


def test_pooled_tables_are_the_mean_over_sources_with_nested_intervals(tmp_path, capsys):
    assert main(["compare", "gridworld", *TINY, "--sources", "2", "--out", str(tmp_path)]) == 0
    assert "x 2 sources" in capsys.readouterr().out
    folder = tmp_path / "gridworld-2-sources"
    one = read(folder / "source-spawned" / "gridworld" / "metrics.csv")
    two = read(folder / "source-1001" / "gridworld" / "metrics.csv")
    pooled = read(folder / "metrics.csv")
    key = ("hierarchy", "jumpstart")
    # the same number of runs per source: the pooled mean is the mean of the sources' means
    assert float(pooled[key]["value"]) == pytest.approx(
        (float(one[key]["value"]) + float(two[key]["value"])) / 2)
    assert pooled[key]["ci_method"] == NESTED
    assert one[key]["ci_method"] != NESTED
    md = (folder / "compare.md").read_text()
    assert "Pooled over 2 sources (source seeds spawned from the root, 1001)" in md
    assert "nested bootstrap" in md


def test_one_source_is_the_default_layout(tmp_path):
    assert main(["compare", "gridworld", *TINY, "--out", str(tmp_path)]) == 0
    assert (tmp_path / "gridworld" / "metrics.csv").exists()
    assert not list(tmp_path.glob("*-sources"))


def test_sources_must_be_at_least_one(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:  # argparse's error
        main(["compare", "gridworld", *TINY, "--sources", "0", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "--sources must be at least 1, got 0" in capsys.readouterr().err
