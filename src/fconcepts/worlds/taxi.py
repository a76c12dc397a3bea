"""The taxi problem (paper 7.2, after Dietterich's MAXQ paper) and its two perceptions.

Layout, state encoding and action order are exactly those of Gymnasium's ``Taxi-v4``
(Gymnasium 1.4.0): a 5x5 grid with walls, four stands R (0, 0), G (0, 4), Y (4, 0),
B (4, 3) (the paper's Fig. 7 calls them A, B, C, D), and 500 states
``s = ((row * 5 + col) * 5 + passenger) * 4 + destination`` with passenger 0..3 waiting at a
stand or 4 riding in the taxi. Actions: 0 south, 1 north, 2 east, 3 west, 4 pickup, 5 dropoff.

Reward presets:

``paper`` (default)
    -5 for bumping into a wall or the border (the taxi stays), +100 for a successful pickup,
    +100 for a successful dropoff (at the destination), which ends the episode, -10 for a
    pickup or a dropoff at a wrong place (nothing changes; a dropoff anywhere but the
    destination is wrong, SPEC 8), -1 otherwise.
``gymnasium``
    Gymnasium's rules and rewards exactly: -1 per step (bumps included), +20 for the delivery
    (terminal), -10 for an illegal pickup or dropoff, and a dropoff at another stand lets the
    passenger out there (-1).

The start distribution is Gymnasium's: uniform over the 300 states with the passenger waiting
at a stand other than the destination. The 100 states with the passenger at its destination are
entered only by the terminal delivery; they keep the same rules as every state (as in
Gymnasium's ``P``) but are never decision states, which are the other 400.

Success (``FiniteWorld.success_rule``, :data:`DELIVERY_RULE`): the passenger delivered, the
dropoff at the destination that ends the episode. Under both presets it is the only terminal
outcome (Gymnasium's ``Taxi-v4`` terminates on that dropoff alone, with its +20), so every
ending is a success; a terminal outcome succeeds when it enters a state with the passenger at
its destination.
"""

from __future__ import annotations

import numpy as np

from fconcepts.errors import InputError, require
from fconcepts.perception import Perception
from fconcepts.worlds.base import FiniteWorld
from fconcepts.worlds.gym_env import CaseEnv

__all__ = [
    "ACTION_NAMES", "CASE", "DELIVERY_RULE", "DROPOFF", "EAST", "IN_TAXI", "MAP", "N_STATES",
    "NORTH", "PICKUP", "REWARD_PRESETS", "SOUTH", "STANDS", "STAND_NAMES", "TaxiEnv", "WEST",
    "blocked", "decode", "default_state", "encode", "source_perception", "start_distribution",
    "target_perception", "target_reading", "taxi_case", "taxi_tables", "taxi_text", "taxi_world",
]

MAP = (
    "+---------+",
    "|R: | : :G|",
    "| : | : : |",
    "| : : : : |",
    "| | : | : |",
    "|Y| : |B: |",
    "+---------+",
)
STANDS = ((0, 0), (0, 4), (4, 0), (4, 3))  # (row, col) of R, G, Y, B
STAND_NAMES = ("R", "G", "Y", "B")
IN_TAXI = 4
N_ROWS = N_COLS = 5
N_STATES = N_ROWS * N_COLS * 5 * 4
SOUTH, NORTH, EAST, WEST, PICKUP, DROPOFF = range(6)
ACTION_NAMES = ("south", "north", "east", "west", "pickup", "dropoff")
_MOVE = ((1, 0), (-1, 0), (0, 1), (0, -1))  # (drow, dcol) of actions 0..3
REWARD_PRESETS = ("paper", "gymnasium")
_REWARDS = {  # name: (bump, step, pickup, delivery, illegal)
    "paper": (-5.0, -1.0, 100.0, 100.0, -10.0),
    "gymnasium": (-1.0, -1.0, -1.0, 20.0, -10.0),
}
#: The taxi's success predicate, as the reports print it.
DELIVERY_RULE = "the passenger delivered (dropped off at the destination)"
#: Layout of :func:`target_reading`: (start, stop) of each field in the 34-entry vector.
TARGET_FIELDS = {"view": (0, 25), "blocked": (25, 29), "riding": (29, 30),
                 "to_passenger": (30, 32), "to_destination": (32, 34)}


def encode(row: int, col: int, passenger: int, destination: int) -> int:
    """World state of the taxi at ``(row, col)``, as Gymnasium's ``TaxiEnv.encode``."""
    if not (0 <= row < N_ROWS and 0 <= col < N_COLS and 0 <= passenger <= IN_TAXI
            and 0 <= destination < 4):
        raise InputError(f"taxi state (row, col, passenger, destination) = "
                         f"({row}, {col}, {passenger}, {destination}) out of range "
                         "[0, 5) x [0, 5) x [0, 4] x [0, 4)")
    return ((row * N_COLS + col) * 5 + passenger) * 4 + destination


