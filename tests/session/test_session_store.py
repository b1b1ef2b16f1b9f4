"""The session file: format checks, append-only log, refusals that write nothing, two writers."""

from __future__ import annotations

import multiprocessing as mp
import sqlite3

import numpy as np
import pytest
from session_testutil import make_session

from lbmstats.session.errors import SessionError
from lbmstats.session.store import SCHEMA_VERSION, SessionStore


def _count(path) -> int:
    con = sqlite3.connect(path)
    try:
        return con.execute("SELECT COUNT(*) FROM entries").fetchone()[0]
    finally:
        con.close()


def test_file_is_wal_and_resumes(tmp_path):
    p = tmp_path / "s.lbms"
    store = make_session(p, n_max=5)
    assert store.con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert store.con.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    code = store.plan.schedule[0][0]
    store.record(1, code, success=True)
    store.close()
    again = SessionStore(p)
    assert again.state().done[(1, code)].success is True
    assert again.plan.schedule == store.plan.schedule


@pytest.mark.parametrize("content,message", [
    (b"", "not an SQLite database"),
    (b"policy,task,success\nA,T,1\n", "not an SQLite database"),
    (b"SQLite format 3\x00" + b"\x00" * 200, "corrupt"),
])
def test_foreign_or_corrupt_files_are_refused(tmp_path, content, message):
    p = tmp_path / "x.lbms"
    p.write_bytes(content)
    with pytest.raises(SessionError, match=message):
        SessionStore(p)


def test_other_sqlite_file_and_missing_file(tmp_path):
    p = tmp_path / "other.db"
    con = sqlite3.connect(p)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    with pytest.raises(SessionError, match="another program"):
        SessionStore(p)
    with pytest.raises(SessionError, match="no such session file"):
        SessionStore(tmp_path / "missing.lbms")
    assert not (tmp_path / "missing.lbms").exists()  # opening never creates a file


def test_newer_schema_version_is_refused(tmp_path):
    p = tmp_path / "s.lbms"
    make_session(p, n_max=3).close()
    con = sqlite3.connect(p)
    con.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    con.close()
    with pytest.raises(SessionError, match=f"version {SCHEMA_VERSION + 1} is newer"):
        SessionStore(p)


def test_log_is_append_only(tmp_path):
    store = make_session(tmp_path / "s.lbms", n_max=3)
    store.record(1, store.plan.codes[0], success=True)
    for sql in ("UPDATE entries SET success = 0", "DELETE FROM entries"):
        with pytest.raises(sqlite3.DatabaseError, match="append-only"):
            store.con.execute(sql)
    assert store.state().done[(1, store.plan.codes[0])].success is True


def test_refusals_write_nothing(tmp_path):
    p = tmp_path / "s.lbms"
    store = make_session(p, n_max=4, milestones=["grasp", "lift", "place"])
    c = store.plan.codes[0]
    store.record(1, c, success=True, milestones=[1, 1, 0])
    bad = [dict(bundle=0, code=c, success=True, milestones=[1, 1, 1]),
           dict(bundle=5, code=c, success=True, milestones=[1, 1, 1]),
           dict(bundle=2, code="ZZ9", success=True, milestones=[1, 1, 1]),
           dict(bundle=1, code=c, success=False, milestones=[0, 0, 0]),  # slot already recorded
           dict(bundle=2, code=c, success=True, milestones=[1, 1]),  # wrong rubric length
           dict(bundle=2, code=c, success=True),  # rubric answers missing
           dict(bundle=2, code=c),  # no success
           dict(bundle=2, code=c, status="broken"),
           dict(bundle=2, code=c, status="invalid", success=True)]
    for kw in bad:
        with pytest.raises(SessionError):
            store.record(**kw)
    assert _count(p) == 1


def test_decided_session_needs_continue_after_stop(tmp_path):
    store = make_session(tmp_path / "s.lbms", policies=("A", "B"), n_max=20, seed=4)
    good, bad = store.plan.codes
    b = 0
    while not store.state().stopped:
        b += 1
        store.record(b, good, success=True)
        store.record(b, bad, success=False)
    stop = store.state().stop_bundle
    assert stop == b and store.state().pairs[0].winner == good
    with pytest.raises(SessionError, match="continue-after-stop"):
        store.record(b + 1, good, success=False)
    e, before, after = store.record(b + 1, good, success=False, continue_after_stop=True)
    assert e.after_stop
    e, before, after = store.record(b + 1, bad, success=True, continue_after_stop=True)
    # the extra bundle enters the data but not the decision
    assert after.counted == b + 1 and after.stop_bundle == stop and after.pairs[0].winner == good


