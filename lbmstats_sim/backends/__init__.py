"""Evaluation backends: where a paired campaign's episodes run.

A backend turns (task, condition, trial seed) into an environment episode and reads the episode's
outcome (success, optional task completion and milestones, termination reason) into one
rollout-table row (`lbmstats.schema`, the contract; docs/backends.md). The campaign runner
(`lbmstats_sim.campaign`) owns everything else: pairing by trial seed, chunks, resume, executors,
`infra_failure` rows. Two backends ship:

* `StationBackend` (`"station"`): our MuJoCo bimanual station (`lbmstats_sim.env`).
* `GymnasiumBackend` (`"gymnasium"`): any Gymnasium env, registered id or `module:factory`.

A backend must be picklable (process and Ray workers receive it with each chunk) and cheap to
construct; environments are built in the workers by `make_env`.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

from ..policy import Policy, PolicyFactory


@runtime_checkable
class Backend(Protocol):
    """What the campaign runner needs from a simulator.

    Rows of different policies with equal (condition, task, trial) are pairs: `run_episode` must make
    the episode's initial condition (and, per condition, any perturbation) a function of the trial
    seed alone, and the policy's randomness must come from `policy.reset(instruction, seed)`.
    """

    name: str
    """Short name (`station`, `gymnasium`); also the CLI's `--backend`."""
    outcome_columns: tuple[str, ...]
    """Columns that must be equal between executors and reruns (no wall-clock values)."""

    def check(self, tasks: Sequence[str], conditions: Sequence[str]) -> None:
        """Refuse tasks, conditions or options the backend cannot run, before any episode.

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

    def config_hash(self, task: str, condition: str, policy: str, factory: PolicyFactory) -> str:
        """Short hash of everything that defines the rollout distribution (not the trial).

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

    def make_env(self, task: str, condition: str) -> Any:
        """The environment of one (task, condition); reused for all trials of a chunk.

        Parameters
        ----------
        task, condition : str
            The (task, condition) whose trials the env runs; reused for all trials of a chunk.

        Returns
        -------
        Any
            The environment (closed by `close_env`).
        """

    def run_episode(self, env: Any, policy: Policy, *, task: str, condition: str, policy_name: str, trial: int,
                    seed: int, cfg_hash: str, record_predicates: bool = False,
                    ) -> tuple[dict[str, Any], list[list[bool]] | None]:
        """One episode on trial seed `seed` -> (row, per-step milestone values or None).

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

    def failure_row(self, task: str, condition: str, *, policy_name: str, trial: int, seed: int, cfg_hash: str,
                    error: str) -> dict[str, Any]:
        """An infra_failure row for a trial that could not run (no env needed).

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

    def close_env(self, env: Any) -> None:
        """Release the environment.

        Parameters
        ----------
        env : Any
            An environment from `make_env`.
        """


BACKENDS = ("station", "gymnasium")


def get_backend(name: str, **options: Any) -> Backend:
    """Backend by name with its options (see StationBackend / GymnasiumBackend).

    Parameters
    ----------
    name : str
        "station" or "gymnasium".
    **options
        Keyword arguments of the backend's constructor.

    Returns
    -------
    Backend
        The backend.

    Raises
    ------
    ValueError
        Unknown backend name.
    """
    if name == "station":
        from .station import StationBackend

        return StationBackend(**options)
    if name == "gymnasium":
        from .gymnasium import GymnasiumBackend

        return GymnasiumBackend(**options)
    raise ValueError(f"unknown backend {name!r}; use {' or '.join(BACKENDS)}")


__all__ = ["BACKENDS", "Backend", "get_backend"]
