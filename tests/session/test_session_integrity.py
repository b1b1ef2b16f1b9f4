"""Blinding against the operator and the self-verifying log: the attacks of issue 10, each detected.

Every tampering below is done the way an operator holding the session file could: with the
sqlite3 module, dropping the triggers where they are in the way. Each must be refused by every
command with one line that names the first bad entry (or the plan). Where an attacker also
recomputes the unkeyed hash chain (the algorithm is public), the operator-side checks cannot tell,
and the tests show that the scientist's key still does (plan hash in the key, countersignatures).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import sqlite3
import stat
from pathlib import Path

import pandas as pd
import pytest
from session_testutil import key_path, make_session, mapping_of, run_cli

from lbmstats.session import integrity
from lbmstats.session.errors import SessionError
from lbmstats.session.keyfile import load_key
from lbmstats.session.plan import make_plan
from lbmstats.session.store import SessionStore


def _one_line_error(r) -> str:
    assert r.code == 2, (r.out, r.err)
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lbmstats: error: "), r.err
    assert "Traceback" not in r.err + r.out
    return lines[0]


def _session(tmp_path, bundles: int = 4, n_max: int = 12, **kw) -> Path:
    """A 2-policy session with `bundles` complete bundles in which one code always wins."""
    p = tmp_path / "s.lbms"
    store = make_session(p, policies=("A", "B"), n_max=n_max, seed=3, **kw)
    good = store.plan.codes[0]
    for b in range(1, bundles + 1):
        for c in store.plan.schedule[b - 1]:
            store.record(b, c, success=c == good)
    store.close()
    return p


def _sql(path: Path, *statements: str, params=()) -> None:
    con = sqlite3.connect(path, isolation_level=None)
    try:
        for s in statements:
            con.execute(s, params) if params and "?" in s else con.execute(s)
    finally:
        con.close()


def _all_commands_refuse(path: Path, message: str) -> None:
    """status, record, sequential and unblind each refuse with one line containing `message`."""
    before = path.read_bytes()
    for args in (["status", path], ["status", path, "--format", "json"],
                 ["record", path, "--bundle", "9", "--code", "ZZ", "--success", "yes"],
                 ["record", path, "--undo"], ["sequential", path],
                 ["unblind", path, "--key", key_path(path), "-o", path.parent / "x.parquet", "--force"]):
        line = _one_line_error(run_cli(*args))
        assert message in line, line
    assert not (path.parent / "x.parquet").exists()
    assert path.read_bytes() == before  # nothing written


def _recompute_chain(path: Path) -> None:
    """What a deliberate operator can do: re-hash every entry (and the plan) after an edit."""
    from lbmstats.session.store import _plan_parts

    con = sqlite3.connect(path, isolation_level=None)
    try:
        for t in ("entries_append_only_u",):
            con.execute(f"DROP TRIGGER IF EXISTS {t}")
        for t in ("meta_frozen_u",):
            con.execute(f"DROP TRIGGER IF EXISTS {t}")
        head = integrity.plan_hash(_plan_parts(con))
        con.execute("UPDATE meta SET value = ? WHERE key = 'plan_hash'", (head,))
        rows = con.execute("SELECT id, kind, bundle, code, status, success, milestones, target, evaluator, "
                           "station, recorded_at, started_at, duration_s, after_stop, note FROM entries "
                           "ORDER BY id").fetchall()
        for r in rows:
            head = integrity.entry_hash(head, r)
            con.execute("UPDATE entries SET hash = ? WHERE id = ?", (head, r[0]))
    finally:
        con.close()


def test_untouched_session_verifies(tmp_path):
    p = _session(tmp_path)
    r = run_cli("status", p, "--format", "json")
    assert r.code == 0, r.err
    log = json.loads(r.out)["log"]
    store = SessionStore(p)
    assert log["verified"] and log["entries"] == 8 and log["head_entry"] == 8
    assert log["head"] == store.head()[1] == store._hashes[-1]
    assert "hash chain verified" in run_cli("status", p).out


def test_edited_entry_with_the_trigger_dropped_is_detected(tmp_path):
    p = _session(tmp_path)
    _sql(p, "DROP TRIGGER entries_append_only_u", "UPDATE entries SET success = 1 - success WHERE id = 3")
    _all_commands_refuse(p, "the session log is broken at entry #3")


def test_edit_with_the_entry_hash_recomputed_breaks_at_the_next_entry(tmp_path):
    p = _session(tmp_path)
    con = sqlite3.connect(p, isolation_level=None)
    con.execute("DROP TRIGGER entries_append_only_u")
    row = list(con.execute("SELECT id, kind, bundle, code, status, success, milestones, target, evaluator, "
                           "station, recorded_at, started_at, duration_s, after_stop, note FROM entries "
                           "WHERE id = 5").fetchone())
    prev = con.execute("SELECT hash FROM entries WHERE id = 4").fetchone()[0]
    row[5] = 1 - row[5]
    con.execute("UPDATE entries SET success = ?, hash = ? WHERE id = 5", (row[5], integrity.entry_hash(prev, row)))
    con.close()
    _all_commands_refuse(p, "the session log is broken at entry #6")


def test_forged_back_dated_entry_is_detected(tmp_path):
    p = _session(tmp_path)
    con = sqlite3.connect(p, isolation_level=None)
    first = con.execute("SELECT recorded_at, hash, code FROM entries WHERE id = 1").fetchone()
    # an extra outcome for the next bundle, dated before the first entry, with a copied hash
    con.execute("INSERT INTO entries (kind, bundle, code, status, success, evaluator, station, recorded_at, "
                "after_stop, hash) VALUES ('outcome', 5, ?, 'ok', 1, 'x', 'x', ?, 0, ?)",
                (first[2], "2020-01-01T00:00:00+00:00", first[1]))
    con.close()
    _all_commands_refuse(p, "the session log is broken at entry #9")


def test_deleted_entries_are_detected(tmp_path):
    p = _session(tmp_path)
    _sql(p, "DROP TRIGGER entries_append_only_d", "DELETE FROM entries WHERE id = 4")
    _all_commands_refuse(p, "the session log is broken at entry #5")
    q = _session(tmp_path / "q")
    _sql(q, "DROP TRIGGER entries_append_only_d", "DELETE FROM entries WHERE id >= 7")  # the newest ones
    _all_commands_refuse(q, "the session log is broken at entry #7: entries up to #8 were written")


def test_rewritten_boundary_is_refused_and_status_reports_no_decision(tmp_path):
    p = _session(tmp_path)
    st = json.loads(run_cli("status", p, "--format", "json").out)
    assert not st["stopped"]  # 4 of 4 discordant wins: not enough at this budget
    _sql(p, "DROP TRIGGER plan_frozen_u",
         "UPDATE plan SET value = '[1,1,1,1,1,1,1,1,1,1,1,1]' WHERE key = 'boundary'")
    _all_commands_refuse(p, "the session plan was changed after `lbmstats plan` created it")


@pytest.mark.parametrize("statements", [
    # the codes table replaced by other codes (the schedule follows)
    ["DROP TRIGGER codes_frozen_d", "DROP TRIGGER codes_frozen_i", "DROP TRIGGER schedule_frozen_u",
     "PRAGMA foreign_keys = OFF", "DELETE FROM codes", "INSERT INTO codes VALUES ('Q7'), ('R8')"],
    # two codes of a bundle's run order swapped
    ["DROP TRIGGER schedule_frozen_u",
     "UPDATE schedule SET position = 3 - position WHERE bundle = 5"],
    # the commitment to the mapping replaced
    ["DROP TRIGGER plan_frozen_u", "UPDATE plan SET value = '\"00\"' WHERE key = 'mapping_commitment'"],
])
def test_swapped_codes_or_run_orders_are_refused(tmp_path, statements):
    p = _session(tmp_path)
    con = sqlite3.connect(p, isolation_level=None)
    for s in statements:
        if "position = 3 - position" in s:  # two-step swap (the primary key forbids a direct one)
            con.execute("UPDATE schedule SET position = position + 10 WHERE bundle = 5")
            con.execute("UPDATE schedule SET position = 13 - position WHERE bundle = 5")
        else:
            con.execute(s)
    con.close()
    _all_commands_refuse(p, "the session plan was changed")


def test_a_recomputed_chain_passes_operator_checks_but_not_the_key(tmp_path):
    """Honest limit: with the hashes recomputed, status cannot tell; unblind with the key can."""
    p = _session(tmp_path)
    _sql(p, "DROP TRIGGER plan_frozen_u", "UPDATE plan SET value = '[1,1,1,1,1,1,1,1,1,1,1,1]' WHERE key = 'boundary'")
    _recompute_chain(p)
    assert run_cli("status", p).code == 0  # the unkeyed chain is consistent again
    line = _one_line_error(run_cli("unblind", p, "--key", key_path(p), "-o", tmp_path / "r.parquet", "--force"))
    assert "the plan is not the one this key was made with" in line
    assert not (tmp_path / "r.parquet").exists()


@pytest.mark.parametrize("boundary", ["[-1,-1,-1,-1,-1,-1,-1,-1,-1,-1,-1,-1]", "[2,1,1,1,1,1,1,1,1,1,1,1]",
                                      "[1.0,1,1,1,1,1,1,1,1,1,1,1]", "[true,1,1,1,1,1,1,1,1,1,1,1]",
                                      "[9223372036854775808,1,1,1,1,1,1,1,1,1,1,1]"])
def test_an_impossible_boundary_is_refused_even_with_a_recomputed_chain(tmp_path, boundary):
    """k*(n) is a count of wins out of n discordant pairs: outside 0..n no calibration wrote it."""
    p = _session(tmp_path)
    _sql(p, "DROP TRIGGER plan_frozen_u", f"UPDATE plan SET value = '{boundary}' WHERE key = 'boundary'")
    _recompute_chain(p)
    line = _one_line_error(run_cli("status", p))
    assert "boundary is not a list of win counts k(n) with 0 <= k(n) <= n" in line


def test_rewrite_before_an_unblinding_is_caught_by_its_countersignature(tmp_path):
    p = _session(tmp_path)
    k = key_path(p)
    assert run_cli("unblind", p, "--key", k, "-o", tmp_path / "r1.parquet", "--force").code == 0
    _sql(p, "DROP TRIGGER entries_append_only_u", "UPDATE entries SET success = 1 - success WHERE id = 2")
    _recompute_chain(p)
    assert run_cli("status", p).code == 0
    line = _one_line_error(run_cli("unblind", p, "--key", k, "-o", tmp_path / "r2.parquet", "--force"))
    assert "broken at entry #9: the countersignature of this unblinding does not match" in line
    assert not (tmp_path / "r2.parquet").exists()


def test_session_file_holds_no_mapping_and_no_seed(tmp_path):
    p = _session(tmp_path, bundles=1)
    mapping = mapping_of(p)
    key = load_key(key_path(p))
    con = sqlite3.connect(p)
    tables = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
    dump = "\n".join(str(row) for t in tables for row in con.execute(f"SELECT * FROM {t}"))
    plan_keys = {r[0] for r in con.execute("SELECT key FROM plan")}
    con.close()
    assert "seed" not in plan_keys and "events" not in tables
    assert key.secret.hex() not in dump and key.secret.hex() not in p.read_bytes().hex()
    # policies appear only in the sorted list; no code -> policy pair anywhere
    for code, policy in mapping.items():
        assert json.dumps([code, policy]) not in dump and f"('{code}', '{policy}')" not in dump
    assert stat.S_IMODE(os.stat(key_path(p)).st_mode) == 0o600


def test_unblind_needs_the_right_and_untouched_key(tmp_path):
    p = _session(tmp_path)
    out = tmp_path / "r.parquet"
    assert "needs the scientist's key" in _one_line_error(run_cli("unblind", p, "-o", out, "--force"))
    other = tmp_path / "other.lbms"
    make_plan(other, ["A", "B"], "T", 12)
    assert "belongs to another session" in _one_line_error(
        run_cli("unblind", p, "--key", key_path(other), "-o", out, "--force"))
    # the key's mapping edited (the two policies swapped): the commitment catches it
    doc = json.loads(key_path(p).read_text())
    a, b = sorted(doc["mapping"])
    doc["mapping"][a], doc["mapping"][b] = doc["mapping"][b], doc["mapping"][a]
    bad = tmp_path / "edited.key"
    bad.write_text(json.dumps(doc))
    assert "does not match the commitment" in _one_line_error(
        run_cli("unblind", p, "--key", bad, "-o", out, "--force"))
    for content, msg in [("{}", "not an lbmstats session key"), ("not json", "not JSON")]:
        bad.write_text(content)
        assert msg in _one_line_error(run_cli("unblind", p, "--key", bad, "-o", out, "--force"))
    assert "no such key file" in _one_line_error(run_cli("unblind", p, "--key", tmp_path / "nope.key",
                                                         "-o", out, "--force"))
    assert not out.exists() and not SessionStore(p).unblinded()
    # a refused unblinding (not finished, no --force) logs nothing either
    _one_line_error(run_cli("unblind", p, "--key", key_path(p), "-o", out))
    assert not out.exists() and not SessionStore(p).unblinded()
    r = run_cli("unblind", p, "--key", key_path(p), "-o", out, "--force")
    assert r.code == 0, r.err
    st = SessionStore(p)
    (u,) = st.unblind_entries()
    detail = json.loads(u.note)
    assert detail["key_fingerprint"] == load_key(key_path(p)).fingerprint and detail["rows"] == 8
    assert json.loads(run_cli("status", p, "--format", "json").out)["unblinded"] is True
    df = pd.read_parquet(out)
    assert set(df["policy"]) == {"A", "B"} and (df["log_head"] == st.head()[1]).all()


def test_run_orders_can_be_recomputed_from_the_key(tmp_path):
    p = tmp_path / "s.lbms"
    make_plan(p, ["P1", "P2", "P3", "P4"], "T", 30)
    key = load_key(key_path(p))
    store = SessionStore(p)
    codes, orders = integrity.draw_codes_and_orders(key.secret, 4, 30)
    assert dict(zip(codes, key.policies)) == key.mapping
    assert tuple(map(tuple, orders)) == store.plan.schedule
    assert integrity.mapping_commitment(key.secret, key.session_id, key.mapping) == store.plan.mapping_commitment
    store.check_key(key)  # the same checks, as unblind runs them
    # a fixed secret gives the same codes and orders (the derivation is a pure function of it)
    q = tmp_path / "q.lbms"
    make_plan(q, ["P1", "P2", "P3", "P4"], "T", 30, secret=key.secret)
    assert SessionStore(q).plan.schedule == store.plan.schedule and mapping_of(q) == key.mapping


def test_older_format_is_refused_with_one_line(tmp_path):
    p = _session(tmp_path, bundles=0)
    _sql(p, "PRAGMA user_version = 1")
    line = _one_line_error(run_cli("status", p))
    assert "session format version 1 is older than this lbmstats supports (2" in line


def test_key_and_session_are_never_overwritten(tmp_path):
    p = _session(tmp_path, bundles=0)
    key_before = key_path(p).read_bytes()
    line = _one_line_error(run_cli("plan", "--policies", "A", "B", "--task", "T", "--bundles", "5",
                                   "-o", tmp_path / "new.lbms", "--key", key_path(p)))
    assert "already exists" in line and not (tmp_path / "new.lbms").exists()
    assert key_path(p).read_bytes() == key_before


def _racer(path: str, barrier, q) -> None:
    barrier.wait()
    try:
        make_plan(path, ["A", "B"], "T", 5)
        q.put("created")
    except SessionError as e:
        q.put("refused" if "already exists" in str(e) else f"other: {e}")


def test_racing_plans_create_exactly_one_session(tmp_path):
    n = 12
    ctx = mp.get_context("fork")
    barrier, q = ctx.Barrier(n), ctx.Queue()
    path = tmp_path / "race.lbms"
    procs = [ctx.Process(target=_racer, args=(str(path), barrier, q)) for _ in range(n)]
    for pr in procs:
        pr.start()
    results = sorted(q.get(timeout=120) for _ in procs)
    for pr in procs:
        pr.join(timeout=60)
    assert results == ["created"] + ["refused"] * (n - 1)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["race.key", "race.lbms"]  # no temp files left
    SessionStore(path).check_key(load_key(key_path(path)))  # the key that survived is the session's


def test_record_refuses_non_finite_duration(tmp_path):
    store = make_session(tmp_path / "s.lbms", policies=("A", "B"), n_max=3)
    for bad in (float("inf"), float("nan"), -1.0):
        with pytest.raises(SessionError, match="finite number of seconds"):
            store.record(1, store.plan.codes[0], success=True, duration_s=bad)
    e, _, _ = store.record(1, store.plan.codes[0], success=True, duration_s=3)
    assert SessionStore(tmp_path / "s.lbms").entries()[0].duration_s == 3.0  # int stored as REAL: chain holds


def test_verification_reads_only_new_entries_and_sees_concurrent_writers(tmp_path):
    p = _session(tmp_path, bundles=2)
    a, b = SessionStore(p), SessionStore(p)
    codes = a.plan.schedule[2]
    a.record(3, codes[0], success=True)
    e, _, _ = b.record(3, codes[1], success=False)  # b verifies a's entry inside its transaction
    assert [x.id for x in a.entries()][-2:] == [5, 6] and a.head() == b.head() == (6, e and b._hashes[-1])


def test_a_noted_head_catches_a_recomputed_chain(tmp_path):
    """The scientist notes the `log:` line; a later rewrite before it is caught even if re-hashed."""
    p = _session(tmp_path)
    line = next(ln for ln in run_cli("status", p).out.splitlines() if ln.startswith("log: "))
    head = line.split("head (entry #")[1]
    entry, short = head.split(") ")[0], head.split(") ")[1].split(";")[0]
    anchor = f"{entry}:{short}"
    assert anchor.startswith("8:") and run_cli("status", p, "--expect-head", anchor).code == 0
    store = SessionStore(p)
    c = store.plan.schedule[4]
    store.record(5, c[0], success=True)  # later entries do not disturb the anchor
    store.close()
    plan_anchor = f"0:{SessionStore(p).plan.plan_hash}"
    assert run_cli("status", p, "--expect-head", anchor, "--expect-head", plan_anchor).code == 0
    _sql(p, "DROP TRIGGER entries_append_only_u", "UPDATE entries SET success = 1 - success WHERE id = 2")
    _recompute_chain(p)
    assert run_cli("status", p).code == 0  # consistent again without the anchor
    line = _one_line_error(run_cli("status", p, "--expect-head", anchor))
    assert "the session log was rewritten at or before entry #8" in line
    assert "expected ENTRY:HASH" in _one_line_error(run_cli("status", p, "--expect-head", "8:xyz"))