def decode(s: int) -> tuple[int, int, int, int]:
    """``(row, col, passenger, destination)`` of world state ``s``."""
    if not 0 <= s < N_STATES:
        raise InputError(f"taxi state {s} out of range [0, {N_STATES})")
    s, dest = divmod(int(s), 4)
    s, passenger = divmod(s, 5)
    row, col = divmod(s, N_COLS)
    return row, col, passenger, dest


def blocked(row: int, col: int) -> tuple[bool, bool, bool, bool]:
    """Whether moving south, north, east, west (actions 0..3) from a cell hits a wall."""
    line = MAP[1 + row]
    return (row == N_ROWS - 1, row == 0, line[2 * col + 2] != ":", line[2 * col] != ":")


def taxi_tables(rewards: str = "paper") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic tables of the taxi world under a reward preset.

    Parameters
    ----------
    rewards : {"paper", "gymnasium"}
        The reward preset, see the module docstring.

    Returns
    -------
    next_state : ndarray of shape (500, 6), int64
    reward : ndarray of shape (500, 6), float64
    terminal : ndarray of shape (500, 6), bool
    """
    require(rewards in _REWARDS, f"rewards must be one of {REWARD_PRESETS}, got {rewards!r}")
    bump, step, pickup_r, deliver_r, illegal = _REWARDS[rewards]
    gym_rules = rewards == "gymnasium"
    ns = np.zeros((N_STATES, 6), dtype=np.int64)
    rw = np.full((N_STATES, 6), step, dtype=np.float64)
    te = np.zeros((N_STATES, 6), dtype=bool)
    for s in range(N_STATES):
        row, col, pas, dest = decode(s)
        walls = blocked(row, col)
        for a, (dr, dc) in enumerate(_MOVE):
            if walls[a]:
                ns[s, a], rw[s, a] = s, bump
            else:
                ns[s, a] = encode(row + dr, col + dc, pas, dest)
        here = (row, col)
        # pickup: the taxi must stand where the passenger waits
        if pas < IN_TAXI and here == STANDS[pas]:
            ns[s, PICKUP], rw[s, PICKUP] = encode(row, col, IN_TAXI, dest), pickup_r
        else:
            ns[s, PICKUP], rw[s, PICKUP] = s, illegal
        # dropoff: delivery at the destination; Gymnasium also lets the passenger out at
        # another stand, the paper's rules count that as a wrong place
        if pas == IN_TAXI and here == STANDS[dest]:
            ns[s, DROPOFF], rw[s, DROPOFF] = encode(row, col, dest, dest), deliver_r
            te[s, DROPOFF] = True
        elif gym_rules and pas == IN_TAXI and here in STANDS:
            ns[s, DROPOFF] = encode(row, col, STANDS.index(here), dest)
        else:
            ns[s, DROPOFF], rw[s, DROPOFF] = s, illegal
    return ns, rw, te


def start_distribution() -> np.ndarray:
    """Gymnasium's reset distribution, shape (500,): uniform over waiting, undelivered states."""
    start = np.zeros(N_STATES)
    for s in range(N_STATES):
        _, _, pas, dest = decode(s)
        start[s] = float(pas < IN_TAXI and pas != dest)
    return start / start.sum()


def taxi_world(noise: float = 0.1, rewards: str = "paper") -> FiniteWorld:
    """The taxi world as a :class:`FiniteWorld`.

    Parameters
    ----------
    noise : float
        Action noise in [0, 1): with this probability the executed action is one of the five
        other actions chosen uniformly (SPEC 1); the paper's 0.1 by default.
    rewards : {"paper", "gymnasium"}
        The reward preset.
    sensor : {"agent-centred", "paper"}
        The target's sensor (:data:`TARGET_SENSORS`); "paper" aliases.

    Returns
    -------
    FiniteWorld
        500 states, 6 actions, Gymnasium's start distribution; success (:data:`DELIVERY_RULE`)
        is a terminal outcome into a state with the passenger at its destination.
    """
    ns, rw, te = taxi_tables(rewards)
    world = FiniteWorld.from_deterministic(ns, rw, te, start_distribution(), noise=noise,
                                           name=f"taxi[{rewards}]")
    delivered = [s for s in range(N_STATES) if decode(s)[2] == decode(s)[3]]
    return world.with_goal(delivered, DELIVERY_RULE)


def source_perception() -> Perception:
    """The source agent's perception: ``(row, col, passenger, destination)`` (paper 7.2)."""
    readings = np.array([decode(s) for s in range(N_STATES)], dtype=np.int64)
    return Perception.from_readings(readings, name="source")


