"""The mapping-free identification conditions (conditions_identification.py): each one the
condition it builds on with the options it names and no other, the parameters the reports name
as chosen, and the `mapping-free` alias."""

import numpy as np
import pytest

from fconcepts.cli import main
from fconcepts.conditions import CONDITIONS


def _runs_with(grid, names, **params):
    """Run 0 of the conditions ``names`` on the grid world with the condition parameters
    ``params`` (the defaults for the rest), and their identifications."""
    from dataclasses import replace

    from fconcepts.conditions_base import ConditionParams
    from fconcepts.experiments import run_one

    cfg, ctx, run_seeds = grid
    c = cfg.with_(conditions=names, condition_params=ConditionParams(**params))
    c_ctx = replace(ctx, params=c.condition_params)
    ident = [CONDITIONS[n].setup(c_ctx, run_seeds[0]).transfer.identification for n in names]
    return run_one(c, c_ctx, run_seeds[0]), ident


def test_the_tight_filter_is_commit_start_with_its_own_pruning_share(grid):
    """localisation-commit-tight prunes at ``tight_prune`` (not ``localisation_prune``) times
    the uniform share; at the same share it runs localisation-commit-start's arrays bit for
    bit, and at its own share it prunes more and so runs otherwise."""
    names = ("localisation-commit-start", "localisation-commit-tight")

    def runs(**params):
        return _runs_with(grid, names, **params)

    same, (start, tight) = runs(tight_prune=0.1)
    support = int(np.count_nonzero(tight.prior))
    assert support > 100
    assert start.pruning_share() == tight.pruning_share() == 0.1 / support
    for f in ("returns", "advised", "greedy_return"):
        np.testing.assert_array_equal(same[f"localisation-commit-tight/{f}"],
                                      same[f"localisation-commit-start/{f}"])
    own, (start, tight) = runs()
    assert tight.pruning_share() == pytest.approx(0.3 / support) and start.sp_prune == 0.1
    assert not np.array_equal(own["localisation-commit-tight/returns"],
                              own["localisation-commit-start/returns"])
    np.testing.assert_array_equal(own["localisation-commit-start/returns"],
                                  same["localisation-commit-start/returns"])
    moved, _ = runs(localisation_prune=0.5)  # the other conditions' share does not reach it
    np.testing.assert_array_equal(moved["localisation-commit-tight/returns"],
                                  own["localisation-commit-tight/returns"])


def test_smoothing_changes_only_what_later_episodes_read(grid):
    """localisation-commit-smooth is localisation-commit-tight whose counts are smoothed at
    each episode's end: the first episode, which reads no smoothed count, is tight's step for
    step (returns, lengths, advised steps), and the run then goes its own way."""
    res, (tight, smooth) = _runs_with(
        grid, ("localisation-commit-tight", "localisation-commit-smooth"))
    assert smooth.smooth and not tight.smooth
    assert smooth.pruning_share() == tight.pruning_share()
    for f in ("returns", "lengths", "advised"):
        a, b = res[f"localisation-commit-tight/{f}"], res[f"localisation-commit-smooth/{f}"]
        assert a[0] == b[0], f
        assert not np.array_equal(a, b), f


def _options_apart(grid, names, *options):
    """Run 0 of the two conditions ``names`` (default parameters) and their identifications,
    after checking that these differ in ``options`` only, and that the runs differ."""
    from dataclasses import fields

    res, (first, second) = _runs_with(grid, names)
    for f in fields(first):
        same = _same(getattr(first, f.name), getattr(second, f.name))
        assert same == (f.name not in options), f.name
    assert not np.array_equal(res[f"{names[0]}/returns"], res[f"{names[1]}/returns"])
    return res, first, second


def test_the_mode_condition_is_smoothing_with_the_posteriors_mode_as_hypothesis(grid):
    """localisation-commit-mode is localisation-commit-smooth with the posterior's mode as
    each hypothesis (every other option the same), and its runs differ."""
    _, smooth, mode = _options_apart(
        grid, ("localisation-commit-smooth", "localisation-commit-mode"), "commit_mode")
    assert mode.commit_mode and not smooth.commit_mode


def test_the_fast_condition_is_the_resting_mode_without_smoothing(grid):
    """localisation-commit-fast is localisation-commit-mode-lazy without the smoothing pass
    (every other option the same), and its runs differ."""
    _, lazy, fast = _options_apart(
        grid, ("localisation-commit-mode-lazy", "localisation-commit-fast"), "smooth")
    assert lazy.smooth and not fast.smooth
    assert fast.lazy and fast.commit_mode and fast.commit


