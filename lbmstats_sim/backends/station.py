"""The MuJoCo bimanual station (lbmstats_sim.env) as a campaign backend; rows as before the split."""
from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..policy import Policy, PolicyFactory
from ..table import OUTCOME_COLUMNS


@dataclass(frozen=True)
class StationBackend:
    """Tasks of `lbmstats_sim.tasks`, conditions of `lbmstats_sim.conditions`.

    image_size (H, W) and cameras: rendered camera observations (slower)."""

    image_size: tuple[int, int] | None = None
    cameras: tuple[str, ...] = ()
    name: str = "station"
    outcome_columns: tuple[str, ...] = OUTCOME_COLUMNS

    def check(self, tasks: Sequence[str], conditions: Sequence[str]) -> None:
        """Refuse unknown tasks, conditions and cameras.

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
        from ..conditions import condition_kinds
        from ..station import CAMERAS
        from ..tasks import get_task

        for t in tasks:
            get_task(t)
        for c in conditions:
            condition_kinds(c)
        bad = [c for c in self.cameras if c not in CAMERAS]
        if bad:
            raise ValueError(f"unknown camera(s) {bad}; known: {', '.join(CAMERAS)}")

    def config_hash(self, task: str, condition: str, policy: str, factory: PolicyFactory) -> str:
        """`lbmstats_sim.rollout.config_hash` with this backend's image size and cameras.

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
        from ..rollout import config_hash

        return config_hash(task, condition, policy, factory, self.image_size, tuple(self.cameras))

    def make_env(self, task: str, condition: str) -> Any:
        """An `LbmSimEnv` of (task, condition) rendering this backend's cameras.

        Parameters
        ----------
        task, condition : str
            The (task, condition) whose trials the env runs; reused for all trials of a chunk.

        Returns
        -------
        Any
            The environment (closed by `close_env`).
        """
        from ..env import LbmSimEnv

        return LbmSimEnv(task, condition, image_size=self.image_size, cameras=tuple(self.cameras))

    def run_episode(self, env: Any, policy: Policy, *, task: str, condition: str, policy_name: str, trial: int,
                    seed: int, cfg_hash: str, record_predicates: bool = False,
                    ) -> tuple[dict[str, Any], list[list[bool]] | None]:
        """One episode via `lbmstats_sim.rollout.run_rollout` -> (row, per-step milestone values or None).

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
        from ..rollout import run_rollout

        row, rec = run_rollout(env, policy, policy_name=policy_name, trial=trial, seed=seed, cfg_hash=cfg_hash,
                               record_predicates=record_predicates)
        return row, (rec.predicates if rec is not None else None)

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
        import mujoco

        from ..rollout import SIM_VERSION, STATION
        from ..tasks import get_task

        t = get_task(task)
        n = len(t.milestone_names)
        nan = float("nan")
        return {
            "policy": policy_name, "task": t.name, "trial": int(trial), "condition": condition, "domain": "sim",
            "n_milestones": n, "task_version": int(t.version), "station": STATION, "evaluator": f"lbmstats_sim {SIM_VERSION}",
            "started_at": _dt.datetime.now(_dt.UTC).isoformat(), "scenario": t.scenario_name, "seed": int(seed),
            "mujoco_version": mujoco.__version__, "config_hash": cfg_hash, "milestone_names": ",".join(t.milestone_names),
            "success": False, "task_completion": nan, "milestones": [False] * n, "status": "infra_failure",
            "duration_s": nan, "time_to_success_s": nan, "terminated_by": "error", "sim_time_s": nan,
            "instruction": t.instruction, "milestone_steps": [-1] * n, "first_motion_step": -1, "mj_warnings": 0,
            "error": error, "wall_time_s": 0.0,
        }

    def close_env(self, env: Any) -> None:
        """Close the env.

        Parameters
        ----------
        env : Any
            An environment from `make_env`.
        """
        env.close()