def target_reading(s: int) -> np.ndarray:
    """The target agent's agent-centred sensor reading of world state ``s``.

    Returns
    -------
    ndarray of shape (34,), int64
        Fields (see ``TARGET_FIELDS``): ``[0:25]`` the 5x5 north-up matrix centred on the taxi,
        row-major, 1 where the cell lies outside the grid; ``[25:29]`` whether moving south,
        north, east, west is blocked by a wall or the border; ``[29]`` 1 if the passenger rides;
        ``[30:32]`` ``(drow, dcol)`` from the taxi to the passenger, ``(0, 0)`` while riding
        (the passenger is where the taxi is); ``[32:34]`` ``(drow, dcol)`` to the destination.
    """
    row, col, pas, dest = decode(s)
    rr, cc = np.mgrid[row - 2:row + 3, col - 2:col + 3]
    view = ((rr < 0) | (rr >= N_ROWS) | (cc < 0) | (cc >= N_COLS)).astype(np.int64).ravel()
    riding = pas == IN_TAXI
    prow, pcol = (row, col) if riding else STANDS[pas]
    drow, dcol = STANDS[dest]
    tail = [*map(int, blocked(row, col)), int(riding), prow - row, pcol - col,
            drow - row, dcol - col]
    return np.concatenate([view, np.array(tail, dtype=np.int64)])


def paper_reading(s: int) -> np.ndarray:
    """The paper's literal taxi sensor ("an agent-centered 5x5 binary matrix") with the
    passenger status only: no offsets to the passenger or the destination, so it aliases.

    Returns
    -------
    ndarray of shape (30,), int64
        ``[0:25]`` the 5x5 matrix of :func:`target_reading`, ``[25:29]`` whether moving south,
        north, east, west is blocked (the taxi's obstacles are its walls, which a matrix of
        cells cannot show), ``[29]`` 1 if the passenger rides.
    """
    return target_reading(s)[:30]


#: The target's sensors (case option ``sensor``): the agent-centred sensor with the offsets
#: (no aliasing; SPEC 8) and the paper's literal one, which aliases (issue 14).
TARGET_SENSORS = {"agent-centred": target_reading, "paper": paper_reading}


def target_perception(sensor: str = "agent-centred") -> Perception:
    """The target agent's perception, see :func:`target_reading` (``sensor`` "paper":
    :func:`paper_reading`, which aliases)."""
    require(sensor in TARGET_SENSORS, f"unknown taxi sensor {sensor!r}; choose one of "
                                      f"{', '.join(TARGET_SENSORS)}")
    read = TARGET_SENSORS[sensor]
    readings = np.stack([read(s) for s in range(N_STATES)])
    return Perception.from_readings(readings, name="target")


def taxi_case(noise: float = 0.1, rewards: str = "paper", sensor: str = "agent-centred"
              ) -> tuple[FiniteWorld, dict[str, Perception]]:
    """The taxi case study: the world and the source and target perceptions.

    Parameters
    ----------
    noise : float
        Action noise, see :func:`taxi_world`.
    rewards : {"paper", "gymnasium"}
        The reward preset.
    sensor : {"agent-centred", "paper"}
        The target's sensor (:data:`TARGET_SENSORS`); "paper" aliases.

    Returns
    -------
    world : FiniteWorld
    perceptions : dict of str to Perception
        ``{"source": ..., "target": ...}``.
    """
    world = taxi_world(noise=noise, rewards=rewards)
    return world, {"source": source_perception(), "target": target_perception(sensor)}


def taxi_text(s: int | None = None) -> str:
    """The layout as text (Gymnasium's map); with ``s``, the taxi's cell shows ``T`` (empty)
    or ``@`` (passenger riding), a waiting passenger's stand letter is lower case, and the
    destination is named on a last line."""
    rows = [list(line) for line in MAP]
    if s is None:
        return "\n".join("".join(r) for r in rows)
    row, col, pas, dest = decode(s)
    if pas < IN_TAXI:
        prow, pcol = STANDS[pas]
        rows[1 + prow][2 * pcol + 1] = STAND_NAMES[pas].lower()
    rows[1 + row][2 * col + 1] = "@" if pas == IN_TAXI else "T"
    where = "in the taxi" if pas == IN_TAXI else f"at {STAND_NAMES[pas]}"
    lines = ["".join(r) for r in rows]
    lines.append(f"passenger {where}, destination {STAND_NAMES[dest]}")
    return "\n".join(lines)


def default_state() -> int:
    """The state a picture shows when none is chosen: the taxi in the centre, the passenger at
    R, the destination B."""
    return encode(2, 2, 0, 3)


# -- the case study (its one registration: fconcepts.cases.BUILTIN names it) -----------------

def _draw_world(state: int, ax, **_):
    from fconcepts.worlds.render import draw_taxi  # matplotlib only when drawing

    return draw_taxi(state, ax)


