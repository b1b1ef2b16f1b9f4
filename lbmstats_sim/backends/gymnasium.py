"""Any Gymnasium environment as a campaign backend (docs/backends.md).

A task is an env spec: a registered id (`CartPole-v1`, `gym_aloha/AlohaInsertion-v0`), Gymnasium's
`module:EnvId` form (the module registers the id when imported), or `module:factory`, a callable
returning an env (a `gymnasium.Env`, or a vector env with `num_envs == 1`). Conditions are labels
mapped to extra env kwargs (`conditions={"nominal": {}, "heavy": {...}}`; `nominal` = no extras).

Every trial is one episode after `env.reset(seed=trial_seed)`, so the initial condition of trial i is
the same for every policy (pairing). Success of an episode, by `success_at`:
  * "any" (default, LeRobot's convention): the success signal was true at some step; with
    `stop_on_success` the episode ends there (terminated_by = success), like the station;
  * "final": the signal at the episode's last step.
The signal is `info[success_key]` (default `is_success`, the LeRobot / gym-aloha convention; for
vector envs the batched `info[key][0]` or the `final_info` forms), or `success(env, obs, info)`, a
callable named as `module:callable`. An episode whose infos never carry the key is an
infra_failure row; `check()` (run before a campaign) refuses an env whose reset and first step
carry no such key. Milestones are named info keys, latched: reached once the key was truthy at some
step (absent = not reached at that step); task_completion = reached / named. The episode limit is
`max_steps` or the env spec's `max_episode_steps`.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import importlib
import json
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..policy import Policy, PolicyFactory

STATION = "gymnasium"
OUTCOME = ("policy", "task", "trial", "condition", "success", "task_completion", "milestones", "milestone_steps",
           "status", "duration_s", "terminated_by", "seed", "steps", "total_reward", "instruction", "config_hash")
SuccessFn = Callable[[Any, Any, dict], Any]


class ActionOutsideSpace(ValueError):
    """The policy's action is not in the env's action space (the episode becomes infra_failure)."""


def _import_attr(spec: str, what: str) -> Any:
    mod, _, attr = spec.partition(":")
    try:
        return getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"{what} {spec!r}: cannot import {attr!r} from {mod!r} ({e})") from None


def _is_vector(env: Any) -> bool:
    import gymnasium as gym

    return isinstance(env, gym.vector.VectorEnv) or (not isinstance(env, gym.Env) and hasattr(env, "num_envs"))


def read_info(info: Mapping[str, Any] | None, key: str, vector: bool) -> tuple[bool, Any]:
    """(present, value) of `key` in a step's info, in the single-env or vector-env forms.

    Vector forms: `final_info` as a dict of batched arrays with `_key` masks (Gymnasium >= 1.0,
    same-step autoreset) or as a sequence of per-env dicts (Gymnasium < 1.0 / gym); otherwise the
    batched `info[key]` with its `_key` mask. Env 0 is read (num_envs == 1).

    Parameters
    ----------
    info : mapping or None
        The info of a reset or step.
    key : str
        The info key (the success key or a milestone key).
    vector : bool
        Whether the env is a vector env.

    Returns
    -------
    present : bool
        Whether the info carries the key for env 0 (absent and masked out are both False).
    value : Any
        Its value, or None when absent.
    """
    if not info:
        return False, None
    if not vector:
        return (key in info), info.get(key)
    fi = info.get("final_info")
    if fi is not None:
        if isinstance(fi, Mapping):
            mask = fi.get(f"_{key}")
            if key in fi and (mask is None or bool(np.asarray(mask).reshape(-1)[0])):
                return True, np.asarray(fi[key]).reshape(-1)[0]
        else:
            first = list(fi)[0] if len(fi) else None
            if isinstance(first, Mapping) and key in first:
                return True, first[key]
    if key in info:
        mask = info.get(f"_{key}")
        if mask is None or bool(np.asarray(mask).reshape(-1)[0]):
            return True, np.asarray(info[key]).reshape(-1)[0]
    return False, None


def conform_action(space: Any, action: Any, step: int) -> Any:
    """The action as the space's dtype, checked against the action space.

    Parameters
    ----------
    space : gymnasium.Space
        The env's action space (Box and Discrete are checked element-wise, others by `contains`).
    action : Any
        The policy's action.
    step : int
        The control step, for the error message.

    Returns
    -------
    Any
        The action cast to the space's dtype (an int64 for Discrete).

    Raises
    ------
    ActionOutsideSpace
        Wrong shape, a non-finite value, or a value outside the bounds, naming the step, index and bounds.
    """
    import gymnasium as gym

    if isinstance(space, gym.spaces.Box):
        a = np.asarray(action)
        if a.shape != space.shape:
            raise ActionOutsideSpace(f"action at step {step} has shape {a.shape}, the action space {space} "
                                     f"needs {space.shape}")
        a = a.astype(space.dtype)
        if np.issubdtype(space.dtype, np.floating) and not np.all(np.isfinite(a)):
            i = int(np.flatnonzero(~np.isfinite(a.reshape(-1)))[0])
            raise ActionOutsideSpace(f"action at step {step} has a non-finite value at index {i}")
        lo, hi = np.broadcast_to(space.low, a.shape), np.broadcast_to(space.high, a.shape)
        bad = (a < lo) | (a > hi)
        if bad.any():
            i = tuple(int(x) for x in np.argwhere(bad)[0])
            raise ActionOutsideSpace(f"action at step {step}: action{list(i)} = {a[i]:.6g} outside "
                                     f"[{lo[i]:.6g}, {hi[i]:.6g}] of the action space {space}")
        return a
    if isinstance(space, gym.spaces.Discrete):
        a = np.asarray(action)
        if a.size != 1 or not np.issubdtype(a.dtype, np.integer) or not space.contains(np.int64(a.reshape(-1)[0])):
            raise ActionOutsideSpace(f"action at step {step} ({action!r}) is not in the action space {space}")
        return np.int64(a.reshape(-1)[0])
    if not space.contains(action):
        raise ActionOutsideSpace(f"action at step {step} ({action!r}) is not in the action space {space}")
    return action


@dataclass(frozen=True)
class GymnasiumBackend:
    """Episodes of Gymnasium envs; see the module docstring for the success and milestone rules.

    Parameters
    ----------
    success_key
        Info key of the success signal (default `is_success`); ignored when `success` is given.
    success
        `module:callable` or a picklable callable `(env, obs, info) -> bool` read after each step.
    success_at
        "any" (latched, default) or "final" (the signal at the last step).
    stop_on_success
        End the episode at the first success when success_at = "any" (default True).
    milestone_keys
        Info keys read as latched milestones, in order; empty = no milestone columns.
    max_steps
        Episode limit in steps (default: the env spec's max_episode_steps; one of the two must exist).
    env_kwargs
        Keyword arguments for every env (gymnasium.make / the factory).
    conditions
        Condition label -> extra env kwargs; `nominal` (no extras) is always known.
    instruction
        Text passed to `policy.reset(instruction, seed)` (default: the task, i.e. the env spec).
    """

    success_key: str = "is_success"
    success: str | SuccessFn | None = None
    success_at: str = "any"
    stop_on_success: bool = True
    milestone_keys: tuple[str, ...] = ()
    max_steps: int | None = None
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    conditions: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    instruction: str | None = None
    name: str = "gymnasium"

    @property
    def outcome_columns(self) -> tuple[str, ...]:
        """Columns equal across executors and reruns (the milestone ones only with milestone keys)."""
        skip = () if self.milestone_keys else ("task_completion", "milestones", "milestone_steps")
        return tuple(c for c in OUTCOME if c not in skip)

    # ------------------------------------------------------------------ building envs
    def _kwargs(self, condition: str) -> dict[str, Any]:
        if condition != "nominal" and condition not in self.conditions:
            raise ValueError(f"unknown condition {condition!r} for the gymnasium backend; known: "
                             f"{', '.join(['nominal', *sorted(set(self.conditions) - {'nominal'})])}")
        return {**dict(self.env_kwargs), **dict(self.conditions.get(condition, {}))}

    def _factory(self, task: str) -> Callable[..., Any] | None:
        """The `module:factory` callable of a task, or None for a (module:)registered env id."""
        if ":" not in task:
            return None
        mod, _, attr = task.partition(":")
        try:
            m = importlib.import_module(mod)
        except ImportError as e:
            raise ValueError(f"env {task!r}: cannot import module {mod!r} ({e})") from None
        obj = getattr(m, attr, None)
        return obj if callable(obj) else None  # else Gymnasium's module:EnvId form

    def make_env(self, task: str, condition: str) -> Any:
        """The env of `task` (a factory, or `gym.make` of the id) with the condition's kwargs.

        Parameters
        ----------
        task, condition : str
            The (task, condition) whose trials the env runs; reused for all trials of a chunk.

        Returns
        -------
        Any
            The environment (closed by `close_env`).

        Raises
        ------
        ValueError
            The env cannot be made, or a factory returns an object without reset()/step().
        """
        import gymnasium as gym

        kwargs = self._kwargs(condition)
        fac = self._factory(task)
        if fac is not None:
            env = fac(**kwargs)
            if not callable(getattr(env, "reset", None)) or not callable(getattr(env, "step", None)):
                raise ValueError(f"env factory {task!r} returned {type(env).__name__}, which has no reset()/step()")
            return env
        spec = self._spec(task)
        if self.max_steps is not None and spec.max_episode_steps is not None:
            kwargs["max_episode_steps"] = max(int(self.max_steps), int(spec.max_episode_steps))
        try:
            return gym.make(task, **kwargs)
        except gym.error.Error as e:
            raise ValueError(f"env {task!r}: {type(e).__name__}: {e}") from None

    def _spec(self, task: str) -> Any:
        import gymnasium as gym

        env_id = task
        if ":" in task:  # module:EnvId registers on import
            importlib.import_module(task.partition(":")[0])
            env_id = task.partition(":")[2]
        ns = env_id.split("/")[0] if "/" in env_id else None
        if ns and env_id not in gym.registry:
            try:
                importlib.import_module(ns)  # e.g. gym_aloha registers its ids on import
            except ImportError:
                pass
        if env_id not in gym.registry:
            import difflib

            close = difflib.get_close_matches(env_id, list(gym.registry), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise ValueError(f"unknown env id {task!r}: not in the Gymnasium registry{hint} (or give module:factory)")
        return gym.registry[env_id]

    def _limit(self, env: Any, task: str) -> int:
        if self.max_steps is not None:
            return int(self.max_steps)
        spec = getattr(env, "spec", None)
        if spec is not None and getattr(spec, "max_episode_steps", None):
            return int(spec.max_episode_steps)
        if isinstance(getattr(env, "_max_episode_steps", None), int):  # a factory's own TimeLimit wrapper
            return int(env._max_episode_steps)
        raise ValueError(f"env {task!r} has no episode limit (its spec has no max_episode_steps): "
                         "pass max_steps (CLI --max-steps N)")

    def _success_fn(self) -> SuccessFn | None:
        if self.success is None:
            return None
        if isinstance(self.success, str):
            fn = _import_attr(self.success, "success function")
            if not callable(fn):
                raise ValueError(f"success function {self.success!r} is not callable")
            return fn
        return self.success

    # ------------------------------------------------------------------ Backend protocol
    def check(self, tasks: Sequence[str], conditions: Sequence[str]) -> None:
        """Build each env once (seeded probe: reset(seed=0) and one sampled action) to refuse an
        unknown env id, a missing episode limit, a vector env with num_envs > 1, or an env that gives
        no success key.

        Parameters
        ----------
        tasks : sequence of str
            The campaign's tasks (backend-specific names).
        conditions : sequence of str
            The campaign's condition labels.

        Raises
        ------
        ValueError
            One line naming the bad task, condition or option.
        """
        if self.success_at not in ("any", "final"):
            raise ValueError(f"success_at must be 'any' or 'final', got {self.success_at!r}")
        if self.max_steps is not None and int(self.max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        for c in conditions:
            self._kwargs(c)
        self._success_fn()
        for task in tasks:
            try:
                env = self.make_env(task, "nominal")
            except ValueError:
                raise
            except Exception as e:  # noqa: BLE001 - one line naming the env
                raise ValueError(f"env {task!r} could not be built: {type(e).__name__}: {e}") from None
            try:
                self._limit(env, task)
                vec = _is_vector(env)
                if vec and int(env.num_envs) != 1:
                    raise ValueError(f"env {task!r} is a vector env with num_envs={env.num_envs}; each trial is "
                                     "one episode of its own seed: use num_envs=1")
                if self.success is None:
                    self._probe_success_key(env, task, vec)
            finally:
                env.close()

    def _probe_success_key(self, env: Any, task: str, vec: bool) -> None:
        _obs, info = env.reset(seed=0)
        if read_info(info, self.success_key, vec)[0]:
            return
        env.action_space.seed(0)
        try:
            _obs, _r, _te, _tr, info = env.step(env.action_space.sample())
        except Exception as e:  # noqa: BLE001
            raise ValueError(f"env {task!r}: a sampled action failed: {type(e).__name__}: {e}") from None
        if not read_info(info, self.success_key, vec)[0]:
            have = sorted(k for k in (info or {}) if not k.startswith("_"))
            raise ValueError(f"env {task!r} gives no info[{self.success_key!r}] after reset and one step "
                             f"(info keys: {', '.join(have) or 'none'}); name the key with --success-key or a "
                             "function with --success module:callable")

    def config_hash(self, task: str, condition: str, policy: str, factory: PolicyFactory) -> str:
        """SHA-256 of the env spec, condition kwargs, success rule, milestones, limit, policy and package versions.

        Parameters
        ----------
        task, condition : str
            The rollout's task and condition.
        policy : str
            The policy label.
        factory : PolicyFactory
            The zero-argument policy factory (its repr enters the hash).

        Returns
        -------
        str
            16 hex digits; rows with equal hashes come from the same rollout distribution per trial seed.
        """
        import gymnasium as gym

        payload = json.dumps({
            "backend": self.name, "task": task, "condition": condition, "env_kwargs": self._kwargs(condition),
            "success_key": self.success_key if self.success is None else None, "success": repr(self.success),
            "success_at": self.success_at, "stop_on_success": self.stop_on_success,
            "milestones": list(self.milestone_keys), "max_steps": self.max_steps, "instruction": self.instruction,
            "policy": policy, "factory": repr(factory), "gymnasium": gym.__version__,
            "env_package": _package_version(task),
        }, sort_keys=True, default=repr)
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    def _base_row(self, task: str, condition: str, policy_name: str, trial: int, seed: int, cfg_hash: str) -> dict:
        import gymnasium as gym

        from ..rollout import SIM_VERSION

        row: dict[str, Any] = {
            "policy": policy_name, "task": task, "trial": int(trial), "condition": condition, "domain": "sim",
            "station": STATION, "evaluator": f"lbmstats_sim {SIM_VERSION}",
            "started_at": _dt.datetime.now(_dt.UTC).isoformat(), "seed": int(seed), "config_hash": cfg_hash,
            "env_id": task, "gymnasium_version": gym.__version__, "instruction": self.instruction or task,
        }
        if self.milestone_keys:
            row["n_milestones"] = len(self.milestone_keys)
            row["milestone_names"] = ",".join(self.milestone_keys)
        return row

    def failure_row(self, task: str, condition: str, *, policy_name: str, trial: int, seed: int, cfg_hash: str,
                    error: str) -> dict[str, Any]:
        """An infra_failure row (NaN outcomes, no milestones reached) for a trial that could not run.

        Parameters
        ----------
        task, condition : str
            The trial's task and condition.
        policy_name : str
            The policy label of the row.
        trial, seed : int
            Trial index and trial seed.
        cfg_hash : str
            The rollout configuration's hash.
        error : str
            The reason, stored in the row's `error` column.

        Returns
        -------
        dict
            A row with status = infra_failure, success False and NaN outcomes (no env needed).
        """
        row = self._base_row(task, condition, policy_name, trial, seed, cfg_hash)
        nan = float("nan")
        row.update({"success": False, "status": "infra_failure", "duration_s": nan, "time_to_success_s": nan,
                    "terminated_by": "error", "sim_time_s": nan, "steps": 0, "total_reward": nan, "error": error,
                    "wall_time_s": 0.0})
        if self.milestone_keys:
            n = len(self.milestone_keys)
            row.update({"task_completion": nan, "milestones": [False] * n, "milestone_steps": [-1] * n})
        return row

    def run_episode(self, env: Any, policy: Policy, *, task: str, condition: str, policy_name: str, trial: int,
                    seed: int, cfg_hash: str, record_predicates: bool = False,
                    ) -> tuple[dict[str, Any], list[list[bool]] | None]:
        """One episode after `env.reset(seed=seed)` -> (row, per-step milestone values or None).

        Never raises for a failing episode (policy error, action outside the action space, env
        error): the row then has status = infra_failure and the reason in `error`.

        Parameters
        ----------
        env : Any
            An environment from `make_env`.
        policy : Policy
            The policy; reset with (instruction, seed) before the episode.
        task, condition : str
            The episode's task and condition.
        policy_name : str
            The policy label of the row.
        trial : int
            Trial index; rows of different policies with equal (condition, task, trial) are a pair.
        seed : int
            The trial seed: the initial condition (and the condition's perturbation) is a function of it alone.
        cfg_hash : str
            The `config_hash` of (task, condition, policy), stored in the row.
        record_predicates : bool
            Also return the milestone predicates' value at every control step.

        Returns
        -------
        row : dict
            One rollout-table row (lbmstats.schema columns and the backend's extras).
        predicates : list of list of bool or None
            Per control step, the value of each milestone predicate; None unless `record_predicates`
            (or the episode failed).
        """
        t0 = time.perf_counter()
        row = self._base_row(task, condition, policy_name, trial, seed, cfg_hash)
        preds: list[list[bool]] | None = [] if (record_predicates and self.milestone_keys) else None
        try:
            out = self._episode(env, policy, task, seed, preds)
            row.update(out)
            row["status"], row["error"] = "ok", ""
        except Exception as e:  # noqa: BLE001 - a failed rollout is recorded, not fatal
            where = traceback.format_exc(limit=4).splitlines()[-2].strip()
            err = f"{type(e).__name__}: {e}" + ("" if isinstance(e, ActionOutsideSpace) else f" | {where}")
            row = self.failure_row(task, condition, policy_name=policy_name, trial=trial, seed=seed,
                                   cfg_hash=cfg_hash, error=err)
            preds = None
        row["wall_time_s"] = time.perf_counter() - t0
        return row, preds

    def _episode(self, env: Any, policy: Policy, task: str, seed: int, preds: list[list[bool]] | None) -> dict:
        vec = _is_vector(env)
        limit = self._limit(env, task)
        fn = self._success_fn()
        keys = self.milestone_keys
        obs, info = env.reset(seed=int(seed))
        policy.reset(self.instruction or task, int(seed))
        seen_key = fn is not None or read_info(info, self.success_key, vec)[0]
        first = [-1] * len(keys)
        steps, total, success, success_step, ended = 0, 0.0, False, -1, "timeout"
        space = env.action_space
        while True:
            action = conform_action(space, policy.act(obs), steps + 1)
            obs, reward, terminated, truncated, info = env.step(action)
            steps += 1
            total += float(np.sum(reward))
            terminated = bool(np.asarray(terminated).reshape(-1)[0])
            truncated = bool(np.asarray(truncated).reshape(-1)[0])
            done = terminated or truncated or steps >= limit
            now = []
            for k, key in enumerate(keys):
                present, v = read_info(info, key, vec)
                hit = bool(present and v)
                now.append(hit)
                if hit and first[k] < 0:
                    first[k] = steps
            if preds is not None:
                preds.append(now)
            if fn is not None:
                sig: Any = fn(env, obs, info) if (self.success_at == "any" or done) else None
            else:
                present, sig = read_info(info, self.success_key, vec)
                seen_key = seen_key or present
            if self.success_at == "any" and sig is not None and bool(sig) and not success:
                success, success_step = True, steps
                if self.stop_on_success:
                    ended = "success"
                    break
            if done:
                if self.success_at == "final":
                    success = bool(sig) if sig is not None else False
                    success_step = steps if success else -1
                    if fn is None and not read_info(info, self.success_key, vec)[0]:
                        raise ValueError(f"env {task!r}: no info[{self.success_key!r}] at the last step ({steps})")
                ended = ("success" if success and terminated else "failure") if terminated else "timeout"
                break
        if not seen_key:
            raise ValueError(f"env {task!r}: no info[{self.success_key!r}] in any step of the episode ({steps} steps); "
                             "name the key with --success-key or a function with --success")
        dt = _control_dt(env)
        out: dict[str, Any] = {
            "success": success, "duration_s": steps * dt, "time_to_success_s": success_step * dt if success else
            float("nan"), "terminated_by": ended, "sim_time_s": steps * dt, "steps": steps, "total_reward": total,
        }
        if keys:
            reached = [s >= 0 for s in first]
            out.update({"task_completion": float(np.mean(reached)), "milestones": reached, "milestone_steps": first})
        return out

    def close_env(self, env: Any) -> None:
        """Close the env.

        Parameters
        ----------
        env : Any
            An environment from `make_env`.
        """
        env.close()


def _control_dt(env: Any) -> float:
    """Seconds per env step: `unwrapped.dt` (MuJoCo envs), else 1 / metadata render_fps, else NaN."""
    base = getattr(env, "unwrapped", env)
    dt = getattr(base, "dt", None)
    if isinstance(dt, (int, float)) and dt > 0:
        return float(dt)
    fps = (getattr(env, "metadata", None) or {}).get("render_fps")
    if isinstance(fps, (int, float)) and fps > 0:
        return 1.0 / float(fps)
    return float("nan")


def _package_version(task: str) -> str | None:
    """Version of the distribution that provides the env (for the config hash), if known."""
    from importlib import metadata

    top = task.partition(":")[0] if ":" in task else (task.split("/")[0] if "/" in task else "gymnasium")
    top = top.split(".")[0]
    try:
        return metadata.version(top.replace("_", "-"))
    except metadata.PackageNotFoundError:
        try:
            return metadata.version(top)
        except metadata.PackageNotFoundError:
            return None
