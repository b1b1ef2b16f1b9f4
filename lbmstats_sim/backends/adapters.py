"""Policies with a batched `select_action(batch)` API (LeRobot's) behind our reset/act protocol.

    from lbmstats_sim.backends.adapters import SelectActionAdapter

    def my_policy():                        # a module:callable factory for --policies
        from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
        return SelectActionAdapter(DiffusionPolicy.from_pretrained("/local/checkpoint/dir"))

The adapter turns one Gymnasium observation into a batch of one with LeRobot's key names
(`lerobot_batch`), calls `select_action`, and returns the first row as a numpy action. `reset`
calls the policy's `reset()` (it clears LeRobot's action queues) and seeds torch from the trial
seed when torch is present, so a policy that samples (diffusion) is reproducible per trial.
Nothing is downloaded here: where the weights come from is the factory's business.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np


def _image(a: np.ndarray) -> np.ndarray:
    """HWC uint8 -> CHW float32 in [0, 1] (LeRobot's image convention); other arrays unchanged."""
    a = np.asarray(a)
    if a.ndim == 3 and a.shape[-1] in (1, 3, 4) and a.dtype == np.uint8:
        return np.moveaxis(a.astype(np.float32) / 255.0, -1, 0)
    return a.astype(np.float32)


def lerobot_batch(obs: Any, instruction: str) -> dict[str, Any]:
    """LeRobot-style keys of one observation, each with a leading batch dimension of 1.

    agent_pos -> observation.state, environment_state / env_state -> observation.environment_state,
    pixels (array) -> observation.image, pixels {cam: array} -> observation.images.<cam>, a plain
    array observation -> observation.state, other keys -> observation.<key>; task -> [instruction].

    Parameters
    ----------
    obs : Any
        A Gymnasium observation (a dict or an array).
    instruction : str
        The episode's instruction.

    Returns
    -------
    dict
        The batch: float32 arrays of shape (1, ...), images via `_image`, and ``task`` = [instruction].
    """
    out: dict[str, Any] = {}
    if not isinstance(obs, Mapping):
        out["observation.state"] = np.asarray(obs, np.float32)[None]
    else:
        for k, v in obs.items():
            if k == "agent_pos":
                out["observation.state"] = np.asarray(v, np.float32)[None]
            elif k in ("environment_state", "env_state"):
                out["observation.environment_state"] = np.asarray(v, np.float32)[None]
            elif k == "pixels" and isinstance(v, Mapping):
                for cam, img in v.items():
                    out[f"observation.images.{cam}"] = _image(img)[None]
            elif k == "pixels":
                out["observation.image"] = _image(v)[None]
            elif isinstance(v, str):
                continue
            else:
                out[f"observation.{k}"] = np.asarray(v, np.float32)[None]
    out["task"] = [instruction]
    return out


class SelectActionAdapter:
    """reset(instruction, seed) / act(obs) around an object with `select_action(batch)` (and `reset()`).

    Parameters
    ----------
    policy
        The batched policy (e.g. a LeRobot `PreTrainedPolicy` in eval mode).
    to_batch
        obs, instruction -> batch dict (default `lerobot_batch`).
    device
        With torch installed, arrays become tensors on this device ("cpu" default); None keeps numpy.
    """

    def __init__(self, policy: Any, to_batch: Callable[[Any, str], dict] = lerobot_batch, device: str | None = "cpu"):
        if not callable(getattr(policy, "select_action", None)):
            raise TypeError(f"{type(policy).__name__} has no select_action(batch)")
        self.policy, self.to_batch, self.device = policy, to_batch, device
        self.instruction = ""

    def _torch(self):
        if self.device is None:
            return None
        try:
            import torch
        except ImportError:
            return None
        return torch

    def reset(self, instruction: str, seed: int) -> None:
        """Start an episode: keep the instruction, reset the wrapped policy and seed torch with `seed`.

        Parameters
        ----------
        instruction : str
            The episode's language instruction (names the task).
        seed : int
            The trial seed; the policy's own randomness in this episode is a function of it alone.
        """
        self.instruction = instruction
        if callable(getattr(self.policy, "reset", None)):
            self.policy.reset()
        torch = self._torch()
        if torch is not None:
            torch.manual_seed(int(seed))

    def act(self, obs: Any) -> np.ndarray:
        """The wrapped policy's `select_action` on the batched observation, unbatched.

        Parameters
        ----------
        obs : Any
            The current Gymnasium observation.

        Returns
        -------
        numpy.ndarray
            The action of shape (action_dim,).

        Raises
        ------
        ValueError
            `select_action` did not return a batch of one.
        """
        batch = self.to_batch(obs, self.instruction)
        torch = self._torch()
        if torch is not None:
            batch = {k: (torch.as_tensor(v, device=self.device) if isinstance(v, np.ndarray) else v)
                     for k, v in batch.items()}
            with torch.no_grad():
                a = self.policy.select_action(batch)
            a = a.detach().cpu().numpy() if hasattr(a, "detach") else np.asarray(a)
        else:
            a = np.asarray(self.policy.select_action(batch))
        if a.ndim < 1 or a.shape[0] != 1:
            raise ValueError(f"select_action returned shape {a.shape}; expected a batch of one (1, action_dim)")
        return a[0]