def test_the_budget_condition_is_the_fast_one_with_its_own_three_constants(grid):
    """localisation-commit-budget is localisation-commit-fast with ``budget_c0``,
    ``budget_eps`` and ``budget_expand`` in place of ``commit_c0``, ``localisation_eps`` and
    ``localisation_expand``: with those three set to its own it runs localisation-commit-fast's
    arrays bit for bit; with the defaults it runs otherwise; and it reads only its own three."""
    names = ("localisation-commit-fast", "localisation-commit-budget")

    def runs(**params):
        return _runs_with(grid, names, **params)

    base, fast, budget = _options_apart(grid, names, "c0", "eps", "sp_expand")
    assert (budget.c0, budget.eps, budget.sp_expand) == (3000.0, 0.03, 0.9)
    assert (fast.c0, fast.eps, fast.sp_expand) == (1e4, 0.05, 0.5)
    same, _ = runs(commit_c0=3000.0, localisation_eps=0.03, localisation_expand=0.9)
    for f in ("returns", "lengths", "advised", "greedy_return"):
        np.testing.assert_array_equal(same[f"localisation-commit-fast/{f}"],
                                      base[f"localisation-commit-budget/{f}"])
    moved, (_, own) = runs(budget_c0=30.0, budget_eps=0.2, budget_expand=0.6)
    assert (own.c0, own.eps, own.sp_expand) == (30.0, 0.2, 0.6)
    np.testing.assert_array_equal(moved["localisation-commit-fast/returns"],
                                  base["localisation-commit-fast/returns"])
    assert not np.array_equal(moved["localisation-commit-budget/returns"],
                              base["localisation-commit-budget/returns"])


@pytest.mark.parametrize("bad", [{"budget_c0": 0.0}, {"budget_eps": 0.0}, {"budget_eps": 0.95},
                                 {"budget_expand": 1.0}, {"budget_eps": 0.5,
                                                          "budget_expand": 0.4}])
def test_the_budget_constants_are_checked(bad):
    """A budget constant out of its range is refused with the rule it breaks and the values."""
    from fconcepts.conditions_base import ConditionParams
    from fconcepts.errors import InputError

    with pytest.raises(InputError, match="budget_c0 > 0 and 0 < budget_eps < budget_expand "
                                             "< 1, got budget_c0 = "):
        ConditionParams(**bad)


def _same(a, b) -> bool:
    """Whether two set-ups (or their parts) are the same: dataclasses field by field, arrays
    by value, anything else by identity or equality."""
    from dataclasses import fields, is_dataclass

    if a is b:
        return True
    if is_dataclass(a) and type(a) is type(b):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape
                and np.array_equal(a, b))
    if isinstance(a, tuple | list) and type(a) is type(b):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


# a valid value other than the default, for each parameter the reports name as chosen
_PERTURBED = {"localisation_c0": 77.0, "commit_c0": 77.0, "tight_prune": 0.77,
              "budget_c0": 77.0, "budget_eps": 0.07, "budget_expand": 0.77, "short_advice": 7}


def test_the_chosen_parameters_name_the_conditions_that_depend_on_them(grid):
    """The reports say which conditions use each chosen parameter (conditions.CHOSEN, SPEC
    10): every condition listed sets up otherwise when the parameter changes, and every other
    condition whose set-up reads it (as oracle-state's filter keeps the c0 it never uses)
    runs the same arrays bit for bit."""
    from dataclasses import replace

    from fconcepts.conditions import CHOSEN
    from fconcepts.experiments import run_one

    cfg, ctx, run_seeds = grid
    assert set(_PERTURBED) == set(CHOSEN)
    seed = run_seeds[0]
    base = {n: CONDITIONS[n].setup(ctx, seed) for n in CONDITIONS}
    for param, (conds, _) in CHOSEN.items():
        moved = replace(ctx, params=replace(ctx.params, **{param: _PERTURBED[param]}))
        readers = {n for n in CONDITIONS if not _same(base[n], CONDITIONS[n].setup(moved, seed))}
        assert set(conds) <= readers, (param, set(conds) - readers)
        others = tuple(sorted(readers - set(conds)))
        if others:
            c = cfg.with_(conditions=others)
            a, b = run_one(c, ctx, seed), run_one(c, moved, seed)
            for key in a:
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{param}: {key}")


def test_mapping_free_is_an_alias_of_the_chosen_condition_and_says_so(tmp_path):
    """`mapping-free` runs exactly its chosen condition (the same arrays, run by run), and the
    report says what it stands for and on what it was chosen (SPEC 10)."""
    import numpy as np

    from fconcepts.conditions import MAPPING_FREE

    assert CONDITIONS["mapping-free"].setup is CONDITIONS[MAPPING_FREE].setup
    out = tmp_path / "alias"
    assert main(["compare", "gridworld", "--runs", "2", "--episodes", "8", "--source-episodes",
                 "300", "--no-figures", "--resamples", "50", "--conditions",
                 f"none,{MAPPING_FREE},mapping-free", "--out", str(out)]) == 0
    with np.load(out / "gridworld" / "results.npz") as z:
        for f in ("returns", "advised", "greedy_return"):
            np.testing.assert_array_equal(z[f"mapping-free_{f}"], z[f"{MAPPING_FREE}_{f}"])
    md = (out / "gridworld" / "compare.md").read_text()
    assert f"`mapping-free` = `{MAPPING_FREE}`: chosen on development root seed 0" in md
