"""The session's decision rule equals LaiTest on the same pairs; the replay rules of state.py."""

from __future__ import annotations

import numpy as np
import pytest
from session_testutil import make_session

from lbmstats.lai import LaiTest
from lbmstats.session.state import compute_state, sequential_pair_test, wins_needed


@pytest.mark.parametrize("n_max,alpha", [(30, 0.05), (60, 0.05 / 3), (200, 0.005)])
def test_pair_test_equals_laitest_run(n_max, alpha):
    test = LaiTest(n_max, alpha)
    rng = np.random.default_rng(11)
    decided = 0
    for _ in range(300):
        pa, pb = rng.uniform(0, 1, 2)
        m = int(rng.integers(0, n_max + 1))
        xa, xb = rng.random(m) < pa, rng.random(m) < pb
        got = sequential_pair_test(xa, xb, test.boundary)
        ref = test.run(xa, xb)
        assert got.decision == ref.decision
        if ref.decision != "undecided":
            decided += 1
            assert got.stopped_at == ref.stopped_at
        assert (got.n_discordant, got.wins_a, got.wins_b) == (ref.n_discordant, ref.wins_a, ref.wins_b)
    assert decided > 20  # the comparison exercised stopping, not only "undecided"


def test_wins_needed_is_the_least_run_that_stops():
    n_max = 40
    b = LaiTest(n_max, 0.05).boundary
    for n in range(0, 25):
        for w in range(0, n + 1):
            remaining = n_max - 25
            j = wins_needed(n, w, remaining, b)
            # brute force: append j discordant wins and check where the boundary is first met
            runs = [r for r in range(1, remaining + 1) if b[n + r - 1] > 0 and w + r >= b[n + r - 1]]
            assert j == (runs[0] if runs else None)


def _record_bundles(store, xs: dict[str, list[bool]], upto: int | None = None, **kw):
    """Record bundles 1..len in run order; xs maps code -> outcomes per bundle."""
    n = len(next(iter(xs.values())))
    states = []
    for b in range(1, (upto or n) + 1):
        for code in store.plan.schedule[b - 1]:
            _, _, st = store.record(b, code, success=xs[code][b - 1], **kw)
        states.append(st)
    return states


def test_session_decisions_equal_laitest_on_the_same_pairs(tmp_path):
    store = make_session(tmp_path / "s.lbms", policies=("A", "B", "C", "D"), n_max=40, seed=3)
    plan = store.plan
    rng = np.random.default_rng(5)
    rates = dict(zip(plan.codes, (0.15, 0.5, 0.55, 0.95)))
    xs = {c: list(rng.random(40) < p) for c, p in rates.items()}
    ref_test = LaiTest(40, 0.05 / 6)
    assert np.array_equal(plan.boundary, ref_test.boundary)
    ref = {(a, b): ref_test.run(xs[a], xs[b]) for a, b in plan.pairs}
    expected_stop = (max(r.stopped_at for r in ref.values())
                     if all(r.decision != "undecided" for r in ref.values()) else None)
    states = _record_bundles(store, xs, continue_after_stop=True)
    for m, st in enumerate(states, start=1):
        assert st.counted == m
        for p in st.pairs:
            r = LaiTest(40, 0.05 / 6).run(xs[p.a][:m], xs[p.b][:m])
            assert p.outcome.decision == r.decision
            if r.decision != "undecided":
                assert p.outcome.stopped_at == r.stopped_at
        # the session stops exactly at the bundle where the last pair's test stops
        assert st.stopped == (expected_stop is not None and m >= expected_stop)
    final = states[-1]
    assert final.stop_bundle == expected_stop
    assert any(p.decided for p in final.pairs)


