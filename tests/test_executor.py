"""The executor's cells: one condition on a block of runs, every (condition, run) once, block
by block; a run is saved when all its conditions are done; processes and serial agree."""

import numpy as np

from fconcepts.runner import Executor, RunStore

CONDITIONS = ("none", "hierarchy", "localisation")


def make_run():
    def run(k, conditions):
        return {f"{c}/returns": np.array([k * 10.0 + i]) for i, c in enumerate(CONDITIONS)
                if c in conditions}
    return run


def test_cells_cover_every_condition_and_run_once_block_by_block():
    cells = Executor(jobs=2).cells("case", CONDITIONS, list(range(40)))
    pairs = [(c.condition, k) for c in cells for k in c.runs]
    assert sorted(pairs) == sorted((c, k) for c in CONDITIONS for k in range(40))
    assert [c.condition for c in cells[:3]] == list(CONDITIONS)  # block 0's conditions first
    assert all(c.runs == cells[0].runs for c in cells[:3]) and len(cells[0].runs) == 2


def test_processes_and_serial_store_the_same_complete_runs(tmp_path):
    keys = [f"{c}/returns" for c in CONDITIONS]
    got = {}
    for jobs in (1, 2):
        store = RunStore(tmp_path / f"j{jobs}")
        got[jobs] = Executor(jobs).run(make_run, 12, store, keys, CONDITIONS, label="t")
        assert sorted(got[jobs]) == list(range(12))
        for k in range(12):  # every stored run holds all its conditions
            assert sorted(store.load(k, keys)) == sorted(keys)
            assert store.load(k, keys)["localisation/returns"][0] == k * 10.0 + 2
    for k in range(12):
        for key in keys:
            np.testing.assert_array_equal(got[1][k][key], got[2][k][key])
