"""The seeding module keeps every stream's derivation of before it existed (so that no number
moved), and its streams are apart from each other."""

import numpy as np
import pytest

from fconcepts import seeding
from fconcepts.seeding import Seeds

S = np.random.SeedSequence


def state(seq, n=4):
    return seq.generate_state(n, dtype=np.uint64)


@pytest.mark.parametrize("seed", [0, 1, 7, 2**40])
def test_streams_keep_their_former_derivations(seed):
    source, runs = S(seed).spawn(2)
    children = runs.spawn(30)
    s = Seeds(seed)
    assert np.array_equal(state(s.source()), state(source))
    assert s.source_check() == int(source.generate_state(1)[0])
    for k in (0, 1, 29):
        assert np.array_equal(state(s.run(k)), state(children[k]))
        greedy = S(children[k].entropy, spawn_key=(*children[k].spawn_key, 0x67726479))
        assert np.array_equal(state(seeding.greedy(s.run(k))), state(greedy))
        perm = np.random.default_rng(S(children[k].entropy,
                                       spawn_key=(*children[k].spawn_key, 1))).permutation(50)
        assert np.array_equal(seeding.shuffled(s.run(k)).permutation(50), perm)
    assert np.array_equal(state(Seeds(seed, source_seed=5).source()), state(S(5).spawn(1)[0]))
    assert Seeds(seed).order() == seed and Seeds(seed, order_seed=3).order() == 3
    assert Seeds(seed).bootstrap() == seed


def test_streams_are_apart_and_named_ones_do_not_collide():
    run = Seeds(0).run(3)
    words = [tuple(state(x)) for x in (run, seeding.greedy(run), seeding.named(run, "a"),
                                       seeding.named(run, "b"), Seeds(0).run(4))]
    assert len(set(words)) == len(words)
    keys = {seeding.named_key(n) for n in ("a", "b", "greedy", "order")}
    assert len(keys) == 4 and all(k >= 2**31 for k in keys)  # never 0, 1 or the greedy key
    assert seeding.named_key("a") == seeding.named_key("a")  # a function of the name only


def test_kernel_state_never_all_zero():
    assert seeding.kernel_state(0).any()
    assert np.array_equal(seeding.kernel_state(S(3)), state(S(3)))


# -- development and evaluation seeds (SPEC 10)

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from fconcepts.errors import InputError  # noqa: E402
from fconcepts.experiments import ProtocolConfig  # noqa: E402
from fconcepts.sensitivity import variants  # noqa: E402


def test_evaluation_seeds_come_from_the_reserved_range_and_never_coincide():
    roots, sources = zip(*(seeding.evaluation(k) for k in range(200)), strict=True)
    both = set(roots) | set(sources)
    assert len(both) == 400  # no root is a source, no two evaluations share a seed
    assert min(both) == seeding.EVALUATION_BASE > seeding.DEVELOPMENT[-1]  # not max(): 1e9 steps
    assert all(seeding.is_evaluation_source(s) for s in sources)
    assert not any(seeding.is_evaluation_source(r) for r in roots)
    assert seeding.evaluation(3) == (10**9 + 6, 10**9 + 7)
    with pytest.raises(InputError, match="evaluation index"):
        seeding.evaluation(-1)


@settings(max_examples=50, deadline=None)
@given(k=st.integers(0, 10**6), root=st.integers(0, 10**9 - 1))
def test_an_evaluation_source_is_never_a_development_stream(k, root):
    ev_root, ev_source = seeding.evaluation(k)
    ev = Seeds(ev_root, ev_source)
    dev = Seeds(root)
    # the source drawn from a development root seed, or named by a development source seed
    for other in (dev.source(), Seeds(0, root).source(), dev.run(0)):
        assert not np.array_equal(state(ev.source()), state(other))
    assert not np.array_equal(state(ev.run(0)), state(dev.run(0)))


def test_development_refuses_the_reserved_range_and_evaluation_fills_it():
    for name in ("seed", "source_seed", "order_seed", "target_id_seed"):
        with pytest.raises(InputError, match=f"{name} 1000000000 lies in the range reserved"):
            ProtocolConfig("gridworld", **{name: 10**9})
    cfg = ProtocolConfig("gridworld", evaluation=2)
    assert (cfg.seed, cfg.source_seed) == seeding.evaluation(2)
    assert ProtocolConfig.from_dict(cfg.to_dict()) == cfg  # a saved evaluation reruns as is
    assert "evaluation protocol 2" in cfg.seeds_line()
    assert "development seeds (root seed 0" in ProtocolConfig("gridworld").seeds_line()
    with pytest.raises(InputError, match="sets the root seed"):
        ProtocolConfig("gridworld", evaluation=2, seed=5)
    with pytest.raises(InputError, match="not an evaluation source seed"):
        ProtocolConfig("gridworld", evaluation=2, source_seed=5)
    other = ProtocolConfig("gridworld", evaluation=2, source_seed=seeding.evaluation(9)[1])
    assert other.source_seed == 10**9 + 19


def test_sensitivity_sources_follow_the_protocol():
    dev = [v.config.source_seed for v in variants(ProtocolConfig("taxi"))
           if v.group == "source_seed"]
    ev = [v.config.source_seed for v in variants(ProtocolConfig("taxi", evaluation=0))
          if v.group == "source_seed"]
    assert dev == [1001, 1002, 1003, 1004, 1005]
    assert ev == [seeding.evaluation(k)[1] for k in range(1, 6)]


def test_reports_name_the_chosen_parameters_and_their_seeds():
    lines = ProtocolConfig("taxi", conditions=("none", "localisation-short")).chosen_lines()
    assert len(lines) == 2 and lines[0].startswith("`localisation_c0` = 1000.0")
    assert "development root seed 0" in lines[1] and "localisation-short" in lines[1]
    assert ProtocolConfig("taxi").chosen_lines() == []


def test_compare_under_the_evaluation_protocol_end_to_end(tmp_path):
    import json

    from fconcepts.cli import main

    out = tmp_path / "ev"
    assert main(["compare", "gridworld", "--evaluation", "1", "--runs", "2", "--episodes", "3",
                 "--source-episodes", "30", "--conditions", "none,localisation-short",
                 "--out", str(out), "--no-figures"]) == 0
    saved = json.loads((out / "gridworld" / "config.json").read_text())["protocol"]
    assert (saved["evaluation"], saved["seed"], saved["source_seed"]) == (1, 10**9 + 2,
                                                                          10**9 + 3)
    md = (out / "gridworld" / "compare.md").read_text()
    assert "evaluation protocol 1 (root seed 1000000002, source seed 1000000003" in md
    assert "`short_advice` = 5 (used by localisation-short): chosen on development" in md
