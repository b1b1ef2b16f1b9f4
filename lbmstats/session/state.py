"""The state of a session as a pure function of its plan and its append-only log.

Rules (docs/session-format.md states them for operators and auditors):

* An entry is active unless a later "undo" entry retracts it.
* A slot (bundle, code) is done when it has an active outcome with status ok. An infra_failure or
  invalid outcome leaves the slot open: the rollout is re-run and re-recorded for the same slot,
  the failed row stays in the log (and in the export, with its status, outside the statistics).
* A bundle is complete when all its k slots are done. The sequential tests use the complete
  bundles 1..m of the longest complete prefix, in bundle order, so the sequence of paired
  observations never changes once observed (a later bundle completed before an earlier one waits).
* Every unordered pair of codes has one Lai test. Under the plan's correction "bonferroni" each is
  at the level alpha/(k(k-1)/2) with the boundary frozen in the plan; it stops at the first bundle
  whose discordant win count reaches the boundary, and stays decided. Under "holm" / "shaffer"
  (lbmstats.sequential_family, the same runner `lbmstats compare` uses) the pairs start at that
  level and boundary, and a decided pair's level passes to the undecided pairs, whose exactly
  calibrated boundaries at the larger level are re-checked over their whole path after each
  bundle. The session is stopped when every pair is decided, and finished when stopped or when all
  n_max bundles are complete.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from lbmstats.multiplicity import bonferroni_level
from lbmstats.session.errors import SessionError
from lbmstats.session.model import Entry, Plan
from lbmstats.stopping_rule import first_crossing, outcome_list
from lbmstats.vocabulary import A_BETTER, B_BETTER, UNDECIDED, Decision

# No numpy here: `lbmstats status` and `record` replay the log on every call, and importing numpy
# would be most of their start-up. Sessions under holm / shaffer import it (sequential_family).


@dataclass(frozen=True)
class PairOutcome:
    """The sequential test of one pair of blind codes on the first `n_pairs` counted bundles."""

    decision: Decision
    stopped_at: int | None  # bundle (1-based, within the counted prefix) at which it stopped
    n_pairs: int  # paired observations used: stopped_at if decided, else all available
    n_discordant: int
    wins_a: int
    wins_b: int


def sequential_pair_test(xa: Sequence[bool] | Any, xb: Sequence[bool] | Any, boundary: Sequence[int] | Any) -> PairOutcome:
    """Lai's paired test with a given boundary, on the paired successes xa, xb (in order).

    Pair i is discordant when xa[i] != xb[i]; after the n-th discordant pair with w wins for one
    side, the test stops for that side when boundary[n-1] > 0 and w >= boundary[n-1]. Concordant
    pairs use budget but cannot stop the test (the state does not move). The rule is
    `lbmstats.stopping_rule.first_crossing`, the one LaiTest.run uses.

    Parameters
    ----------
    xa, xb : array_like of bool
        Success of policy a and of policy b in each bundle, in bundle order.
    boundary : sequence of int
        k*(n) per discordant count n = 1, 2, ...: the wins one side needs to be declared better
        (0: no stop possible at that n), calibrated for the pair's level.

    Returns
    -------
    PairOutcome
        The decision ("a>b", "b>a" or "undecided"), the bundle it stopped at, the paired
        observations used, and the discordant count and wins at that point.
    """
    xa, xb = outcome_list(xa, "xa"), outcome_list(xb, "xb")
    if len(xa) == 0:
        return PairOutcome(UNDECIDED, None, 0, 0, 0, 0)
    t, decision, nd, wa = first_crossing(xa, xb, boundary)
    if t is None:
        return PairOutcome(UNDECIDED, None, len(xa), nd, wa, nd - wa)
    return PairOutcome("a>b" if decision == A_BETTER else "b>a", t + 1, t + 1, nd, wa, nd - wa)


def wins_needed(n: int, wins: int, remaining: int, boundary: Sequence[int]) -> int | None:
    """Fewest further discordant wins in a row that would let a side with `wins` of `n` stop.

    Parameters
    ----------
    n : int
        Discordant pairs so far.
    wins : int
        That side's wins among them.
    remaining : int
        Bundles left in the budget (each can add at most one discordant win).
    boundary : sequence of int
        The pair's boundary k*(n) (see `sequential_pair_test`).

    Returns
    -------
    int or None
        The number of wins, or None when no run of wins within the remaining bundles reaches the
        boundary (that side can no longer be declared better).
    """
    for j in range(1, remaining + 1):  # after j more wins in a row: n + j discordant pairs
        k = int(boundary[n + j - 1])
        if k > 0 and wins + j >= k:
            return j
    return None


@dataclass(frozen=True)
class PairState:
    """What the operator sees for one pair (codes a < b): the test outcome and its distance to stop.

    boundary_now: k*(n) at the current discordant count n (0: none at this n), of the pair's
        current boundary (the one it was decided with, or its current level's).
    need_a / need_b: discordant wins in a row that side still needs to stop (None: out of reach
        within the budget; both None for a decided pair).
    """

    a: str
    b: str
    outcome: PairOutcome
    boundary_now: int
    need_a: int | None
    need_b: int | None
    alpha: float | None = None  # the pair's current level (decided: the level it was decided at)

    @property
    def decided(self) -> bool:
        return self.outcome.decision != UNDECIDED

    @property
    def winner(self) -> str | None:
        return {A_BETTER: self.a, B_BETTER: self.b}.get(self.outcome.decision)

    @property
    def loser(self) -> str | None:
        return {A_BETTER: self.b, B_BETTER: self.a}.get(self.outcome.decision)


@dataclass(frozen=True)
class CodeSummary:
    """Outcomes of one blind code over the counted bundles (ok rollouts only)."""

    code: str
    n: int
    successes: int
    task_completion: float | None  # mean fraction of milestones reached, when a rubric exists


@dataclass(frozen=True)
class Slot:
    bundle: int
    position: int  # 1-based place in the bundle's run order
    code: str


@dataclass(frozen=True)
class SessionState:
    plan: Plan
    entries: tuple[Entry, ...]
    active: tuple[Entry, ...]  # active outcome entries, in log order
    done: dict[tuple[int, str], Entry]  # slot -> its active ok outcome
    complete: frozenset[int]
    counted: int  # m: bundles 1..m are complete and enter the tests
    pairs: tuple[PairState, ...]
    summaries: tuple[CodeSummary, ...]

    @property
    def stopped(self) -> bool:
        return all(p.decided for p in self.pairs)

    @property
    def stop_bundle(self) -> int | None:
        """The bundle after which the last pair was decided (None while any pair is undecided)."""
        if not self.stopped:
            return None
        return max(p.outcome.stopped_at for p in self.pairs if p.outcome.stopped_at is not None)

    @property
    def budget_spent(self) -> bool:
        return self.counted >= self.plan.n_max

    @property
    def finished(self) -> bool:
        return self.stopped or self.budget_spent

    @property
    def undecidable(self) -> bool:
        """True when no undecided pair can still be decided within the budget."""
        return not self.stopped and all(p.decided or (p.need_a is None and p.need_b is None)
                                        for p in self.pairs)

    def slot_open(self, bundle: int, code: str) -> bool:
        """Whether the slot still needs an ok outcome.

        Parameters
        ----------
        bundle : int
            The bundle (1-based).
        code : str
            The blind code.

        Returns
        -------
        bool
            True unless the slot has an active outcome with status ok.
        """
        return (bundle, code) not in self.done

    def next_slot(self) -> Slot | None:
        """The first open slot in (bundle, run order), i.e. the rollout the operator runs next."""
        for b in range(1, self.plan.n_max + 1):
            if b in self.complete:
                continue
            for pos, code in enumerate(self.plan.schedule[b - 1], start=1):
                if (b, code) not in self.done:
                    return Slot(b, pos, code)
        return None

    def attempts(self, bundle: int, code: str) -> list[Entry]:
        """Active outcomes of one slot (failed attempts, then possibly the ok one), in log order.

        Parameters
        ----------
        bundle : int
            The bundle (1-based).
        code : str
            The blind code.

        Returns
        -------
        list of Entry
            The slot's active outcome entries.
        """
        return [e for e in self.active if e.bundle == bundle and e.code == code]

    def separated_pairs(self) -> list[tuple[str, str]]:
        """The pairs of blind codes whose test has decided, (a, b) with a < b in plan order."""
        return [(p.a, p.b) for p in self.pairs if p.decided]

    def letters(self) -> dict[str, str]:
        """Compact letter display of the blind codes (codes sharing a letter: not separated)."""
        from lbmstats.cld import compact_letters

        means = [s.successes / s.n if s.n else 0.0 for s in self.summaries]
        return compact_letters(list(self.plan.codes), means, self.separated_pairs())


def active_outcomes(entries: tuple[Entry, ...] | list[Entry]) -> list[Entry]:
    """The outcome entries that no later undo entry retracts, in log order.

    Parameters
    ----------
    entries : tuple or list of Entry
        The log.

    Returns
    -------
    list of Entry
        The active outcome entries.
    """
    undone = {e.target for e in entries if e.kind == "undo"}
    return [e for e in entries if e.kind == "outcome" and e.id not in undone]


@dataclass(frozen=True)
class PairRun:
    """One pair's test under the plan's correction: its outcome and the level and boundary it ran at."""

    outcome: PairOutcome
    alpha: float  # the pair's level (decided: the level it was decided at; undecided: its level now)
    boundary: tuple[int, ...]  # k*(n), n = 1..n_max, at that level


def family_outcomes(plan: Plan, columns: dict[str, list[bool]]) -> list[PairRun]:
    """Every pair's test on the counted bundles, under the plan's correction.

    Under "bonferroni" each pair runs Lai's rule (`sequential_pair_test`) against the boundary frozen
    in the plan, at the level alpha/m, exactly what lbmstats.sequential_family.run_family gives with
    that one-level ladder (the tests check that they agree). Under "holm" / "shaffer" the runner is
    run_family (the one compare uses); its first level's boundary must be the one frozen in the
    plan, or the session refuses to continue.

    Parameters
    ----------
    plan : Plan
        The session's plan (codes, pairs, alpha, correction, mode, frozen boundary).
    columns : dict of str to list of bool
        Code -> its successes in the m counted bundles, in bundle order.

    Returns
    -------
    list of PairRun
        One per plan pair, in plan order: the outcome (decision, stopping bundle, counts), and the
        level and boundary it was decided with (undecided: its current ones).

    Raises
    ------
    SessionError
        The plan's frozen boundary differs from this version's calibration.
    """
    m = len(plan.pairs)
    if plan.correction == "bonferroni":  # exactly the frozen boundary, as sessions always did
        level = bonferroni_level(plan.alpha, m)
        return [PairRun(sequential_pair_test(columns[a], columns[b], plan.boundary), level, plan.boundary)
                for a, b in plan.pairs]
    import numpy as np

    from lbmstats.sequential_family import ladder, run_family

    lad = ladder(plan.n_max, plan.alpha, m, plan.correction, plan.mode)
    if not np.array_equal(lad.boundaries[0], plan.boundary):
        raise SessionError("the boundary frozen in the plan differs from the calibration of this lbmstats "
                           "version; analyse the session with the version that planned it")
    col = {c: j for j, c in enumerate(plan.codes)}
    paths = [(np.asarray(columns[a], dtype=bool), np.asarray(columns[b], dtype=bool)) for a, b in plan.pairs]
    idx = [(col[a], col[b]) for a, b in plan.pairs]
    out = run_family(paths, plan.n_max, plan.alpha, plan.correction, plan.mode, k=plan.k, pairs=idx,
                     ladders=[lad] * m)
    return [PairRun(PairOutcome(o.decision, o.stopped_at, o.n_pairs, o.n_discordant, o.wins_a, o.wins_b),
                    o.alpha, tuple(int(v) for v in o.boundary.tolist())) for o in out]


def success_columns(codes: Sequence[str], done: Mapping[tuple[int, str], Entry], counted: int) -> dict[str, list[bool]]:
    """Per code, its successes in the counted bundles 1..counted, in bundle order.

    Parameters
    ----------
    codes : sequence of str
        The session's blind codes.
    done : mapping of (bundle, code) to Entry
        The active ok outcomes, one per slot.
    counted : int
        How many leading bundles are complete (every code has an outcome in each).

    Returns
    -------
    dict of str to list of bool
        Code -> whether its rollout in bundle b succeeded, at index b - 1.
    """
    columns = {c: [False] * counted for c in codes}
    for (b, c), e in done.items():
        if b <= counted:
            columns[c][b - 1] = bool(e.success)
    return columns


def compute_state(plan: Plan, entries: list[Entry] | tuple[Entry, ...]) -> SessionState:
    """Replay the log against the plan (see the module docstring for the rules).

    Parameters
    ----------
    plan : Plan
        The session's plan.
    entries : list or tuple of Entry
        The whole append-only log, in order.

    Returns
    -------
    SessionState
        Done slots, complete bundles, the counted prefix m, every pair's test state and each code's
        summary over the counted bundles.
    """
    entries = tuple(entries)
    active = active_outcomes(entries)
    done: dict[tuple[int, str], Entry] = {}
    for e in active:
        if e.status == "ok":
            assert e.bundle is not None and e.code is not None  # an outcome names its slot
            done[(e.bundle, e.code)] = e
    per_bundle: dict[int, int] = {}
    for (b, _c) in done:
        per_bundle[b] = per_bundle.get(b, 0) + 1
    complete = frozenset(b for b, cnt in per_bundle.items() if cnt == plan.k)
    m = 0
    while m + 1 in complete:
        m += 1

    columns = success_columns(plan.codes, done, m)

    remaining = plan.n_max - m
    pairs = []
    for (code_a, code_b), run in zip(plan.pairs, family_outcomes(plan, columns)):
        out, bnd = run.outcome, run.boundary
        n = out.n_discordant
        now = int(bnd[n - 1]) if n > 0 else 0
        if out.decision == UNDECIDED:
            need_a = wins_needed(n, out.wins_a, remaining, bnd)
            need_b = wins_needed(n, out.wins_b, remaining, bnd)
        else:
            need_a = need_b = None
        pairs.append(PairState(code_a, code_b, out, now, need_a, need_b, run.alpha))

    summaries = []
    for c in plan.codes:
        s = sum(columns[c])
        tc = None
        if plan.n_milestones and m:
            # mean fraction of milestones reached: one exact division of the integer total
            reached = sum(sum(done[(bb, c)].milestones or ()) for bb in range(1, m + 1))
            tc = reached / (plan.n_milestones * m)
        summaries.append(CodeSummary(c, m, s, tc))
    return SessionState(plan, entries, tuple(active), done, complete, m, tuple(pairs), tuple(summaries))
