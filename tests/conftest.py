"""Fixtures shared by the test modules."""

import pytest

from fconcepts.experiments import ProtocolConfig, case_context, make_case, seeds, train_source


@pytest.fixture(scope="session")
def grid():
    """The grid world's protocol (3 runs of 20 episodes, a source of 300 episodes), its case
    context and its run seeds, built once for the session (the runs copy the context before
    changing its parameters). Modules with a ``grid`` of their own use theirs."""
    cfg = ProtocolConfig(case="gridworld", runs=3, episodes=20, source_episodes=300)
    world, perceptions = make_case(cfg)
    source = train_source(cfg, world, perceptions)
    return cfg, case_context(cfg, world, perceptions, source), seeds(cfg)[1]
