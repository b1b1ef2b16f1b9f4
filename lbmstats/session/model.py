"""Plain records of a session: the frozen plan and the append-only log entries.

Both are read back from the SQLite file (store.py) and are what the state computation (state.py)
works on, so the state is a pure function of (plan, entries).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

from lbmstats.statuses import STATUSES  # noqa: F401  (re-exported: the session's statuses)
from lbmstats.vocabulary import Correction, Mode


@dataclass(frozen=True)
class Plan:
    """What `lbmstats plan` fixed before the first rollout.

    codes: the blind codes, sorted (their order carries no information about the policies); which
        code is which policy is not in the session file at all (only a commitment to it), it is in
        the scientist's key file.
    schedule[b-1]: the codes of bundle b in the randomized run order.
    alpha: family-wise level; alpha_pair = alpha / (k(k-1)/2), the Bonferroni level of each pair's
        Lai test (under correction holm/shaffer: the starting level, raised as pairs are decided). boundary[n-1] = k*(n), the least number of discordant wins out of n that stops a
        pair's test (0: no stop possible at n), frozen at plan time so the decision rule of a
        session can never change after its first rollout.
    """

    task: str
    policies: tuple[str, ...]  # sorted names; which code is which is not part of the plan object
    codes: tuple[str, ...]
    n_max: int
    alpha: float
    alpha_pair: float
    mode: Mode
    condition: str
    milestones: tuple[str, ...]
    initial_conditions: tuple[str, ...]
    schedule: tuple[tuple[str, ...], ...]
    boundary: tuple[int, ...] = field(repr=False, compare=False)  # plain ints: no numpy (CLI start-up)
    c: float
    type_one_error: float
    created_at: str
    # integrity (store.py, integrity.py): the key that can unblind, the commitment to the mapping,
    # and the hash of the plan tables that starts the log's hash chain
    session_id: str = ""
    key_fingerprint: str = ""
    mapping_commitment: str = ""
    plan_hash: str = ""
    # family correction of the pairs' Lai tests (lbmstats.sequential_family); plans written before
    # it existed are Bonferroni
    correction: Correction = "bonferroni"

    @property
    def k(self) -> int:
        return len(self.codes)

    @property
    def pairs(self) -> list[tuple[str, str]]:
        """All unordered pairs of codes, in sorted order."""
        return list(combinations(self.codes, 2))

    @property
    def n_milestones(self) -> int:
        return len(self.milestones)


@dataclass(frozen=True)
class Entry:
    """One row of the append-only log.

    kind "outcome": a rollout's result; status ok (success + milestone answers) or
        infra_failure / invalid (the rollout does not count and is re-run for the same slot).
    kind "undo": retracts the entry `target`; the retracted row stays in the log.
    kind "unblind": the mapping was revealed with the session's key; `note` holds its JSON detail
        (output, rows, key_fingerprint, countersign).
    after_stop: recorded with --continue-after-stop once every pair was decided.
    """

    id: int
    kind: str
    bundle: int | None
    code: str | None
    status: str | None
    success: bool | None
    milestones: tuple[bool, ...] | None
    target: int | None
    evaluator: str
    station: str
    recorded_at: str
    started_at: str | None
    duration_s: float | None
    after_stop: bool
    note: str | None
