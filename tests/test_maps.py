"""The shipped grid maps: loadable, and no aliasing for the target's 5x5 sensor."""

from importlib import resources

import pytest

from fconcepts.perception import decision_states
from fconcepts.worlds.gridworld import gridworld_case

MAPS = sorted(p.name for p in resources.files("fconcepts.worlds").joinpath("maps").iterdir()
              if p.name.endswith(".txt"))


def test_three_maps_are_shipped():
    assert {"default.txt", "scattered.txt", "large.txt"} <= set(MAPS)


@pytest.mark.parametrize("name", MAPS)
def test_map_gives_the_target_no_aliasing(name):
    path = resources.files("fconcepts.worlds").joinpath("maps", name)
    world, perceptions = gridworld_case(str(path))
    report = perceptions["target"].aliasing(decision_states(world))
    assert not report.has_aliasing, str(report)
    assert perceptions["target"].n_ids == world.n_states  # not even the goal states alias
