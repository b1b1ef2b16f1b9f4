"""ALOHA bimanual tasks of the `gym-aloha` package (Apache-2.0), driven through the Gymnasium backend.

`gym-aloha` pins `mujoco<3.9` and `dm-control`, which clash with our MuJoCo, so it lives in its own
virtual environment (docs/backends.md, "ALOHA"); this module is imported only there.

`gym_aloha/AlohaTransferCube-v0` and `gym_aloha/AlohaInsertion-v0` work unchanged with
`--backend gymnasium` (they set `info["is_success"]`), but their dm_control task renders three
640x480 cameras on every step (seconds per step on a CPU-only host). The factories here build
gym-aloha's own env (its model files, physics, seeding and reward) and replace only the task's
observation function, so that it renders just the cameras asked for (default: none, state only):

    lbmstats-sim run --backend gymnasium --env lbmstats_sim.backends.aloha:transfer_cube \\
        --milestone-keys touched,lifted,transfer_attempted -p lbmstats_sim.backends.aloha:hold ...

Observation: {"agent_pos": (14,) joint positions (grippers normalised), "env_state": object poses,
"pixels": {camera: uint8 (H, W, 3)} when cameras are given}. Action: gym-aloha's (14,) joint targets.
info: "is_success" (reward == 4, as gym-aloha) and the reward stages as milestone keys:
transfer_cube touched (1), lifted (2), transfer_attempted (3); insertion touched_both (1),
grasped_both (2), peg_touches_socket (3). Episodes are capped at 400 steps (8 s at 50 Hz) by a TimeLimit.
"""
from __future__ import annotations

import collections

import gymnasium as gym
import numpy as np

STAGES = {"transfer_cube": ("touched", "lifted", "transfer_attempted"),
          "insertion": ("touched_both", "grasped_both", "peg_touches_socket")}
MAX_STEPS = 400


class AlohaState(gym.Env):
    """gym-aloha's env with an observation that renders only `cameras` (at `size` = (H, W))."""

    metadata = {"render_modes": [], "render_fps": 50}

    def __init__(self, task: str = "transfer_cube", cameras: tuple[str, ...] = (), size: tuple[int, int] = (48, 64)):
        from gym_aloha.env import AlohaEnv

        if task not in STAGES:
            raise ValueError(f"unknown ALOHA task {task!r}; known: {', '.join(STAGES)}")
        self.task_name, self.cameras, self.size = task, tuple(cameras), tuple(size)
        self.inner = AlohaEnv(task=task, obs_type="pixels_agent_pos")
        dm_task = self.inner._env.task
        h, w = self.size

        def observe(physics, _task=dm_task):
            obs = collections.OrderedDict()
            obs["qpos"] = _task.get_qpos(physics)
            obs["qvel"] = _task.get_qvel(physics)
            obs["env_state"] = _task.get_env_state(physics)
            obs["images"] = {c: physics.render(height=h, width=w, camera_id=c) for c in self.cameras}
            obs["images"].setdefault("top", np.zeros((1, 1, 3), np.uint8))  # gym-aloha's reset reads it
            return obs

        dm_task.get_observation = observe  # the only change: which cameras are rendered
        self.action_space = self.inner.action_space
        spaces = {"agent_pos": gym.spaces.Box(-1000.0, 1000.0, (14,), np.float64),
                  "env_state": gym.spaces.Box(-np.inf, np.inf, (7 if task == "transfer_cube" else 14,), np.float64)}
        if self.cameras:
            spaces["pixels"] = gym.spaces.Dict({c: gym.spaces.Box(0, 255, (h, w, 3), np.uint8) for c in self.cameras})
        self.observation_space = gym.spaces.Dict(spaces)
        self.dt = 0.02

    def _obs(self, raw) -> dict:
        obs = {"agent_pos": np.asarray(raw["qpos"], np.float64), "env_state": np.asarray(raw["env_state"], np.float64)}
        if self.cameras:
            obs["pixels"] = {c: raw["images"][c].copy() for c in self.cameras}
        return obs

    def reset(self, *, seed=None, options=None):
        """Reset gym-aloha's task on `seed` (object poses are a function of the seed).

        Parameters
        ----------
        seed : int or None
            The trial seed.
        options : dict or None
            Ignored (Gymnasium API).

        Returns
        -------
        obs : dict
            The state observation (``agent_pos``, ``env_state``, and ``pixels`` when cameras are rendered).
        info : dict
            ``is_success``, one bool per reward stage, and ``reward_stage``.
        """
        super().reset(seed=seed)
        self.inner.reset(seed=seed)  # gym-aloha's reset: seeds the task, samples object poses from the seed
        return self._obs(self.inner._env.task.get_observation(self.inner._env.physics)), self._info(0.0)

    def _info(self, reward: float) -> dict:
        info = {"is_success": bool(reward == 4)}
        for k, name in enumerate(STAGES[self.task_name]):
            info[name] = bool(reward >= k + 1)
        info["reward_stage"] = float(reward)
        return info

    def step(self, action):
        """One control step of gym-aloha's env.

        Parameters
        ----------
        action : array_like
            The 14 joint targets of both arms.

        Returns
        -------
        obs : dict
            The state observation.
        reward : float
            gym-aloha's staged reward (4 = task done).
        terminated : bool
            True on success (reward 4).
        truncated : bool
            Always False (the TimeLimit wrapper truncates).
        info : dict
            ``is_success``, one bool per reward stage (the milestones), and ``reward_stage``.
        """
        ts = self.inner._env.step(np.asarray(action, np.float32))
        reward = float(ts.reward or 0.0)
        success = reward == 4
        return self._obs(ts.observation), reward, success, False, self._info(reward)

    def close(self):
        self.inner.close()


