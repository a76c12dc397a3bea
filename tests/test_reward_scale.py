"""The reward-scale warning: its two limits by hand on one-state worlds, a reward of 0.001 a
step, rewards a thousand times the paper's, and the paper's worlds (no warning)."""

import numpy as np
import pytest

from fconcepts.cases import reward_scale_warning
from fconcepts.learning import LearnerConfig
from fconcepts.reward_scale import GREEDY_SPREAD, NEAR_UNIFORM_SPREAD
from fconcepts.worlds import make_world
from fconcepts.worlds.base import FiniteWorld


def one_state(gap: float) -> FiniteWorld:
    """One decision state, two actions ending the episode with rewards 0 and ``gap``:
    Q* = (0, gap), so the spread D is ``gap`` exactly."""
    return FiniteWorld.from_deterministic(np.array([[0, 0]]), np.array([[0.0, gap]]),
                                          np.array([[True, True]]), np.array([1.0]))


def chain(step: float, goal: float, n: int = 5) -> FiniteWorld:
    """A corridor: left or right, ``step`` a move, ``goal`` on entering the last cell."""
    s = np.arange(n)
    nxt = np.stack([np.maximum(s - 1, 0), np.minimum(s + 1, n - 1)], axis=1)
    rew = np.full((n, 2), step)
    term = np.zeros((n, 2), bool)
    rew[n - 2, 1], term[n - 2, 1] = goal, True
    nxt[n - 1], rew[n - 1], term[n - 1] = n - 1, 0.0, True
    start = np.eye(n)[0]
    return FiniteWorld.from_deterministic(nxt, rew, term, start, name="chain")


def test_limits_by_hand():
    """The paper's learner: tau_end = 1, tau_0 = 2; the limits are D < 1 and D > 40."""
    paper = LearnerConfig()
    assert NEAR_UNIFORM_SPREAD * paper.tau_min == 1.0
    assert GREEDY_SPREAD * float(paper.temperature(0)) == 40.0
    assert "near uniform" in reward_scale_warning(one_state(0.99), paper)
    assert reward_scale_warning(one_state(1.01), paper) is None
    assert reward_scale_warning(one_state(39.9), paper) is None
    assert "greedy from the first episode" in reward_scale_warning(one_state(40.1), paper)
    # the limits move with the temperatures: tau_min 0.01 makes 0.99 meaningful
    assert reward_scale_warning(one_state(0.99), LearnerConfig(tau_min=0.01)) is None
    # a constant temperature (tau_decay 0) ends at tau_scale + tau_min
    assert "near uniform" in reward_scale_warning(one_state(1.5), LearnerConfig(tau_decay=0))


def test_a_reward_of_a_thousandth_a_step_warns_with_numbers():
    msg = reward_scale_warning(chain(0.001, 0.001))
    assert msg.startswith("reward scale: the softmax stays near uniform in chain: max |r| = "
                          "0.001 (so |Q| <= 0.01 at gamma 0.9)")
    assert "against the lowest temperature 1 (first episode 2)" in msg
    assert "Case.learner" in msg
    assert "near uniform" in reward_scale_warning(chain(0.0, 0.0))  # no reward at all


def test_rewards_a_thousand_times_the_papers_warn_greedy():
    msg = reward_scale_warning(chain(-1000.0, 100_000.0))
    assert msg.startswith("reward scale: the softmax is greedy from the first episode in chain")
    assert "Scale the rewards down" in msg


@pytest.mark.parametrize(("name", "options"), [("gridworld", {}), ("taxi", {}),
                                               ("taxi", {"rewards": "gymnasium"}),
                                               ("gridworld", {"noise": 0.1})])
def test_the_papers_worlds_do_not_warn(name, options):
    assert reward_scale_warning(make_world(name, **options), LearnerConfig()) is None
    assert reward_scale_warning(make_world(name, **options)) is None  # None: the paper's


def test_gamma_one_uses_the_step_cap_as_horizon():
    learner = LearnerConfig(gamma=1.0, max_steps=100)
    assert "near uniform" in reward_scale_warning(chain(0.001, 0.001), learner)
    assert reward_scale_warning(chain(-1.0, 100.0), learner) is None