def _draw_view(state: int, ax, **_):
    from fconcepts.worlds.render import draw_taxi_view  # matplotlib only when drawing

    return draw_taxi_view(state, ax)


def _case():
    from fconcepts.cases import Case, CaseOption, Drawing

    return Case(
        name="taxi",
        description="paper 7.2: Dietterich's taxi on Gymnasium's Taxi-v4 layout, action "
                    "noise 0.1",
        title="the taxi",
        build=taxi_case,
        options={"noise": CaseOption("action noise in [0, 1)", kind="float"),
                 "rewards": CaseOption("reward preset", choices=REWARD_PRESETS),
                 "sensor": CaseOption("the target's sensor: 'agent-centred' (with the offsets "
                                      "to the passenger and the destination) or 'paper' (the "
                                      "5x5 matrix and the passenger status only: it aliases)",
                                      choices=tuple(TARGET_SENSORS))},
        thresholds=(0.02, 0.03, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.25, 0.35, 0.5, 0.7, 0.8,
                    0.9),
        source_episodes=20000,
        paper_concepts=(886, 743, 542, 346, 219, 162, 85, 45, 28, 13, 7, 4, 2, 1),
        paper_points=1296,
        action_names=ACTION_NAMES,
        paper_figure="Fig. 8", paper_table="Table 2",
        text=lambda state=None, **_: taxi_text(state),
        draw=Drawing(world=_draw_world, view=_draw_view,
                     default_state=lambda **_: default_state(), height=5.4),
        concept_figures=True,
        env_id="fconcepts/Taxi-v0",
        env_entry_point="fconcepts.worlds.taxi:TaxiEnv",
    )


CASE = _case()


class TaxiEnv(CaseEnv):
    """The paper's taxi problem (section 7.2), on Gymnasium's Taxi-v4 layout.

    ## Description
    A 5x5 grid with walls and four stands R (0, 0), G (0, 4), Y (4, 0), B (4, 3). The taxi
    drives to the passenger's stand, picks the passenger up, drives to the destination stand
    and drops the passenger off. Actions fail with probability ``noise`` (0.1): one of the five
    other actions, chosen uniformly, is executed instead.

    ## Action Space
    ``Discrete(6)``: 0 south, 1 north, 2 east, 3 west, 4 pickup, 5 dropoff (Gymnasium's order).

    ## Observation Space
    World state ``((row * 5 + col) * 5 + passenger) * 4 + destination``, exactly Gymnasium's
    encoding (passenger 0..3 at a stand, 4 in the taxi). ``perception="target"`` (default) is
    the agent-centred sensor: a 34-vector of the 5x5 matrix centred on the taxi (1 = outside
    the grid), the blocked bits of moving south/north/east/west, whether the passenger rides,
    and the row/column offsets to the passenger ((0, 0) while riding) and to the destination;
    ``perception="source"`` is ``(row, col, passenger, destination)``. With
    ``observation="id"`` (default) the agent's dense id, ``Discrete(n_ids)``; with
    ``observation="reading"`` the vector itself, ``Box(-4, 4, (34,), int64)``.

    ## Starting State
    Gymnasium's: uniform over the 300 states with the passenger at a stand that is not the
    destination.

    ## Rewards
    ``rewards="paper"`` (default): -5 for bumping into a wall or the border, +100 for a
    successful pickup, +100 for the delivery, -10 for a pickup or dropoff at a wrong place
    (any dropoff but at the destination; nothing changes), -1 otherwise.
    ``rewards="gymnasium"``: Gymnasium's rules and rewards exactly (-1 per step, +20 delivery,
    -10 illegal pickup/dropoff, a dropoff at another stand lets the passenger out there).

    ## Episode End
    Termination: the passenger is dropped off at the destination. Truncation: 1000 steps
    (registration).

    ## Arguments
    ``gym.make("fconcepts/Taxi-v0", perception="target", observation="id", noise=0.1,
    rewards="paper", render_mode=None)``; ``None`` takes the case's default (:data:`CASE`).

    ## References
    M. Nili Ahmadabadi, A. Mousavi et al., "Hierarchical functional concepts for knowledge
    transfer among reinforcement learning agents", Iranian Journal of Fuzzy Systems 12(5),
    2015, section 7.2 and Fig. 7. T. G. Dietterich, "Hierarchical reinforcement learning with
    the MAXQ value function decomposition", JAIR 13, 2000.

    ## Version History
    * v0: Initial version.
    """

    def __init__(self, render_mode: str | None = None, perception: str = "target",
                 observation: str = "id", noise: float | None = None,
                 rewards: str | None = None) -> None:
        super().__init__(CASE, render_mode, perception, observation, noise=noise,
                         rewards=rewards)