def test_only_the_complete_prefix_enters_the_tests(tmp_path):
    store = make_session(tmp_path / "s.lbms", policies=("A", "B"), n_max=10)
    c1, c2 = store.plan.codes
    store.record(1, c1, success=True)
    store.record(1, c2, success=False)
    store.record(3, c1, success=True)  # bundle 3 complete before bundle 2
    _, _, st = store.record(3, c2, success=False)
    assert st.complete == {1, 3} and st.counted == 1
    assert st.pairs[0].outcome.n_pairs == 1
    assert st.next_slot().bundle == 2
    store.record(2, c1, success=True)
    _, _, st = store.record(2, c2, success=False)
    assert st.counted == 3 and st.pairs[0].outcome.n_discordant == 3


def test_failed_rollouts_are_rerun_and_undo_retracts(tmp_path):
    store = make_session(tmp_path / "s.lbms", policies=("A", "B"), n_max=10)
    first, second = store.plan.schedule[0]
    e1, _, st = store.record(1, first, status="infra_failure")
    assert st.slot_open(1, first) and st.next_slot().code == first
    e2, _, st = store.record(1, first, success=True)
    assert not st.slot_open(1, first)
    assert [e.status for e in st.attempts(1, first)] == ["infra_failure", "ok"]
    undo, target, st = store.undo_last()
    assert target.id == e2.id and st.slot_open(1, first)
    # the undone entry stays in the log, retracted
    assert [e.id for e in store.entries()] == [e1.id, e2.id, undo.id]
    assert st.next_slot().code == first
    e3, _, st = store.record(1, first, success=False)
    assert st.done[(1, first)].id == e3.id


def test_state_is_a_pure_replay_of_the_log(tmp_path):
    store = make_session(tmp_path / "s.lbms", policies=("A", "B", "C"), n_max=15, seed=1)
    rng = np.random.default_rng(2)
    xs = {c: list(rng.random(15) < 0.5) for c in store.plan.codes}
    _record_bundles(store, xs, upto=6)
    store.undo_last()
    a = store.state()
    b = compute_state(store.plan, store.entries())
    assert a.counted == b.counted == 5
    assert [p.outcome for p in a.pairs] == [p.outcome for p in b.pairs]


def _reference_state(plan, ops):
    """Naive replay written independently of state.py: a list of slot histories per (bundle, code)."""
    history: dict[tuple[int, str], list[tuple[int, str, bool | None]]] = {}
    log: list[tuple[int, tuple[int, str]]] = []  # (entry id, slot) of active outcomes, in order
    for eid, op in ops:
        if op[0] == "undo":
            target = op[1]
            slot = next(s for i, s in log if i == target)
            history[slot] = [h for h in history[slot] if h[0] != target]
            log = [(i, s) for i, s in log if i != target]
        else:
            _, b, c, status, success = op
            history.setdefault((b, c), []).append((eid, status, success))
            log.append((eid, (b, c)))
    ok = {s: [h for h in hs if h[1] == "ok"] for s, hs in history.items()}
    ok = {s: v[0][2] for s, v in ok.items() if v}
    m = 0
    while all((m + 1, c) in ok for c in plan.codes) and m < plan.n_max:
        m += 1
    return ok, m


def test_random_logs_replay_like_a_naive_reference(tmp_path):
    """Seeded random sequences of outcomes, failures and undos: same slots, prefix and decisions."""
    rng = np.random.default_rng(77)
    store = make_session(tmp_path / "s.lbms", policies=("A", "B", "C"), n_max=12, seed=6)
    plan = store.plan
    ops = []
    for _ in range(400):
        state = store.state()
        r = rng.random()
        if r < 0.1 and state.active:
            undo, target, _ = store.undo_last()
            ops.append((undo.id, ("undo", target.id)))
            continue
        b = int(rng.integers(1, min(plan.n_max, state.counted + 3) + 1))
        c = plan.codes[int(rng.integers(plan.k))]
        if not state.slot_open(b, c):
            continue
        status = "ok" if r < 0.85 else str(rng.choice(["infra_failure", "invalid"]))
        success = bool(rng.random() < (0.2, 0.5, 0.9)[plan.codes.index(c)]) if status == "ok" else None
        e, _, _ = store.record(b, c, status=status, success=success, continue_after_stop=True)
        ops.append((e.id, ("outcome", b, c, status, success)))
    state = store.state()
    ok, m = _reference_state(plan, ops)
    assert {s: e.success for s, e in state.done.items()} == ok
    assert state.counted == m and m >= 5
    test = LaiTest(plan.n_max, plan.alpha_pair)
    for p in state.pairs:
        ref = test.run([ok[(b, p.a)] for b in range(1, m + 1)], [ok[(b, p.b)] for b in range(1, m + 1)])
        assert p.outcome.decision == ref.decision