def transfer_cube(**kwargs) -> gym.Env:
    """ALOHA transfer-cube (right arm picks the cube, hands it to the left), state observation.

    Parameters
    ----------
    **kwargs
        Keyword arguments of `AlohaState`.

    Returns
    -------
    gymnasium.Env
        The env, limited to MAX_STEPS steps.
    """
    return gym.wrappers.TimeLimit(AlohaState("transfer_cube", **kwargs), MAX_STEPS)


def insertion(**kwargs) -> gym.Env:
    """ALOHA insertion (peg into socket, both arms), state observation.

    Parameters
    ----------
    **kwargs
        Keyword arguments of `AlohaState`.

    Returns
    -------
    gymnasium.Env
        The env, limited to MAX_STEPS steps.
    """
    return gym.wrappers.TimeLimit(AlohaState("insertion", **kwargs), MAX_STEPS)


class Hold:
    """Baseline: hold the start pose (the first observed joint positions)."""

    def reset(self, instruction: str, seed: int) -> None:
        """Start an episode: forget the held pose.

        Parameters
        ----------
        instruction : str
            The episode's language instruction (names the task).
        seed : int
            The trial seed; the policy's own randomness in this episode is a function of it alone.
        """
        self.q0 = None

    def act(self, obs) -> np.ndarray:
        """Hold the first observed joint positions (clipped to [-1, 1]) for the whole episode.

        Parameters
        ----------
        obs : dict
            The current observation.

        Returns
        -------
        numpy.ndarray
            The 14 joint targets.
        """
        if self.q0 is None:
            self.q0 = np.clip(np.asarray(obs["agent_pos"], np.float32), -1, 1)
        return self.q0


class Wiggle(Hold):
    """Baseline: the start pose plus seeded Gaussian noise (std 0.1) on every joint target."""

    def reset(self, instruction: str, seed: int) -> None:
        """Start an episode: forget the held pose and seed the noise stream with `seed`.

        Parameters
        ----------
        instruction : str
            The episode's language instruction (names the task).
        seed : int
            The trial seed; the policy's own randomness in this episode is a function of it alone.
        """
        super().reset(instruction, seed)
        self.rng = np.random.default_rng([int(seed), 3])

    def act(self, obs) -> np.ndarray:
        """The held pose plus seeded Gaussian noise (sd 0.1), clipped to [-1, 1].

        Parameters
        ----------
        obs : dict
            The current observation.

        Returns
        -------
        numpy.ndarray
            The 14 joint targets, float32.
        """
        q = super().act(obs)
        return np.clip(q + self.rng.normal(0, 0.1, q.shape), -1, 1).astype(np.float32)


def hold() -> Hold:
    """Policy factory: a `Hold` baseline."""
    return Hold()


def wiggle() -> Wiggle:
    """Policy factory: a `Wiggle` (a seeded random baseline)."""
    return Wiggle()
