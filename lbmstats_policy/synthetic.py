"""Synthetic reaching demonstrations (for tests and benchmarks without the simulator).

Task "reach_<k>": the left gripper moves in straight 2 cm steps from a random start to
goal k of the scene (the objects vector holds both goals, so only the instruction says
which one to reach).  The right arm holds still.  Layout matches the sim contract
(proprio 29-D, action 20-D, objects = one slot per goal: xyz + rot6d + present, as in
`lbmstats.action_observation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

IDENTITY6 = np.array([1, 0, 0, 0, 1, 0], dtype=np.float32)
INSTRUCTIONS = {"reach_0": "move the left gripper to the red goal", "reach_1": "move the left gripper to the blue goal"}


@dataclass
class SynthEpisode:
    """Same fields as the contract's `lbmstats_sim.demos.Episode`."""

    task: str
    instruction: str
    seed: int
    obs: dict[str, np.ndarray] = field(default_factory=dict)
    actions: np.ndarray = field(default_factory=lambda: np.zeros((0, 20), np.float32))
    success: bool = True


def proprio_of(left: np.ndarray, right: np.ndarray, grips: tuple[float, float] = (0.04, 0.04)) -> np.ndarray:
    """29-D proprio for identity-oriented grippers at `left`, `right`.

    Parameters
    ----------
    left, right : numpy.ndarray
        (3,) TCP positions, m.
    grips : tuple of (float, float)
        Gripper widths, m.

    Returns
    -------
    numpy.ndarray
        (29,) float32.
    """
    return np.concatenate([left, IDENTITY6, right, IDENTITY6, right - left, IDENTITY6, grips]).astype(np.float32)


def reach_episode(task: str, seed: int, steps: int = 30, speed: float = 0.02, idle: int = 0) -> SynthEpisode:
    """One synthetic demonstration of ``reach_<i>``: the left TCP moves to goal i at constant speed.

    Parameters
    ----------
    task : str
        ``reach_0`` or ``reach_1``.
    seed : int
        Draws the goals and the start position.
    steps : int
        Episode length.
    speed : float
        Step length, m per step.
    idle : int
        Leading steps without motion (exercise the low-motion filter).

    Returns
    -------
    SynthEpisode
        A successful episode (proprio, objects = both goals, actions).
    """
    rng = np.random.default_rng(seed)
    goals = rng.uniform([0.3, -0.3, 0.1], [0.6, 0.3, 0.3], size=(2, 3))
    goal = goals[int(task.rsplit("_", 1)[1])]
    pos = rng.uniform([0.3, -0.3, 0.1], [0.6, 0.3, 0.3])
    right = np.array([0.4, -0.4, 0.2])
    objects = np.concatenate([goals[0], IDENTITY6, [1.0], goals[1], IDENTITY6, [1.0]]).astype(np.float32)
    props, acts = [], []
    for t in range(steps):
        props.append(proprio_of(pos, right))
        if t >= idle:
            d = goal - pos
            n = np.linalg.norm(d)
            pos = goal.copy() if n <= speed else pos + d / n * speed
        acts.append(np.concatenate([pos, IDENTITY6, right, IDENTITY6, [0.04, 0.04]]).astype(np.float32))
    return SynthEpisode(
        task=task,
        instruction=INSTRUCTIONS[task],
        seed=seed,
        obs={"proprio": np.stack(props), "objects": np.tile(objects, (steps, 1))},
        actions=np.stack(acts),
        success=True,
    )


def reach_dataset(tasks: tuple[str, ...] = ("reach_0",), n: int = 20, seed: int = 0, **kw) -> list[SynthEpisode]:
    """`n` episodes per task with seeds seed*1000 + i.

    Parameters
    ----------
    tasks : tuple of str
        The reach tasks.
    n : int
        Episodes per task.
    seed : int
        Base seed.
    **kw
        Keyword arguments of `reach_episode`.

    Returns
    -------
    list of SynthEpisode
        Task-major order.
    """
    return [reach_episode(t, seed * 1000 + i, **kw) for t in tasks for i in range(n)]