def test_status_says_the_evaluation_may_stop_when_no_pair_can_be_decided(tmp_path):
    """Two bundles left and every undecided pair needs more discordant wins than that: status says
    plainly that stopping now changes no decision; before that it does not say so."""
    from session_testutil import make_session, run_cli

    from lbmstats.session.display import undecidable_line

    path = tmp_path / "s.lbms"
    store = make_session(path, policies=("A", "B"), n_max=6)
    with store:
        state = store.state()
        first = next((n for n, k in enumerate(state.plan.boundary, start=1) if k > 0), None)
        assert first is not None and first > 2  # more discordant outcomes are needed than 2 bundles give
        assert not state.undecidable and "may stop now" not in run_cli("status", path).out
        for b in range(1, 5):  # four concordant bundles: nothing moves, two bundles left
            for code in state.plan.schedule[b - 1]:
                store.record(b, code, "ok", success=True, evaluator="t")
        state = store.state()
    assert state.counted == 4 and not state.stopped
    assert all(p.need_a is None and p.need_b is None for p in state.pairs) and state.undecidable
    r = run_cli("status", path)
    assert r.code == 0 and "the evaluation may stop now" in " ".join(r.out.split())
    assert "2 remaining bundle(s)" in undecidable_line(state)


def test_bonferroni_sessions_run_the_family_runner_s_rule(tmp_path):
    """Under Bonferroni the state tests each pair with Lai's rule on the frozen boundary, without
    numpy; it must give exactly what sequential_family.run_family gives with that one-level ladder
    (decision, stopping bundle, counts, level and boundary), on random paths of every length."""
    from lbmstats.sequential_family import Ladder, run_family
    from lbmstats.session.state import family_outcomes

    plan = make_session(tmp_path / "s.lbms", policies=("A", "B", "C", "D"), n_max=40, seed=3).plan
    assert plan.correction == "bonferroni"
    m = len(plan.pairs)
    lad = Ladder.frozen(plan.boundary, plan.alpha, m, plan.mode, "independent", plan.type_one_error)
    col = {c: j for j, c in enumerate(plan.codes)}
    rng = np.random.default_rng(17)
    decided = 0
    for _ in range(150):
        rates = rng.uniform(0, 1, plan.k)
        n = int(rng.integers(0, plan.n_max + 1))
        x = rng.random((n, plan.k)) < rates
        columns = {c: [bool(v) for v in x[:, col[c]]] for c in plan.codes}
        got = family_outcomes(plan, columns)
        ref = run_family([(x[:, col[a]], x[:, col[b]]) for a, b in plan.pairs], plan.n_max, plan.alpha,
                         "bonferroni", plan.mode, k=plan.k, pairs=[(col[a], col[b]) for a, b in plan.pairs],
                         ladders=[lad] * m)
        for g, r in zip(got, ref, strict=True):
            o = g.outcome
            assert (o.decision, o.stopped_at, o.n_pairs, o.n_discordant, o.wins_a, o.wins_b) == \
                (r.decision, r.stopped_at, r.n_pairs, r.n_discordant, r.wins_a, r.wins_b)
            assert g.alpha == r.alpha and g.boundary == tuple(r.boundary.tolist())
            decided += o.decision != "undecided"
    assert decided > 100  # stopping was exercised, not only "undecided"
