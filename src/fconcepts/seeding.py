"""Every random stream of an experiment, named and derived in one place.

A protocol has one root seed (``--seed``) and, optionally, a separate source seed
(``--source-seed``). Every stream below is a pure function of those seeds and of the run index,
never of the order in which work is done, so results are the same in serial, in parallel and
after resuming. Run ``k`` of every condition draws from the same streams (paired runs).

=================  ==========================================================  ================
stream             derivation                                                  feeds
=================  ==========================================================  ================
``source``         ``SeedSequence(seed).spawn(2)[0]``, or with a source seed   the source's
                   ``SeedSequence(source_seed).spawn(1)[0]``                   learner
``source_check``   ``int(source.generate_state(1)[0])``                        the source's
                                                                               greedy check
``run(k)``         ``SeedSequence(seed).spawn(2)[1].spawn(runs)[k]``, i.e.     target run k's
                   ``SeedSequence(seed, spawn_key=(1, k))``                    learner (every
                                                                               condition)
``greedy(k)``      run k's sequence with ``0x67726479`` appended to its key    run k's final
                                                                               greedy roll-outs
``shuffled(k)``    run k's sequence with ``1`` appended to its key             the ``shuffled``
                                                                               control's
                                                                               permutation
``order``          the raw ``order_seed``, else the raw root seed              the BSAS order
                                                                               (``shuffle``)
``bootstrap``      the raw root seed                                           the reports'
                                                                               resampling
``target_ids``     ``SeedSequence(target_id_seed or seed,                      the target's id
                   spawn_key=(named_key("target-ids"),))``                     permutation
``named(k, n)``    run k's sequence with ``named_key(n)`` appended to its key  any new stream
=================  ==========================================================  ================

Development and evaluation seeds (SPEC 10): every seed a development run names (root, source,
BSAS order, target ids) lies in :data:`DEVELOPMENT`, ``0 .. 10**9 - 1``, which holds the
default seed 0 and every seed any choice of a parameter was made on. The evaluation protocol
(``--evaluation K``; :func:`evaluation`) takes its seeds from the reserved range above it, which
development never uses: evaluation ``K``'s root seed is ``10**9 + 2 K`` and its source seed
``10**9 + 2 K + 1``, so no evaluation source is ever the source (or a run) of any root seed.

Today's streams keep the derivations they had before this module existed, so no number moved
when it was introduced; a new stream takes :func:`named` (a spawn key made from its name), so
that it never collides with another. The learner's kernel turns a ``SeedSequence`` into its
xoshiro256** state with :func:`kernel_state`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

SeedLike = int | np.random.SeedSequence | None

_GREEDY_KEY = 0x67726479  # "grdy": the final greedy roll-outs of a run
_SHUFFLED_KEY = 1  # the shuffled control's permutation

#: Seeds of development: every value any choice was made on (SPEC 10).
DEVELOPMENT = range(0, 10**9)
#: The first seed of the range reserved for the evaluation protocol.
EVALUATION_BASE = 10**9
#: The evaluation indices ``K`` of ``--evaluation K``.
EVALUATION_INDICES = range(0, 10**8)


def evaluation(k: int) -> tuple[int, int]:
    """Evaluation ``k``'s root seed and source seed, from the reserved range (SPEC 10)."""
    if k not in EVALUATION_INDICES:
        from fconcepts.errors import InputError

        raise InputError(f"evaluation index must lie in 0..{EVALUATION_INDICES.stop - 1}, "
                         f"got {k!r}")
    return EVALUATION_BASE + 2 * int(k), EVALUATION_BASE + 2 * int(k) + 1


def is_evaluation_source(seed: int) -> bool:
    """Whether ``seed`` is the source seed of some evaluation index."""
    return seed >= EVALUATION_BASE and (seed - EVALUATION_BASE) % 2 == 1 and \
        (seed - EVALUATION_BASE) // 2 in EVALUATION_INDICES


def _extend(seq: np.random.SeedSequence, key: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, key))


def named_key(name: str) -> int:
    """A spawn-key word for a named stream: 32 bits of the SHA-256 of its name, with the top
    bit set so that it never equals a small key of the streams above."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little") | 1 << 31


@dataclass(frozen=True)
class Seeds:
    """The streams of one protocol: its root seed and optional source seed."""

    seed: int
    source_seed: int | None = None
    order_seed: int | None = None
    target_id_seed: int | None = None

    def source(self) -> np.random.SeedSequence:
        """The source's learner."""
        if self.source_seed is not None:
            return np.random.SeedSequence(self.source_seed).spawn(1)[0]
        return np.random.SeedSequence(self.seed).spawn(2)[0]

    def source_check(self) -> int:
        """The source's greedy check and the optimal policy's."""
        return int(self.source().generate_state(1)[0])

    def run(self, k: int) -> np.random.SeedSequence:
        """Target run ``k``'s learner (the same in every condition: paired runs)."""
        return np.random.SeedSequence(self.seed, spawn_key=(1, int(k)))

    def runs(self, n: int) -> list[np.random.SeedSequence]:
        """Runs ``0 .. n - 1``."""
        return [self.run(k) for k in range(n)]

    def order(self) -> int:
        """The shuffled BSAS order."""
        return self.seed if self.order_seed is None else self.order_seed

    def target_ids(self, n: int) -> np.ndarray:
        """The permutation that numbers the target's ids (SPEC 1): old id ``i`` -> ``perm[i]``."""
        root = self.seed if self.target_id_seed is None else self.target_id_seed
        seq = np.random.SeedSequence(root, spawn_key=(named_key("target-ids"),))
        return np.random.default_rng(seq).permutation(int(n)).astype(np.int64)

    def bootstrap(self) -> int:
        """The reports' bootstrap resampling."""
        return self.seed


def greedy(run: np.random.SeedSequence) -> np.random.SeedSequence:
    """Run ``run``'s final greedy roll-outs (apart from its learner's stream)."""
    return _extend(run, _GREEDY_KEY)


def shuffled(run: np.random.SeedSequence) -> np.random.Generator:
    """The generator of the shuffled control's permutation of run ``run``."""
    return np.random.default_rng(_extend(run, _SHUFFLED_KEY))


def named(run: np.random.SeedSequence, name: str) -> np.random.SeedSequence:
    """A new stream of run ``run``, keyed by ``name`` (see :func:`named_key`)."""
    return _extend(run, named_key(name))


def kernel_state(seed: SeedLike) -> np.ndarray:
    """A fresh xoshiro256** state (uint64[4]) for the kernels, from a seed or SeedSequence."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    state = ss.generate_state(4, dtype=np.uint64)
    if not state.any():  # the all-zero state is the one xoshiro cannot leave
        state[0] = 1
    return state
