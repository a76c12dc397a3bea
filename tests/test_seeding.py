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
