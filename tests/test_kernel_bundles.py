"""The kernels' seams (issue 11): few named bundles per jitted function, every jitted function
cached, a learner that imports nothing of transfer, and bundles borrowed without leaks."""

import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "fconcepts"
MAX_PARAMETERS = 12


def jitted_functions():
    """``(file, function node, decorator node)`` of every ``@nb.njit(...)`` in the package."""
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.FunctionDef):
                continue
            for dec in node.decorator_list:
                call = dec if isinstance(dec, ast.Call) else None
                target = call.func if call else dec
                if getattr(target, "attr", getattr(target, "id", None)) == "njit":
                    yield path.relative_to(SRC), node, call


def test_no_jitted_function_takes_more_than_twelve_parameters():
    found = list(jitted_functions())
    assert len(found) > 20  # the scan sees the kernels
    too_many = {f"{p}::{f.name}": len(f.args.args) for p, f, _ in found
                if len(f.args.args) > MAX_PARAMETERS}
    assert not too_many, f"more than {MAX_PARAMETERS} parameters: {too_many}"


def test_every_jitted_function_is_cached():
    uncached = [f"{p}::{f.name}" for p, f, call in jitted_functions()
                if not any(k.arg == "cache" and getattr(k.value, "value", None) is True
                           for k in (call.keywords if call else ()))]
    assert not uncached, f"@njit without cache=True: {uncached}"


def test_the_learner_imports_nothing_of_transfer():
    tree = ast.parse((SRC / "learning.py").read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not {"fconcepts.transfer", "fconcepts.identification", "fconcepts.conditions",
                "fconcepts.conditions_base", "fconcepts.conditions_identification"} & names, names


def test_borrowed_bundles_leak_nothing():
    """Kernels that borrow their bundles (``_nrt=False``) must leave numba's reference counts
    balanced: every allocation the kernels make is freed, in every transfer mode."""
    code = textwrap.dedent("""
        import numpy as np
        from numba.core.runtime import rtsys
        from fconcepts.identification import SourceModel, localisation
        from fconcepts.learning import QLearner, learn
        from fconcepts.evaluation import greedy_check
        from fconcepts.transfer import PolicyReuse, TransferPolicy
        from fconcepts.worlds import FiniteWorld
        from fconcepts.hierarchy import HierarchyArrays as A

        rng = np.random.default_rng(0)
        S, m = 8, 3
        world = FiniteWorld.from_deterministic(
            rng.integers(0, S, (S, m)), rng.normal(size=(S, m)).round(1),
            rng.random((S, m)) < 0.1, np.full(S, 1 / S), noise=0.2)
        src = learn(world, 30, seed=0, record_outcomes=True)
        model = SourceModel.from_outcome_counts(world, np.arange(S), src.outcome_counts)
        q = rng.normal(size=(7, m))
        arrays = A(q, rng.random((7, m)), q, np.array([0, 4, 6, 7]), 6)
        policies = [None, TransferPolicy(arrays, handover="seed", fade=True),
                    TransferPolicy(arrays, identification=localisation(model, src.Q, gate=0.3),
                                   handover="untried", advise_visits=5),
                    TransferPolicy(arrays, identification=localisation(model, src.Q,
                                                                       sample=True))]
        for policy in policies:  # compile first: compiling allocates too
            QLearner(world).learn(2, seed=1, transfer=policy)
        greedy_check(world, np.arange(S), src.Q, 5)
        before = rtsys.get_allocation_stats()
        for policy in policies:
            QLearner(world).learn(20, seed=2, transfer=policy, optimal=np.ones((S, m), bool),
                                  reuse=None if policy else PolicyReuse(np.zeros(S, np.int64)))
        greedy_check(world, np.arange(S), src.Q, 5)
        after = rtsys.get_allocation_stats()
        assert after.alloc - before.alloc > 0, (before, after)
        assert after.alloc - before.alloc == after.free - before.free, (before, after)
        assert after.mi_alloc - before.mi_alloc == after.mi_free - before.mi_free, (before, after)
        print("balanced", after.alloc - before.alloc)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "NUMBA_NRT_STATS": "1"})
    assert proc.returncode == 0 and "balanced" in proc.stdout, proc.stdout + proc.stderr


def test_the_kernels_get_one_kind_of_array():
    """A read-only or Fortran-ordered array would make numba compile the learning kernel again
    (about 20 s each, once per kind): the arrays given to the kernels are C-contiguous and
    writable, with the same values, copied only where they were not."""
    import numpy as np

    from fconcepts._kernels.bundles import kernel_array
    from fconcepts.learning import QLearner, sensor_bundle
    from fconcepts.worlds.taxi import taxi_world

    plain = np.arange(6, dtype=np.int64)
    assert kernel_array(plain, np.int64) is plain
    frozen = plain.copy()
    frozen.flags.writeable = False
    fortran = np.asfortranarray(np.arange(12.0).reshape(3, 4))
    for a, dtype in ((frozen, np.int64), (fortran, np.float64), (plain, np.float64)):
        got = kernel_array(a, dtype)
        assert got.flags.c_contiguous and got.flags.writeable and got.dtype == dtype
        np.testing.assert_array_equal(got, a)
    assert sensor_bundle(frozen).table.flags.writeable
    world = taxi_world()
    q0 = np.asfortranarray(np.ones((world.n_states, world.n_actions)))
    agent = QLearner(world, q_init=q0)
    assert agent.Q.flags.c_contiguous and not np.shares_memory(agent.Q, q0)
    np.testing.assert_array_equal(agent.Q, q0)
