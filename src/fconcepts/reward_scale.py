"""Whether a world's reward scale suits a learner's softmax temperatures.

The paper's temperatures (``tau_n = exp(-n) + 1``) were chosen for rewards of -1 to +100. A
world whose action values differ by thousandths, or by thousands, makes them meaningless: the
softmax stays near uniform, or is greedy from the first episode. :func:`reward_scale_warning`
(also :func:`fconcepts.cases.reward_scale_warning`) says so with numbers; ``fconcepts worlds
show`` prints it and the experiment commands log it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from fconcepts.learning import LearnerConfig
    from fconcepts.worlds.base import FiniteWorld

__all__ = ["GREEDY_SPREAD", "NEAR_UNIFORM_SPREAD", "reward_scale_warning"]

#: :func:`reward_scale_warning` warns of a near-uniform softmax when the largest spread of
#: optimal action values in any decision state is below this many lowest temperatures, and of a
#: greedy one when the median spread is above this many first-episode temperatures.
NEAR_UNIFORM_SPREAD, GREEDY_SPREAD = 1.0, 20.0


def reward_scale_warning(world: FiniteWorld, learner: LearnerConfig | None = None) -> str | None:
    """Say, with numbers, when ``world``'s reward scale makes ``learner``'s softmax
    temperatures meaningless; None when it does not.

    The measure is the spread ``D(s) = max_a Q*(s, a) - min_a Q*(s, a)`` of the optimal action
    values (value iteration at the learner's gamma; gamma = 1 uses the horizon of the step cap,
    ``1 - 1 / max_steps``) over the decision states. The softmax picks the best action of ``s``
    ``exp(D(s) / tau)`` times as often as the worst, so it warns when

    - ``max_s D(s) < NEAR_UNIFORM_SPREAD * tau_end`` (``tau_end`` the lowest temperature the
      schedule reaches): even then, in every state, the best action is at most e times as likely
      as the worst; the softmax stays near uniform and the values never steer the agent;
    - ``median_s D(s) > GREEDY_SPREAD * tau_0`` (``tau_0`` the first episode's temperature): in
      half of the states the worst action falls below ``exp(-20)`` (about 2e-9, untried in a
      protocol's 500 x 1000 steps) as soon as the values approach Q*, even at the first
      episode's temperature; the schedule no longer explores.

    The paper's grid world (``max D`` 26.8, median 8.1) and taxi (30.8, 15.7) lie between both
    limits at the paper's ``tau_0 = 2``, ``tau_end = 1``.

    Parameters
    ----------
    world : FiniteWorld
        The world.
    learner : LearnerConfig, optional
        The learning parameters (None: the paper's).

    Returns
    -------
    str or None
        One paragraph with the numbers and the fix, or None.
    """
    from fconcepts.perception import decision_states

    if learner is None:
        from fconcepts.learning import LearnerConfig

        learner = LearnerConfig()
    states = decision_states(world)
    if states.size == 0:
        return None
    gamma = learner.gamma if learner.gamma < 1 else 1.0 - 1.0 / learner.max_steps
    with np.errstate(all="ignore"):  # a spread estimate: a loose tolerance is enough
        q = world.value_iteration(gamma, tol=1e-6, max_iter=20_000)[states]
        spread = q.max(axis=1) - q.min(axis=1)
    if not np.all(np.isfinite(spread)):
        return (f"reward scale: {world.name}'s optimal action values overflow at gamma "
                f"{gamma:g}; rescale the rewards (the learner would stop with an error)")
    big, typical = float(spread.max()), float(np.median(spread))
    tau0 = float(learner.temperature(0))
    tau_end = learner.tau_min + (learner.tau_scale if learner.tau_decay == 0 else 0.0)
    r_max = float(np.abs(world.reward[world.prob > 0]).max(initial=0.0))
    scale = (f"{world.name}: max |r| = {r_max:.3g} (so |Q| <= {r_max / (1 - gamma):.3g} at "
             f"gamma {gamma:g}); the optimal action values of a decision state differ by at "
             f"most {big:.3g}, {typical:.3g} in the median state (value iteration)")
    if big < NEAR_UNIFORM_SPREAD * tau_end:
        return (f"reward scale: the softmax stays near uniform in {scale}, against the lowest "
                f"temperature {tau_end:g} (first episode {tau0:g}): the best action is never "
                f"more than {np.exp(big / tau_end):.3g} times as likely as the worst. Scale the "
                "rewards up, or give the case a learner with lower temperatures (Case.learner: "
                "tau_min, tau_scale).")
    if typical > GREEDY_SPREAD * tau0:
        return (f"reward scale: the softmax is greedy from the first episode in {scale}, "
                f"{typical / tau0:.3g} times the first episode's temperature {tau0:g}: the "
                f"worst action's probability falls to about exp(-{typical / tau0:.0f}) as the "
                "values approach Q*. Scale the rewards down, or give the case a learner with "
                "higher temperatures (Case.learner: tau_min, tau_scale).")
    return None
