"""The tests the mutation check runs against every mutant (docs/mutation.md): fast ones only,
since with numba's JIT disabled (run.sh sets NUMBA_DISABLE_JIT=1) the kernels run as Python.

The kernel against the pure-Python reference on the small worlds, every condition and option
(``tests/test_reference_identification.py``, the ``small-*`` contexts); the hand-computed
values of the identification (``tests/test_identification.py``) and of the transfer schedule
(``tests/test_learning.py``) that need no case study's source; the mutation-killing tests of
``tests/test_transfer_units.py``; the paper's lookup against the plain loop
(``tests/test_lookup.py``); the sparse filter's hand-worked and property tests
(``tests/test_sparse_filter.py``, issue 14) and of its smoothing (``tests/test_smoothing.py``).
The first failure ends the run (``-x``): a
killed mutant.
"""

import sys

import pytest

IDENTIFICATION = [
    "test_source_model_merges_and_normalises_the_log",
    "test_filter_update_matches_the_hand_computed_posterior",
    "test_filter_by_reward_class_equals_the_generic_loop_bit_for_bit",
    "test_filter_falls_back_to_the_prior_when_no_source_state_explains_the_reward",
    "test_posterior_sampling_draws_by_the_cumulative_posterior",
    "test_gate_confidence_is_the_largest_mass_on_one_greedy_action",
    "test_posterior_sampling_never_draws_a_state_without_mass",
    "test_signature_picks_the_concept_whose_rewards_match",
    "test_abstract_model_pools_the_concepts_outcomes",
    "test_a_source_state_reached_but_never_tried_keeps_the_filter_running",
]
LEARNING = [
    "test_transfer_kernel_matches_reference_bit_for_bit",
    "test_transfer_schedule_levels_h_minus_m_then_softmax",
    "test_flat_levels_use_level_one_only",
    "test_handover_rewrites_q_when_the_advice_ends",
    "test_advise_visits_shortens_the_advice",
    "test_transfer_policy_rejects_bad_options",
    "test_a_transfer_run_continues_over_learn_calls",
    "test_transfer_must_be_a_policy_or_its_run",
]

ARGS = [
    "-x", "-q", "-p", "no:cacheprovider", "-W", "ignore::RuntimeWarning",
    "-n", "0",  # in this process, in this order (the default run spreads files over cores)
    # the fast hand-computed tests first, the lookup's (only the learning kernel's lookup
    # lines and advice.py reach it) last: the order only changes how soon a mutant is killed
    *(f"tests/test_identification.py::{t}" for t in IDENTIFICATION),
    *(f"tests/test_learning.py::{t}" for t in LEARNING),
    "tests/test_sparse_filter.py", "tests/test_smoothing.py",
    "tests/test_reference_identification.py",
    "tests/test_transfer_units.py", "tests/test_lookup.py",
    "-k", "small or not (gridworld or taxi)",
]

if __name__ == "__main__":
    sys.exit(pytest.main(ARGS + sys.argv[1:]))
