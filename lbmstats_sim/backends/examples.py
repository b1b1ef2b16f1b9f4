"""Worked example for the Gymnasium backend on Gymnasium's own MuJoCo `InvertedPendulum-v5`
(needs `gymnasium[mujoco]`): a user-named success function and two policies, a PD controller
and the same controller with a seeded noisy actuator.

    lbmstats-sim run --backend gymnasium --env InvertedPendulum-v5 --max-steps 200 \\
        --success lbmstats_sim.backends.examples:pendulum_upright --success-at final \\
        -p lbmstats_sim.backends.examples:pd,lbmstats_sim.backends.examples:pd_noisy -n 50 -o pend.parquet

Success = the pole is still within 0.2 rad of upright at the last step (the env terminates when it
is not), which is what "balanced for the whole episode" means here.
"""
from __future__ import annotations

import numpy as np

UPRIGHT_RAD = 0.2


def pendulum_upright(env, obs, info) -> bool:
    """Success function `(env, obs, info) -> bool`: |pole angle| <= 0.2 rad (obs[1]).

    Parameters
    ----------
    env : Any
        The environment (unused).
    obs : array_like
        The InvertedPendulum observation (cart position, pole angle in rad, velocities).
    info : dict
        The step's info (unused).

    Returns
    -------
    bool
        Whether the pole is upright within 0.2 rad.
    """
    return bool(abs(float(np.asarray(obs).reshape(-1)[1])) <= UPRIGHT_RAD)


class PendulumPD:
    """u = kp * angle + kd * angular velocity + kx * cart position + kv * cart velocity, plus
    Gaussian actuator noise of std `noise` from a stream of the trial seed; clipped to [-3, 3]."""

    def __init__(self, noise: float = 0.0, gains: tuple[float, float, float, float] = (10.0, 1.0, 0.5, 1.0)):
        self.noise, self.gains = float(noise), gains

    def reset(self, instruction: str, seed: int) -> None:
        """Start an episode: the actuation noise stream is seeded by `seed`.

        Parameters
        ----------
        instruction : str
            The episode's language instruction (names the task).
        seed : int
            The trial seed; the policy's own randomness in this episode is a function of it alone.
        """
        self.rng = np.random.default_rng([int(seed), 7])

    def act(self, obs) -> np.ndarray:
        """PD control of pole angle and cart position, plus seeded Gaussian noise, clipped to [-3, 3].

        Parameters
        ----------
        obs : array_like
            The current observation.

        Returns
        -------
        numpy.ndarray
            The force command, float32 of shape (1,).
        """
        x, th, v, w = (float(t) for t in np.asarray(obs).reshape(-1)[:4])
        kp, kd, kx, kv = self.gains
        u = kp * th + kd * w + kx * x + kv * v
        if self.noise > 0:
            u += float(self.rng.normal(0.0, self.noise))
        return np.array([np.clip(u, -3.0, 3.0)], np.float32)


def pd() -> PendulumPD:
    """The noise-free PD controller."""
    return PendulumPD(0.0)


def pd_noisy() -> PendulumPD:
    """The PD controller with actuator noise std 1.0 N."""
    return PendulumPD(1.0)
