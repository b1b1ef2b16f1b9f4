"""The session file: one SQLite database (WAL, synchronous=FULL), plan + hash-chained append-only log.

Durability: every outcome is one committed transaction before it is acknowledged; with WAL and
synchronous=FULL a commit survives kill -9 and power loss, so a crash loses at most the entry that
was being typed. Concurrency: every write runs in BEGIN IMMEDIATE (one writer at a time, others
wait up to `busy_timeout`), and the checks of a new entry (slot open, session not stopped, ...)
run inside that same transaction against the log as it is then, so two recorders can neither
corrupt the file nor both fill the same slot.

Integrity (integrity.py): the plan tables are hashed into the plan hash, and each log entry's hash
covers its values and the previous hash, starting from the plan hash. Opening a session verifies
the plan and the whole chain, and every write verifies the entries added since, inside its
transaction; any mismatch is one SessionError line naming the first bad entry. The file holds no
code -> policy mapping, only a commitment to it; the mapping is in the scientist's key file.
docs/session-format.md documents the tables and what the chain does and does not prove.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import re
import sqlite3
from datetime import datetime, timezone
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

from lbmstats.atomic import temp_file_beside
from lbmstats.session import integrity
from lbmstats.session.errors import SessionError
from lbmstats.session.model import Entry, Plan
from lbmstats.session.state import SessionState, compute_state
from lbmstats.statuses import STATUSES

if TYPE_CHECKING:
    from lbmstats.session.keyfile import SessionKey

SCHEMA_VERSION = 2
APPLICATION_ID = 0x4C424D53  # "LBMS": marks the SQLite file as an lbmstats session
FORMAT_NAME = "lbmstats-session"
BUSY_TIMEOUT_S = 30.0
PLAN_TABLES = ("meta", "plan", "codes", "bundles", "schedule")

# the SQL list of the rollout statuses, from their one home: "'ok', 'infra_failure', 'invalid'"
_SQL_STATUSES = ", ".join(f"'{s}'" for s in STATUSES)
_SCHEMA = f"""
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE plan (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE codes (code TEXT PRIMARY KEY);
CREATE TABLE bundles (bundle INTEGER PRIMARY KEY, initial_condition TEXT NOT NULL);
CREATE TABLE schedule (bundle INTEGER NOT NULL REFERENCES bundles(bundle),
                       position INTEGER NOT NULL, code TEXT NOT NULL REFERENCES codes(code),
                       PRIMARY KEY (bundle, position), UNIQUE (bundle, code));
CREATE TABLE entries (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    kind TEXT NOT NULL CHECK (kind IN ('outcome', 'undo', 'unblind')),
    bundle INTEGER REFERENCES bundles(bundle),
    code TEXT REFERENCES codes(code),
    status TEXT CHECK (status IN ({_SQL_STATUSES})),
    success INTEGER CHECK (success IN (0, 1)),
    milestones TEXT,
    target INTEGER REFERENCES entries(id),
    evaluator TEXT NOT NULL,
    station TEXT NOT NULL,
    recorded_at TEXT NOT NULL,
    started_at TEXT,
    duration_s REAL,
    after_stop INTEGER NOT NULL DEFAULT 0,
    note TEXT,
    hash TEXT NOT NULL);
CREATE TRIGGER entries_append_only_u BEFORE UPDATE ON entries
    BEGIN SELECT RAISE(ABORT, 'the session log is append-only'); END;
CREATE TRIGGER entries_append_only_d BEFORE DELETE ON entries
    BEGIN SELECT RAISE(ABORT, 'the session log is append-only'); END;
"""

# created after the plan rows are in: the plan tables never change again
_FREEZE = "\n".join(
    f"CREATE TRIGGER {t}_frozen_{op[0].lower()} BEFORE {op} ON {t} "
    f"BEGIN SELECT RAISE(ABORT, 'the session plan is frozen'); END;"
    for t in PLAN_TABLES for op in ("INSERT", "UPDATE", "DELETE"))

_COLUMNS = ("id", "kind", "bundle", "code", "status", "success", "milestones", "target", "evaluator", "station",
            "recorded_at", "started_at", "duration_s", "after_stop", "note")
_SELECT_NEW_ENTRIES = f"SELECT {', '.join(_COLUMNS)}, hash FROM entries WHERE id > ? ORDER BY id"
_INSERT_ENTRY = f"INSERT INTO entries ({', '.join(_COLUMNS)}, hash) VALUES ({', '.join('?' * (len(_COLUMNS) + 1))})"


def utc_now() -> str:
    """The current time as ISO-8601 UTC with microseconds (every time a session stores)."""
    return datetime.now(timezone.utc).isoformat(timespec="microseconds")


def _connect(path: Path) -> sqlite3.Connection:
    # mode=rw: never create a file by opening a wrong path
    con = sqlite3.connect(f"file:{path}?mode=rw", uri=True, timeout=BUSY_TIMEOUT_S,
                          isolation_level=None, check_same_thread=False)
    con.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
    con.execute("PRAGMA synchronous = FULL")
    con.execute("PRAGMA foreign_keys = ON")
    return con


def _plan_parts(cur: sqlite3.Connection | sqlite3.Cursor) -> dict[str, Any]:
    """The stored plan tables, as hashed into the plan hash (every row, values as stored)."""
    return {"format_version": [cur.execute("PRAGMA application_id").fetchone()[0],
                               cur.execute("PRAGMA user_version").fetchone()[0]],
            "meta": [list(r) for r in cur.execute("SELECT key, value FROM meta WHERE key != 'plan_hash' "
                                                  "ORDER BY key")],
            "plan": [list(r) for r in cur.execute("SELECT key, value FROM plan ORDER BY key")],
            "codes": [r[0] for r in cur.execute("SELECT code FROM codes ORDER BY code")],
            "bundles": [list(r) for r in cur.execute("SELECT bundle, initial_condition FROM bundles "
                                                     "ORDER BY bundle")],
            "schedule": [list(r) for r in cur.execute("SELECT bundle, position, code FROM schedule "
                                                      "ORDER BY bundle, position")]}


def create_session(path: str | os.PathLike[str], plan: dict[str, Any], codes: Sequence[str],
                   initial_conditions: Sequence[str], schedule: Sequence[Sequence[str]], session_id: str,
                   write_key: Callable[[str], Path]) -> str:
    """Write a new session file atomically and never over an existing file; returns the plan hash.

    The file is built under a temp name; then `write_key(plan_hash)` creates the key file
    (exclusively) and the session file is hard-linked into place, which fails if the name exists
    (two racing `plan` runs: exactly one succeeds). If the session cannot be published the key just
    written is removed again.

    Parameters
    ----------
    path : str or os.PathLike
        The session file.
    plan : dict
        JSON-able plan values (see plan.make_plan).
    codes : sequence of str
        The blind codes (no mapping: that is in the key).
    initial_conditions : sequence of str
        One initial-condition id per bundle.
    schedule : sequence of sequence of str
        Per bundle the run order of the codes.
    session_id : str
        The session's id.
    write_key : callable
        Creates the key file given the plan hash; returns its path.

    Returns
    -------
    str
        The plan hash (first link of the entry hash chain).

    Raises
    ------
    SessionError
        `path` exists.
    """
    from lbmstats.session.keyfile import publish_new

    path = Path(path)
    if path.exists():
        raise SessionError(f"{path}: already exists; choose another name (a session file is never "
                           "overwritten)")
    path.parent.mkdir(parents=True, exist_ok=True)
    # the usual permissions (mkstemp alone makes 0600): other operators' accounts must write
    fd, tmp = temp_file_beside(path)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        con = sqlite3.connect(tmp_path, isolation_level=None)
        try:
            con.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            con.execute("PRAGMA journal_mode = WAL")  # persistent: stored in the file header
            con.execute("BEGIN")
            for stmt in _split_sql(_SCHEMA):  # one by one: executescript would commit
                con.execute(stmt)
            from lbmstats import __version__

            meta = {"format": FORMAT_NAME, "schema_version": str(SCHEMA_VERSION), "session_id": session_id,
                    "created_at": utc_now(), "lbmstats_version": __version__}
            con.executemany("INSERT INTO meta VALUES (?, ?)", meta.items())
            con.executemany("INSERT INTO plan VALUES (?, ?)",
                            [(k, json.dumps(v)) for k, v in plan.items()])
            con.executemany("INSERT INTO codes VALUES (?)", [(c,) for c in sorted(codes)])
            con.executemany("INSERT INTO bundles VALUES (?, ?)",
                            [(b, ic) for b, ic in enumerate(initial_conditions, start=1)])
            con.executemany("INSERT INTO schedule VALUES (?, ?, ?)",
                            [(b, pos, code) for b, order in enumerate(schedule, start=1)
                             for pos, code in enumerate(order, start=1)])
            digest = integrity.plan_hash(_plan_parts(con))
            con.execute("INSERT INTO meta VALUES ('plan_hash', ?)", (digest,))
            for stmt in _split_sql(_FREEZE):
                con.execute(stmt)
            con.execute("COMMIT")
            con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        finally:
            con.close()
        with open(tmp_path, "rb") as f:
            os.fsync(f.fileno())
        key_path = write_key(digest)
        try:
            publish_new(tmp_path, path)
        except BaseException:
            key_path.unlink(missing_ok=True)
            raise
    finally:
        for p in (tmp_path, Path(f"{tmp_path}-wal"), Path(f"{tmp_path}-shm")):
            try:
                p.unlink()
            except FileNotFoundError:
                pass
    return digest


def _split_sql(script: str) -> Iterator[str]:
    """Statements of a schema script (triggers contain ';' inside BEGIN ... END)."""
    buf: list[str] = []
    for line in script.strip().splitlines():
        buf.append(line)
        text = "\n".join(buf).strip()
        if text.endswith(";") and (not text.upper().startswith("CREATE TRIGGER") or text.endswith("END;")):
            yield text
            buf = []


class SessionStore:
    """An open, verified session file. Reads are consistent snapshots; writes go through
    `record`/`undo_last`/`unblind`. Opening verifies the plan hash and the whole log chain."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        p = str(path)
        if not self.path.exists():
            raise SessionError(f"{p}: no such session file")
        if self.path.is_dir():
            raise SessionError(f"{p}: is a folder, not a session file")
        with open(self.path, "rb") as f:
            head = f.read(16)
        if head != b"SQLite format 3\x00":
            raise SessionError(f"{p}: not an lbmstats session (not an SQLite database)")
        try:
            self.con = _connect(self.path)
            app_id = self.con.execute("PRAGMA application_id").fetchone()[0]
            version = self.con.execute("PRAGMA user_version").fetchone()[0]
        except sqlite3.DatabaseError as e:
            raise SessionError(f"{p}: corrupt or unreadable session file ({e})") from None
        if app_id != APPLICATION_ID:
            self.con.close()
            raise SessionError(f"{p}: not an lbmstats session (an SQLite file of another program)")
        if version > SCHEMA_VERSION:
            self.con.close()
            raise SessionError(f"{p}: session format version {version} is newer than this lbmstats "
                               f"supports ({SCHEMA_VERSION}); upgrade lbmstats to open it")
        if version < 1:
            self.con.close()
            raise SessionError(f"{p}: session file has no format version (damaged or unfinished)")
        if version < SCHEMA_VERSION:
            self.con.close()
            raise SessionError(f"{p}: session format version {version} is older than this lbmstats supports "
                               f"({SCHEMA_VERSION}: blind key file and hash-chained log); finish it with "
                               "the lbmstats version that created it")
        # The log is append-only with increasing ids (one writer at a time), so entries read and
        # verified once never change in this process: later reads fetch only rows past the last id.
        self._cache: list[Entry] = []
        self._hashes: list[str] = []
        try:
            self._check_tables()
            self.plan = self._load_plan()
            self._head = self.plan.plan_hash
            cur = self.con.cursor()
            cur.execute("BEGIN")  # one snapshot: a recorder committing meanwhile is not a truncation
            try:
                self._read_entries(cur)
                self._check_end(cur)
            finally:
                cur.execute("COMMIT")
        except SessionError:
            self.con.close()
            raise
        except (sqlite3.DatabaseError, KeyError, ValueError, TypeError) as e:
            self.con.close()
            raise SessionError(f"{p}: corrupt session file ({type(e).__name__}: {e})") from None

    # ------------------------------------------------------------------ reading and verifying
    def _check_tables(self) -> None:
        """Every table of the format is there, and the log table has its columns (a dropped or
        replaced table is reported as a damaged file, not as an SQL error later)."""
        have = {r[0] for r in self.con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        missing = [t for t in re.findall(r"CREATE TABLE (\w+)", _SCHEMA) if t not in have]
        if missing:
            raise ValueError(f"table {', '.join(missing)} missing (the file was damaged or edited)")
        try:
            self.con.execute(_SELECT_NEW_ENTRIES.replace("ORDER BY id", "LIMIT 0"), (0,)).fetchall()
        except sqlite3.OperationalError as e:
            raise ValueError(f"log table has the wrong columns ({e})") from None

    def _load_plan(self) -> Plan:
        cur = self.con.cursor()
        cur.execute("BEGIN")
        try:
            meta = dict(cur.execute("SELECT key, value FROM meta").fetchall())
            if meta.get("format") != FORMAT_NAME:
                raise ValueError("meta.format is not lbmstats-session")
            parts = _plan_parts(cur)
        finally:
            cur.execute("COMMIT")
        if not integrity.same(meta.get("plan_hash", ""), integrity.plan_hash(parts)):
            raise SessionError(f"{self.path}: the session plan was changed after `lbmstats plan` created it "
                               "(tables meta/plan/codes/bundles/schedule do not match the plan hash); "
                               "refusing to use this session")
        kv = {k: json.loads(v) for k, v in parts["plan"]}
        codes = tuple(parts["codes"])
        ics = [tuple(r) for r in parts["bundles"]]
        sched: dict[int, list[str]] = {}
        for b, _pos, code in parts["schedule"]:
            sched.setdefault(b, []).append(code)
        n_max = int(kv["n_max"])
        if [b for b, _ in ics] != list(range(1, n_max + 1)) or sorted(sched) != list(range(1, n_max + 1)):
            raise ValueError("bundle table does not match n_max")
        if any(sorted(v) != list(codes) for v in sched.values()):
            raise ValueError("a bundle's run order is not a permutation of the codes")
        raw = kv["boundary"]
        # k*(n) wins out of n discordant pairs: 0 (no stop at n) to n, as every calibration gives
        if not isinstance(raw, list) or any(isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= n
                                            for n, v in enumerate(raw, start=1)):
            raise ValueError("boundary is not a list of win counts k(n) with 0 <= k(n) <= n")
        if len(raw) != n_max:
            raise ValueError("boundary length does not match n_max")
        boundary = tuple(raw)
        return Plan(task=kv["task"], policies=tuple(kv["policies"]), codes=codes, n_max=n_max,
                    alpha=float(kv["alpha"]), alpha_pair=float(kv["alpha_pair"]), mode=kv["mode"],
                    condition=kv["condition"], milestones=tuple(kv["milestones"]),
                    initial_conditions=tuple(ic for _, ic in ics),
                    schedule=tuple(tuple(sched[b]) for b in range(1, n_max + 1)),
                    boundary=boundary, c=float(kv["c"]), type_one_error=float(kv["type_one_error"]),
                    created_at=kv["created_at"], session_id=meta["session_id"],
                    key_fingerprint=kv["key_fingerprint"], mapping_commitment=kv["mapping_commitment"],
                    plan_hash=meta["plan_hash"], correction=kv.get("correction", "bonferroni"))

    def _broken(self, entry_id: int) -> SessionError:
        return SessionError(f"{self.path}: the session log is broken at entry #{entry_id}: it does not match its "
                            "hash or the entry before it (changed, inserted or removed outside lbmstats); "
                            "refusing to use this session")

    def _read_entries(self, cur: sqlite3.Connection | sqlite3.Cursor) -> list[Entry]:
        """Fetch the entries past the cache, verify their hashes against the chain, then cache them."""
        last = self._cache[-1].id if self._cache else 0
        rows = cur.execute(_SELECT_NEW_ENTRIES, (last,)).fetchall()
        if rows:
            bad = integrity.entry_hashes_ok(self._head, rows)
            new = []
            for i, r in enumerate(rows if bad is None else rows[:bad + 1]):
                try:
                    new.append(_entry(r))
                except (ValueError, TypeError):  # e.g. milestones edited to non-JSON
                    bad = i if bad is None else min(bad, i)
            if bad is not None:
                raise self._broken(rows[bad][0])
            self._cache.extend(new)
            self._hashes.extend(r[-1] for r in rows)
            self._head = rows[-1][-1]
        return list(self._cache)

    def _last_id(self) -> int:
        return self._cache[-1].id if self._cache else 0

    def _check_end(self, cur: sqlite3.Cursor) -> None:
        """The AUTOINCREMENT counter must equal the last entry's id: removing the newest entries
        leaves it behind (a cheap check against truncation; the counter is not itself hashed)."""
        row = cur.execute("SELECT seq FROM sqlite_sequence WHERE name = 'entries'").fetchone()
        seq = 0 if row is None else row[0]
        last = self._last_id()
        if seq != last:
            if isinstance(seq, int) and seq > last:
                raise SessionError(f"{self.path}: the session log is broken at entry #{last + 1}: entries up to "
                                   f"#{seq} were written but the log ends at #{last} (entries removed outside "
                                   "lbmstats); refusing to use this session")
            raise self._broken(last)

    def entries(self) -> list[Entry]:
        """Every log entry, in order (a snapshot: entries committed by others meanwhile included)."""
        return self._read_entries(self.con)

    def head(self) -> tuple[int, str]:
        """(id of the last verified entry, 0 for none; its hash, or the plan hash for an empty log)."""
        self.entries()
        return self._last_id(), self._head

    def hash_of(self, entry_id: int) -> str | None:
        """The verified hash of an entry.

        Parameters
        ----------
        entry_id : int
            The entry (0: the plan hash).

        Returns
        -------
        str or None
            Its hash, hex; None if there is no such entry.
        """
        if entry_id == 0:
            return self.plan.plan_hash
        ids = [e.id for e in self.entries()]
        return self._hashes[ids.index(entry_id)] if entry_id in ids else None

    def state(self) -> SessionState:
        """The session's state: `compute_state` of the plan and the verified log."""
        return compute_state(self.plan, self.entries())

    def unblind_entries(self) -> list[Entry]:
        """The log's unblind entries, in order."""
        return [e for e in self.entries() if e.kind == "unblind"]

    def events(self) -> list[dict[str, Any]]:
        """The unblindings, as {id, kind, at, evaluator, detail}."""
        return [{"id": e.id, "kind": e.kind, "at": e.recorded_at, "evaluator": e.evaluator,
                 "detail": json.loads(e.note) if e.note else None} for e in self.unblind_entries()]

    def unblinded(self) -> bool:
        """Whether the log has an unblind entry."""
        return any(e.kind == "unblind" for e in self.entries())

    # ------------------------------------------------------------------ writing
    def _write(self) -> _WriteTxn:
        return _WriteTxn(self.con)

    def _append(self, cur: sqlite3.Cursor, kind: str, bundle: int | None = None, code: str | None = None,
                status: str | None = None, success: bool | None = None, milestones: Sequence[bool] | None = None,
                target: int | None = None, evaluator: str = "", station: str = "",
                started_at: str | None = None, duration_s: float | None = None, after_stop: bool = False,
                note: str | None = None) -> tuple[Entry, str]:
        """Insert one entry, chained to the current head (call inside a write transaction after
        _read_entries and _check_end, so the head is the file's)."""
        values = (self._last_id() + 1, kind, bundle, code, status, None if success is None else int(bool(success)),
                  None if milestones is None else json.dumps([int(bool(m)) for m in milestones]), target,
                  str(evaluator), str(station), utc_now(), started_at,
                  None if duration_s is None else float(duration_s), int(bool(after_stop)), note)
        h = integrity.entry_hash(self._head, values)
        cur.execute(_INSERT_ENTRY, (*values, h))
        return _entry(values), h

    def _commit_cache(self, entry: Entry, h: str, prev_head: str) -> None:
        """After COMMIT: the new entry joins the verified cache (it is the file's next entry)."""
        if self._last_id() == entry.id - 1 and self._head == prev_head:
            self._cache.append(entry)
            self._hashes.append(h)
            self._head = h

    def record(self, bundle: int, code: str, status: str = "ok", success: bool | None = None,
               milestones: Sequence[bool] | None = None, evaluator: str = "", station: str = "",
               started_at: str | None = None, duration_s: float | None = None,
               continue_after_stop: bool = False, note: str | None = None
               ) -> tuple[Entry, SessionState, SessionState]:
        """Append one outcome (hash-chained, in one write transaction); nothing is written on error.

        Parameters
        ----------
        bundle : int
            The bundle, 1..n_max.
        code : str
            The blind code rolled out.
        status : str
            ok, infra_failure or invalid (only ok outcomes enter the tests; the others leave the slot open).
        success : bool or None
            The success answer (required for ok, absent otherwise).
        milestones : sequence of bool or None
            One answer per rubric milestone (ok outcomes of a session with a rubric).
        evaluator : str
            The operator.
        station : str
            The station.
        started_at : str or None
            ISO-8601 start of the rollout.
        duration_s : float or None
            Duration of the rollout, s (finite, >= 0).
        continue_after_stop : bool
            Allow recording after every pair is decided.
        note : str or None
            Free text kept with the entry.

        Returns
        -------
        entry : Entry
            The appended entry.
        before, after : SessionState
            The state before and after it.

        Raises
        ------
        SessionError
            A bundle outside 1..n_max, an unknown code or status, a slot that already has an ok
            outcome, an ok outcome without success or with the wrong number of milestone answers, a
            duration that is not a finite number >= 0, a stopped session unless continue_after_stop,
            and a log that fails verification.
        """
        plan = self.plan
        if not isinstance(bundle, numbers.Integral) or isinstance(bundle, bool) or not 1 <= bundle <= plan.n_max:
            raise SessionError(f"bundle {bundle} out of range (this session has bundles 1..{plan.n_max})")
        bundle = int(bundle)
        if code not in plan.codes:
            raise SessionError(f"unknown code '{code}' (codes of this session: {', '.join(plan.codes)})")
        if status not in STATUSES:
            raise SessionError(f"unknown status '{status}' (allowed: {', '.join(STATUSES)})")
        if duration_s is not None and not (isinstance(duration_s, numbers.Real)
                                           and math.isfinite(duration_s) and duration_s >= 0):
            raise SessionError(f"duration must be a finite number of seconds >= 0 (got {duration_s})")
        ms: tuple[bool, ...] | None = None
        if status == "ok":
            if success is None:
                raise SessionError("an ok outcome needs success yes or no")
            if plan.n_milestones:
                if milestones is None:
                    raise SessionError(f"task '{plan.task}' has a rubric: give {plan.n_milestones} milestone "
                                       f"answers ({', '.join(plan.milestones)})")
                if len(milestones) != plan.n_milestones:
                    raise SessionError(f"expected {plan.n_milestones} milestone answers "
                                       f"({', '.join(plan.milestones)}), got {len(milestones)}")
                ms = tuple(bool(m) for m in milestones)
            elif milestones is not None and len(milestones):
                raise SessionError("this session has no rubric; milestone answers are not accepted")
        else:
            if success is not None or milestones:
                raise SessionError(f"a rollout marked {status} has no success or milestone answers")
        with self._write() as cur:
            before = compute_state(plan, self._read_entries(cur))
            self._check_end(cur)
            prev = before.done.get((bundle, code))
            if prev is not None:
                raise SessionError(f"bundle {bundle} code {code} is already recorded (entry #{prev.id}, "
                                   f"success={'yes' if prev.success else 'no'}); undo it first to change it")
            after_stop = before.stopped
            if after_stop and not continue_after_stop:
                raise SessionError(f"the session is decided (stopped after bundle {before.stop_bundle}); "
                                   "pass --continue-after-stop to record more (it will not change the decision)")
            head = self._head
            entry, h = self._append(cur, "outcome", bundle, code, status, success, ms, None, evaluator, station,
                                    started_at, duration_s, after_stop, note)
        self._commit_cache(entry, h, head)
        after = compute_state(plan, before.entries + (entry,))
        return entry, before, after

    def undo_last(self, evaluator: str = "", station: str | None = None
                  ) -> tuple[Entry, Entry, SessionState]:
        """Retract the most recent active outcome (of `station`, if given) by appending an undo entry.

        Parameters
        ----------
        evaluator : str
            The operator.
        station : str or None
            Retract this station's last outcome; None: the session's last.

        Returns
        -------
        undo : Entry
            The undo entry.
        target : Entry
            The retracted entry (it stays in the log).
        after : SessionState
            The state after the undo.

        Raises
        ------
        SessionError
            Nothing to undo, or a log that fails verification.
        """
        with self._write() as cur:
            entries = self._read_entries(cur)
            self._check_end(cur)
            state = compute_state(self.plan, entries)
            candidates = [e for e in state.active if station is None or e.station == station]
            if not candidates:
                where = f" from station '{station}'" if station is not None else ""
                raise SessionError(f"nothing to undo{where}")
            target = candidates[-1]
            head = self._head
            undo, h = self._append(cur, "undo", target.bundle, target.code, target=target.id, evaluator=evaluator,
                                   station=station or "")
        self._commit_cache(undo, h, head)
        return undo, target, compute_state(self.plan, entries + [undo])

    # ------------------------------------------------------------------ the key
    def check_key(self, key: SessionKey) -> None:
        """Refuse unless `key` is this session's key and the plan is the one the key was made with.

        Checked: fingerprint, mapping commitment, plan hash, and the codes and run orders re-derived
        from the key's secret.

        Parameters
        ----------
        key : SessionKey
            The scientist's key (`keyfile.load_key`).

        Raises
        ------
        SessionError
            The first check that fails, naming the file.
        """
        plan = self.plan
        if key.session_id != plan.session_id or not integrity.same(key.fingerprint, plan.key_fingerprint):
            raise SessionError(f"{key.path}: this key belongs to another session (key fingerprint {key.fingerprint}; "
                               f"{self.path} was planned with key {plan.key_fingerprint})")
        if not integrity.same(integrity.mapping_commitment(key.secret, key.session_id, key.mapping),
                              plan.mapping_commitment):
            raise SessionError(f"{key.path}: the key's code -> policy mapping does not match the commitment in "
                               f"{self.path} (the key file was edited)")
        if sorted(key.mapping) != list(plan.codes) or tuple(sorted(key.mapping.values())) != plan.policies:
            raise SessionError(f"{key.path}: the key's codes or policies differ from those of {self.path}")
        if not integrity.same(key.plan_hash, plan.plan_hash):
            raise SessionError(f"{self.path}: the plan is not the one this key was made with (its boundary, codes, "
                               "run orders or settings were rewritten after planning); refusing to unblind")
        codes, orders = integrity.draw_codes_and_orders(key.secret, plan.k, plan.n_max)
        if dict(zip(codes, key.policies)) != key.mapping or tuple(map(tuple, orders)) != plan.schedule:
            raise SessionError(f"{key.path}: the mapping or the run orders do not follow from the key's secret")

    def check_countersigns(self, key: SessionKey) -> None:
        """Check each earlier unblind entry's HMAC(secret, hash of the entry before it).

        With the key, a rewrite of the log before an unblinding is detected even if the hash chain was
        recomputed.

        Parameters
        ----------
        key : SessionKey
            The scientist's key (`keyfile.load_key`).

        Raises
        ------
        SessionError
            A countersignature does not match.
        """
        entries = self.entries()
        for i, e in enumerate(entries):
            if e.kind != "unblind":
                continue
            prev = self._hashes[i - 1] if i else self.plan.plan_hash
            try:
                mac = json.loads(e.note or "{}").get("countersign", "")
            except (ValueError, AttributeError):
                mac = ""
            if not integrity.same(str(mac), integrity.countersign(key.secret, prev)):
                raise SessionError(f"{self.path}: the session log is broken at entry #{e.id}: the countersignature "
                                   "of this unblinding does not match the log before it (the log was rewritten)")

    def unblind(self, key: SessionKey, evaluator: str, prepare: Callable[[SessionState], dict[str, Any]],
                before_commit: Callable[[Entry, str], None]) -> Entry:
        """Check the key and append the countersigned unblind entry, in one write transaction.

        If `prepare` or `before_commit` fails nothing is logged: the unblinding is in the log exactly
        when the export was written.

        Parameters
        ----------
        key : SessionKey
            The scientist's key (`keyfile.load_key`).
        evaluator : str
            Who unblinds.
        prepare : callable
            Given the state of the log as it is in the transaction, returns the entry's detail (it may
            refuse with SessionError).
        before_commit : callable
            Called with (entry, its hash) before COMMIT (the export is written there).

        Returns
        -------
        Entry
            The unblind entry.

        Raises
        ------
        SessionError
            The key does not belong, a countersignature fails, or `prepare` refuses.
        """
        self.check_key(key)
        with self._write() as cur:
            entries = self._read_entries(cur)
            self._check_end(cur)
            self.check_countersigns(key)
            detail = prepare(compute_state(self.plan, entries))
            head = self._head
            note = json.dumps({**detail, "key_fingerprint": key.fingerprint,
                               "countersign": integrity.countersign(key.secret, head)}, sort_keys=True)
            entry, h = self._append(cur, "unblind", evaluator=evaluator, station="", note=note)
            before_commit(entry, h)
        self._commit_cache(entry, h, head)
        return entry

    def close(self) -> None:
        """Close the session file's database connection."""
        self.con.close()

    def __enter__(self) -> "SessionStore":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _WriteTxn:
    """BEGIN IMMEDIATE ... COMMIT (ROLLBACK on any exception).

    SQLite operational errors (the write lock held by another process beyond the busy timeout, a
    full disk, an I/O error) become SessionError after the rollback: nothing was recorded.
    """

    def __init__(self, con: sqlite3.Connection):
        self.con = con

    def __enter__(self) -> sqlite3.Cursor:
        self.cur = self.con.cursor()
        try:
            self.cur.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as e:
            raise SessionError(f"cannot write the session file ({e}); nothing was recorded, try again") from None
        return self.cur

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            try:
                self.cur.execute("COMMIT")
                return
            except sqlite3.OperationalError as e:
                exc = e
        try:
            self.cur.execute("ROLLBACK")
        except sqlite3.Error:
            pass  # a failed COMMIT may already have rolled back
        if isinstance(exc, sqlite3.OperationalError):
            raise SessionError(f"cannot write the session file ({exc}); nothing was recorded, try again") from None


def _entry(r: Sequence[Any]) -> Entry:  # a row of the entries table
    ms = None if r[6] is None else tuple(bool(v) for v in json.loads(r[6]))
    return Entry(id=r[0], kind=r[1], bundle=r[2], code=r[3], status=r[4],
                 success=None if r[5] is None else bool(r[5]), milestones=ms, target=r[7],
                 evaluator=r[8], station=r[9], recorded_at=r[10], started_at=r[11], duration_s=r[12],
                 after_stop=bool(r[13]), note=r[14])