def _writer(path: str, slots: list[tuple[int, str, bool]], station: str, q) -> None:
    store = SessionStore(path)
    ok, refused = [], 0
    for bundle, code, success in slots:
        try:
            e, _, _ = store.record(bundle, code, success=success, station=station, evaluator=station,
                                   continue_after_stop=True)
            ok.append(e.id)
        except SessionError:
            refused += 1
    store.close()
    q.put((station, ok, refused))


def test_two_concurrent_recorders_lose_nothing(tmp_path):
    p = tmp_path / "s.lbms"
    n_max = 60
    store = make_session(p, policies=("A", "B", "C"), n_max=n_max, seed=9)
    plan = store.plan
    store.close()
    rng = np.random.default_rng(0)
    slots = [(b, c, bool(rng.random() < 0.5)) for b in range(1, n_max + 1) for c in plan.schedule[b - 1]]
    # station 1 takes the even bundles, station 2 the odd ones, and both try bundles 1..5 (overlap)
    s1 = [s for s in slots if s[0] % 2 == 0 or s[0] <= 5]
    s2 = [s for s in slots if s[0] % 2 == 1 or s[0] <= 5]
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    procs = [ctx.Process(target=_writer, args=(str(p), s, name, q)) for s, name in ((s1, "one"), (s2, "two"))]
    for pr in procs:
        pr.start()
    results = {}
    for _ in procs:
        station, ok, refused = q.get(timeout=120)
        results[station] = (ok, refused)
    for pr in procs:
        pr.join(timeout=60)
        assert pr.exitcode == 0
    store = SessionStore(p)
    state = store.state()
    acknowledged = results["one"][0] + results["two"][0]
    ids = [e.id for e in store.entries()]
    assert sorted(acknowledged) == ids  # every acknowledged entry is there, and nothing else
    # overlap: each of the 15 overlapping slots was accepted exactly once, refused once
    assert results["one"][1] + results["two"][1] == 15
    assert len(state.done) == len(slots) and state.counted == n_max
    expected = {(b, c): s for b, c, s in slots}
    assert {k: e.success for k, e in state.done.items()} == expected
    assert store.con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_write_lock_held_elsewhere_is_a_clear_error(tmp_path, monkeypatch):
    import lbmstats.session.store as store_mod

    p = tmp_path / "s.lbms"
    make_session(p, n_max=3).close()
    monkeypatch.setattr(store_mod, "BUSY_TIMEOUT_S", 0.2)
    store = SessionStore(p)
    other = sqlite3.connect(p, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")  # another process holds the write lock
    try:
        with pytest.raises(SessionError, match="nothing was recorded"):
            store.record(1, store.plan.codes[0], success=True)
    finally:
        other.execute("ROLLBACK")
        other.close()
    store.record(1, store.plan.codes[0], success=True)  # works once the lock is released
    assert _count(p) == 1


def test_status_check_comes_from_the_one_list_and_reads_as_in_older_files(tmp_path):
    """The log's CHECK is built from lbmstats.statuses.STATUSES; the SQL it gives is the text that
    session files written before it was derived hold, so old and new files have the same schema."""
    from lbmstats import schema
    from lbmstats.session import model
    from lbmstats.statuses import STATUSES

    assert schema.STATUSES is STATUSES and model.STATUSES is STATUSES
    p = tmp_path / "s.lbms"
    store = make_session(p, n_max=4)
    sql = store.con.execute("SELECT sql FROM sqlite_master WHERE name = 'entries'").fetchone()[0]
    assert "status TEXT CHECK (status IN ('ok', 'infra_failure', 'invalid'))" in sql  # as written before
    for bundle, status in enumerate(STATUSES, start=1):  # every status passes the CHECK
        store.record(bundle, store.plan.schedule[bundle - 1][0], status=status,
                     success=True if status == "ok" else None)
    with pytest.raises(SessionError, match="unknown status 'broken'"):
        store.record(4, store.plan.schedule[3][0], status="broken")
    store.close()
    assert [e.status for e in SessionStore(p).state().active] == list(STATUSES)


def test_session_file_gets_the_usual_permissions_and_leaves_no_temp(tmp_path):
    """Other operators' accounts must be able to record: the file is 0666 minus the umask
    (lbmstats.atomic.temp_file_beside), not mkstemp's 0600."""
    import os

    old = os.umask(0o002)
    try:
        make_session(tmp_path / "s.lbms", n_max=3).close()
    finally:
        os.umask(old)
    assert (tmp_path / "s.lbms").stat().st_mode & 0o777 == 0o664
    assert not [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
