"""The statuses of a rollout, written once (stdlib only, so the session CLI starts without pandas).

- ``ok``: the rollout was scored; only ok rows enter the statistics.
- ``infra_failure``: the rollout failed for the infrastructure (robot fault, a crashed simulation).
- ``invalid``: the rollout does not count for another reason (wrong setup, interrupted).
The non-ok rows are counted and reported (docs/schema.md); a session re-runs their slot.

The rollout table (:mod:`lbmstats.schema`, docs/schema.md), the session's records
(:mod:`lbmstats.session.model`) and the SQL CHECK of the session log (:mod:`lbmstats.session.store`)
all take them from here.
"""

from __future__ import annotations

__all__ = ["STATUSES", "describe_statuses"]

STATUSES: tuple[str, ...] = ("ok", "infra_failure", "invalid")


def describe_statuses() -> str:
    """The statuses as prose: 'ok, infra_failure or invalid'."""
    return ", ".join(STATUSES[:-1]) + " or " + STATUSES[-1]
