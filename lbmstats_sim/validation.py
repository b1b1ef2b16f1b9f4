"""Checks of a campaign's arguments before anything runs (ValueError with a one-line reason)."""
from __future__ import annotations

from collections.abc import Iterable, Mapping

from .backends import Backend
from .executors import EXECUTORS
from .policy import PolicyFactory, parse_policy


def resolve_policies(policies: Mapping[str, PolicyFactory | str] | Iterable[str]) -> dict[str, PolicyFactory]:
    """Labels -> factories (spec strings parsed by lbmstats_sim.policy.parse_policy).

    Parameters
    ----------
    policies : mapping of str to (PolicyFactory or str), or iterable of str
        Labelled factories or specs, or specs that are their own labels.

    Returns
    -------
    dict of str to PolicyFactory
        Label -> factory.

    Raises
    ------
    ValueError
        A spec cannot be parsed.
    """
    if isinstance(policies, Mapping):
        return {str(k): (parse_policy(v) if isinstance(v, str) else v) for k, v in policies.items()}
    return {p: parse_policy(p) for p in policies}


def check_campaign(backend: Backend, tasks: list[str], conditions: list[str], trials: int, chunk_size: int,
                   executor: str, predicates: bool, has_out: bool, address: str | None = None) -> None:
    """Everything that can be checked without running an episode; the backend checks its tasks.

    Parameters
    ----------
    backend : Backend
        Its `check` refuses unknown tasks and conditions.
    tasks, conditions : list of str
        The campaign's tasks and conditions (at least one each).
    trials : int
        Trials per cell (>= 1).
    chunk_size : int
        Trials per chunk (>= 1).
    executor : str
        "serial", "process" or "ray".
    predicates : bool
        Per-step predicates requested (needs an output path).
    has_out : bool
        An output path was given.
    address : str or None
        A Ray cluster address (needs executor "ray").

    Raises
    ------
    ValueError
        One line naming the bad argument.
    """
    if not tasks or not conditions:
        raise ValueError("need at least one task and one condition")
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    if predicates and not has_out:
        raise ValueError("predicates=True needs an output path (out=...)")
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; use serial, process or ray")
    if address is not None and executor != "ray":
        raise ValueError(f"a Ray address ({address!r}) needs executor='ray', got {executor!r}")
    backend.check(tasks, conditions)
