"""One rollout: env loop of a policy on one trial, turned into a rollout-table row.

Row columns beyond the lbmstats rollout schema: task_version (lbmstats_sim.tasks.TASK_VERSION), scenario, seed (trial seed), terminated_by
(success | timeout | error), sim_time_s, wall_time_s, mujoco_version, config_hash, instruction,
milestone_names, milestone_steps (control step at which each milestone first held, -1 = never),
first_motion_step (first control step at which a TCP had moved > 1 cm, -1 = never), mj_warnings,
error. duration_s is simulated time; time_to_success_s is simulated time at success (NaN otherwise).
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from .env import LbmSimEnv
from .policy import Policy, PolicyFactory
from .tasks import get_task

STATION = "lbmstats_sim/bimanual_fr3_v1"
SIM_VERSION = "0.1.0"
MOTION_THRESHOLD = 0.01  # m


def trial_seed(campaign_seed: int, trial: int) -> int:
    """Seed of trial `trial` of a campaign: the same for every task, condition and policy (the pairing).

    Parameters
    ----------
    campaign_seed : int
        The campaign's seed.
    trial : int
        The trial index.

    Returns
    -------
    int
        A 31-bit seed from SeedSequence([campaign_seed, trial]).
    """
    return int(np.random.SeedSequence([int(campaign_seed), int(trial)]).generate_state(1)[0] & 0x7FFFFFFF)


def config_hash(task: str, condition: str, policy: str, factory: Any, image_size: tuple[int, int] | None,
                cameras: tuple[str, ...]) -> str:
    """Short hash of everything that defines a rollout's distribution (not the trial).

    Parameters
    ----------
    task, condition : str
        The rollout's task (its full definition enters the hash) and condition.
    policy : str
        The policy label.
    factory : Any
        The policy factory (its repr).
    image_size : tuple of (int, int) or None
        Rendered image size.
    cameras : tuple of str
        Rendered cameras.

    Returns
    -------
    str
        16 hex digits of SHA-256, with the mujoco, sim and station versions.
    """
    t = get_task(task)
    payload = json.dumps({
        "task": repr(t), "condition": condition, "policy": policy, "factory": repr(factory),
        "image_size": list(image_size) if image_size else None, "cameras": list(cameras),
        "mujoco": mujoco.__version__, "sim": SIM_VERSION, "station": STATION,
    }, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


@dataclass
class EpisodeRecord:
    """Per-step data of one rollout (kept only when recording demonstrations or predicates)."""

    obs: dict[str, list[np.ndarray]] = field(default_factory=dict)
    actions: list[np.ndarray] = field(default_factory=list)
    predicates: list[list[bool]] = field(default_factory=list)


def run_rollout(env: LbmSimEnv, policy: Policy, *, policy_name: str, trial: int, seed: int,
                cfg_hash: str = "", record: bool = False, record_predicates: bool = False,
                ) -> tuple[dict[str, Any], EpisodeRecord | None]:
    """Run one episode to success or timeout. Exceptions become a status=infra_failure row.

    Parameters
    ----------
    env : LbmSimEnv
        The env (reset on `seed`).
    policy : Policy
        Reset with (instruction, seed).
    policy_name : str
        The row's policy label.
    trial : int
        The row's trial index.
    seed : int
        The trial seed.
    cfg_hash : str
        Stored in the row's config_hash.
    record : bool
        Keep observations, actions and per-step milestone values.
    record_predicates : bool
        Keep only the per-step milestone values (current truth, not latched).

    Returns
    -------
    row : dict
        One rollout-table row (success, task_completion, milestones, status, durations, ...).
    record : EpisodeRecord or None
        What was recorded; None unless `record` or `record_predicates`.
    """
    task = env.task
    started = _dt.datetime.now(_dt.UTC).isoformat()
    t0 = time.perf_counter()
    rec = EpisodeRecord() if (record or record_predicates) else None
    row: dict[str, Any] = {
        "policy": policy_name, "task": task.name, "trial": int(trial), "condition": env.condition,
        "domain": "sim", "n_milestones": len(task.milestone_names), "task_version": int(task.version),
        "station": STATION,
        "evaluator": f"lbmstats_sim {SIM_VERSION}", "started_at": started, "scenario": task.scenario_name,
        "seed": int(seed), "mujoco_version": mujoco.__version__, "config_hash": cfg_hash,
        "milestone_names": ",".join(task.milestone_names),
    }
    try:
        obs, info = env.reset(seed=seed)
        policy.reset(obs["instruction"], int(seed))
        p0 = (obs["proprio"][0:3].copy(), obs["proprio"][9:12].copy())
        first_motion = -1
        done = False
        while not done:
            action = np.asarray(policy.act(obs), dtype=np.float32)
            if record and rec is not None:
                for k, v in obs.items():
                    if k != "instruction":
                        rec.obs.setdefault(k, []).append(np.asarray(v).copy())
                rec.actions.append(action.copy())
            obs, _r, terminated, truncated, info = env.step(action)
            if rec is not None:
                rec.predicates.append(list(info["milestones_now"]))
            if first_motion < 0 and max(np.linalg.norm(obs["proprio"][0:3] - p0[0]),
                                        np.linalg.norm(obs["proprio"][9:12] - p0[1])) > MOTION_THRESHOLD:
                first_motion = info["step"]
            done = terminated or truncated
        reached = [s >= 0 for s in info["milestone_steps"]]
        success = bool(info["success"])
        sim_t = info["step"] / 10.0
        row.update({
            "success": success, "task_completion": float(np.mean(reached)), "milestones": reached,
            "status": "ok", "duration_s": sim_t, "time_to_success_s": sim_t if success else float("nan"),
            "terminated_by": "success" if success else "timeout", "sim_time_s": sim_t,
            "instruction": obs["instruction"], "milestone_steps": [int(s) for s in info["milestone_steps"]],
            "first_motion_step": int(first_motion), "mj_warnings": int(info["mj_warnings"]), "error": "",
        })
    except Exception as e:  # noqa: BLE001 - a failed rollout is recorded, not fatal
        row.update({
            "success": False, "task_completion": float("nan"), "milestones": [False] * row["n_milestones"],
            "status": "infra_failure", "duration_s": float("nan"), "time_to_success_s": float("nan"),
            "terminated_by": "error", "sim_time_s": float("nan"), "instruction": task.instruction,
            "milestone_steps": [-1] * row["n_milestones"], "first_motion_step": -1, "mj_warnings": 0,
            "error": f"{type(e).__name__}: {e} | {traceback.format_exc(limit=3).splitlines()[-2].strip()}",
        })
    row["wall_time_s"] = time.perf_counter() - t0
    return row, rec


def make_policy(factory: PolicyFactory) -> Policy:
    """Build a policy from its factory and check it has the protocol's methods.

    Parameters
    ----------
    factory : PolicyFactory
        A zero-argument callable.

    Returns
    -------
    Policy
        The policy.

    Raises
    ------
    TypeError
        The object lacks reset()/act().
    """
    pol = factory()
    if not (callable(getattr(pol, "reset", None)) and callable(getattr(pol, "act", None))):
        raise TypeError(f"factory {factory!r} returned {type(pol).__name__}, which lacks reset()/act()")
    return pol
