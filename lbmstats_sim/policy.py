"""Policy protocol, built-in policies (scripted expert and degraded variants) and policy specs.

A campaign takes policy *factories*: picklable zero-argument callables returning a `Policy`, so that
process pools and Ray workers can build their own instances.

Policy spec strings (CLI `--policies`):
  expert                              the scripted expert
  expert:noise=0.02,lag=2,...         degraded expert; keys below (combine freely)
  package.module:callable             a user factory (zero-arg callable returning a Policy)
Degradation keys: noise (std of Gaussian noise on the commanded TCP positions, m), lag (actions
delayed by this many control steps), wrong_task (probability of executing another task of the same
scenario for the whole episode), pause (seconds of holding still before acting).
"""
from __future__ import annotations

import importlib
import zlib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .expert import ScriptedExpert
from .tasks import TASKS, task_of_instruction


@runtime_checkable
class Policy(Protocol):
    """What the env loop calls: reset once per episode, act once per 10 Hz control step."""

    def reset(self, instruction: str, seed: int) -> None:
        """Start an episode.

        Parameters
        ----------
        instruction : str
            The episode's language instruction (names the task).
        seed : int
            The trial seed: the policy's randomness in this episode must be a function of it (and
            the policy's configuration) alone, so that reruns and executors agree.
        """
        ...

    def act(self, obs: dict) -> np.ndarray:
        """The action of one 10 Hz control step.

        Parameters
        ----------
        obs : dict
            proprio (29,), objects (OBJECTS_DIM,), instruction and optional images/<camera>
            (lbmstats.action_observation).

        Returns
        -------
        numpy.ndarray
            The action (20,): per arm TCP xyz (m) and rot6d, then the two gripper widths (m).
        """
        ...


PolicyFactory = Callable[[], Policy]


def hold_action(proprio: np.ndarray) -> np.ndarray:
    """Action that keeps both TCPs where they are with the current gripper widths.

    Parameters
    ----------
    proprio : numpy.ndarray
        The proprio observation (29,).

    Returns
    -------
    numpy.ndarray
        The action (20,), float32.
    """
    p = np.asarray(proprio, dtype=np.float32)
    return np.concatenate([p[0:9], p[9:18], p[27:29]]).astype(np.float32)


class DegradedExpert:
    """Scripted expert with injected, seeded failure modes (see module docstring)."""

    def __init__(self, noise: float = 0.0, lag: int = 0, wrong_task: float = 0.0, pause: float = 0.0):
        if noise < 0 or lag < 0 or not 0 <= wrong_task <= 1 or pause < 0:
            raise ValueError("degradations need noise>=0, lag>=0, 0<=wrong_task<=1, pause>=0")
        self.noise, self.lag, self.wrong_task, self.pause = float(noise), int(lag), float(wrong_task), float(pause)
        self.expert = ScriptedExpert()

    def reset(self, instruction: str, seed: int) -> None:
        # the policy's own randomness: a stream of its seed and its configuration only
        """Start an episode: seed the degradations' stream with (seed, configuration) and maybe swap the task (wrong_task).

        Parameters
        ----------
        instruction : str
            The episode's language instruction (names the task).
        seed : int
            The trial seed; the policy's own randomness in this episode is a function of it alone.
        """
        self.rng = np.random.default_rng([int(seed), zlib.crc32(repr(self._key()).encode())])
        task = task_of_instruction(instruction)
        if self.wrong_task > 0 and self.rng.random() < self.wrong_task:
            others = sorted((t for t in TASKS.values() if t.scenario_name == task.scenario_name and t.name != task.name),
                            key=lambda t: t.name)
            if others:
                task = others[int(self.rng.integers(len(others)))]
        self.expert.set_task(task)
        self.t = 0
        self.queue: deque[np.ndarray] = deque()

    def _key(self) -> tuple:
        return ("degraded", self.noise, self.lag, self.wrong_task, self.pause)

    def act(self, obs: dict) -> np.ndarray:
        """The expert's action after the pause, with Gaussian noise on the TCP positions and `lag` steps of delay.

        Parameters
        ----------
        obs : dict
            The current observation.

        Returns
        -------
        numpy.ndarray
            The action, float32 of shape (20,): per arm the TCP position (m) and rot6d, then the two gripper widths (m) (lbmstats.action_observation).
        """
        self.t += 1
        if self.t <= int(round(self.pause * 10)):
            return hold_action(obs["proprio"])
        a = self.expert.act(obs).copy()
        if self.noise > 0:
            a[0:3] += self.rng.normal(0, self.noise, 3).astype(np.float32)
            a[9:12] += self.rng.normal(0, self.noise, 3).astype(np.float32)
        if self.lag > 0:
            self.queue.append(a)
            if len(self.queue) <= self.lag:
                return hold_action(obs["proprio"])
            return self.queue.popleft()
        return a


@dataclass(frozen=True)
class ExpertFactory:
    """Picklable factory of the (optionally degraded) scripted expert."""

    noise: float = 0.0
    lag: int = 0
    wrong_task: float = 0.0
    pause: float = 0.0

    def __call__(self) -> Policy:
        if (self.noise, self.lag, self.wrong_task, self.pause) == (0.0, 0, 0.0, 0.0):
            return ScriptedExpert()
        return DegradedExpert(self.noise, self.lag, self.wrong_task, self.pause)


_KEYS = {"noise": float, "lag": int, "wrong_task": float, "pause": float}


def parse_policy(spec: str) -> PolicyFactory:
    """Factory for a policy spec string (see module docstring).

    Parameters
    ----------
    spec : str
        ``expert``, ``expert:key=value,...`` or ``package.module:callable``.

    Returns
    -------
    PolicyFactory
        A picklable zero-argument factory.

    Raises
    ------
    ValueError
        One line: unknown form or key, a non-number, an out-of-range degradation, or an
        unimportable callable.
    """
    spec = spec.strip()
    if spec == "expert":
        return ExpertFactory()
    if spec.startswith("expert:"):
        kwargs: dict[str, float | int] = {}
        for item in spec[len("expert:"):].split(","):
            if "=" not in item:
                raise ValueError(f"policy {spec!r}: expected key=value, got {item!r}")
            k, v = (s.strip() for s in item.split("=", 1))
            if k not in _KEYS:
                raise ValueError(f"policy {spec!r}: unknown key {k!r}; known: {', '.join(_KEYS)}")
            try:
                kwargs[k] = _KEYS[k](v)
            except ValueError:
                raise ValueError(f"policy {spec!r}: {k} must be a number, got {v!r}") from None
        fac = ExpertFactory(**kwargs)  # type: ignore[arg-type]
        fac()  # validates ranges
        return fac
    if ":" in spec:
        mod, _, attr = spec.partition(":")
        try:
            obj = getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as e:
            raise ValueError(f"policy {spec!r}: cannot import {attr!r} from {mod!r} ({e})") from None
        if not callable(obj):
            raise ValueError(f"policy {spec!r}: {attr!r} is not callable")
        return obj
    raise ValueError(f"unknown policy {spec!r}; use expert, expert:key=value,... or module:callable")
