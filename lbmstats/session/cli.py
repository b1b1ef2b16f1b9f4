"""The session commands of the `lbmstats` CLI: plan, sequential, record, status, unblind, power, qa.

`register(app)` adds them to the main typer app (lbmstats/cli.py). Errors a user can fix are raised
as SessionError (a lbmstats.errors.UserError): the main app prints one line and exits 2, and no
write has happened (every check precedes, or runs inside, the write transaction).
"""

from __future__ import annotations

import getpass
import json
import math
import os
import socket
import sys
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any, List, Optional, TypedDict

import typer

from lbmstats.session.errors import SessionError
from lbmstats.session.parse import outcome_contradiction

if TYPE_CHECKING:
    from rich.console import Console

    from lbmstats.session.export import Export
    from lbmstats.session.model import Entry
    from lbmstats.session.state import SessionState
    from lbmstats.session.store import SessionStore
    from lbmstats.vocabulary import Correction


class OutFormat(str, Enum):
    table = "table"
    json = "json"


class SessionCorrection(str, Enum):  # vocabulary.CORRECTIONS (tests/test_vocabulary.py checks it)
    bonferroni = "bonferroni"
    holm = "holm"
    shaffer = "shaffer"


class FailStatus(str, Enum):
    infra_failure = "infra_failure"
    invalid = "invalid"


def _console() -> Console:
    from rich.console import Console

    return Console(highlight=False)


def _default_evaluator() -> str:
    env = os.environ.get("LBMSTATS_EVALUATOR")
    if env:
        return env
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "unknown"


def _default_station() -> str:
    return os.environ.get("LBMSTATS_STATION") or socket.gethostname() or "unknown"


def _open(path: Path) -> SessionStore:
    from lbmstats.session.store import SessionStore

    return SessionStore(path)


def _emit_json(obj: object) -> None:
    sys.stdout.write(json.dumps(obj, indent=2) + "\n")


def plan_cmd(
    ctx: typer.Context,
    policies: List[str] = typer.Option(..., "--policies", help="Policy names: --policies A B C (or A,B,C)."),
    task: str = typer.Option(..., "--task", help="Task name."),
    bundles: int = typer.Option(..., "--bundles", help="Budget n_max: number of bundles (initial conditions)."),
    output: Path = typer.Option(..., "--output", "-o",
                                help="Session file to create for the operators (e.g. session.lbms)."),
    key: Optional[Path] = typer.Option(None, "--key", help="The scientist's key file to create (default: the "
                                       "session name with .key). It holds the mapping; keep it from operators."),
    alpha: float = typer.Option(0.05, "--alpha", help="Family-wise error rate over all pairs."),
    rubric: Optional[Path] = typer.Option(None, "--rubric", help="YAML/JSON list of milestone names."),
    initial_conditions: Optional[Path] = typer.Option(
        None, "--initial-conditions", help="Initial-condition ids, one per bundle (text lines or YAML list)."),
    condition: str = typer.Option("nominal", "--condition", help="Value of the export's condition column."),
    correction: SessionCorrection = typer.Option(
        SessionCorrection.bonferroni, "--correction",
        help="Family correction of the pairs' Lai tests: bonferroni, or holm / shaffer (a decided pair's "
             "level passes to the undecided pairs; same family-wise alpha, fewer bundles)."),
    seed: Optional[str] = typer.Option(None, "--seed", hidden=True),
) -> None:
    """Create a blind session file (codes, run orders, budget, alpha, rubric) and the scientist's key file."""
    from lbmstats.lai import N_MAX_LIMIT
    from lbmstats.session import display
    from lbmstats.session.plan import default_key_path, load_initial_conditions, load_rubric, make_plan
    from lbmstats.session.store import SessionStore

    if seed is not None:
        raise SessionError("--seed is no longer accepted: codes and run orders are drawn from a cryptographic "
                           "secret stored in the key file (a chosen seed could be guessed from the blind output)")
    names = _policy_list(list(policies) + list(ctx.args))
    if bundles > N_MAX_LIMIT:
        raise SessionError(f"--bundles must be at most {N_MAX_LIMIT} (got {bundles}); "
                           "see docs/lai.md for the limit")
    key_path = key if key is not None else default_key_path(output)
    for p in (output, key_path):
        if p.exists() or p.is_symlink():
            raise SessionError(f"{p}: already exists; choose another name (never overwritten)")
    milestones = load_rubric(rubric) if rubric is not None else None
    ics = load_initial_conditions(initial_conditions, bundles) if initial_conditions is not None else None
    if bundles < 1:
        raise SessionError(f"--bundles must be a positive integer (got {bundles})")
    plan = make_plan(output, names, task, bundles, alpha=alpha, rubric=milestones, initial_conditions=ics,
                     condition=condition, key_path=key_path,
                     correction=correction.value)
    with SessionStore(output) as store:
        console = _console()
        console.print(f"created {output}: the operators' session file (codes and run orders; no mapping)",
                      markup=False)
        console.print(f"created {key_path}: the scientist's key (mode 0600; the mapping and the secret). Keep it "
                      "from the operators; `lbmstats unblind --key` needs it", markup=False)
        console.print(f"key fingerprint {plan['key_fingerprint']}", markup=False)
        for line in display.plan_lines(store.plan):
            console.print(line, markup=False)


def _policy_list(raw: list[str]) -> list[str]:
    names: list[str] = []
    for item in raw:
        if item.startswith("-"):
            raise SessionError(f"unexpected option '{item}'")
        names.extend(x.strip() for x in item.split(",") if x.strip())
    return names


def sequential_cmd(
    session: Path = typer.Argument(..., help="Session file created by `lbmstats plan`."),
    evaluator: Optional[str] = typer.Option(None, "--evaluator",
                                            help="Who scores (default $LBMSTATS_EVALUATOR or login)."),
    station: Optional[str] = typer.Option(None, "--station", help="Robot station (default $LBMSTATS_STATION or host)."),
    continue_after_stop: bool = typer.Option(False, "--continue-after-stop",
                                             help="Keep recording after every pair is decided."),
) -> None:
    """Run the live, blind loop: next rollout, outcome, pair tests after each bundle, STOP."""
    from lbmstats.session.live import run_live

    with _open(session) as store:
        code = run_live(store, _console(), evaluator or _default_evaluator(), station or _default_station(),
                        continue_after_stop=continue_after_stop)
    raise typer.Exit(code)


def record_cmd(
    session: Path = typer.Argument(..., help="Session file."),
    bundle: Optional[str] = typer.Option(None, "--bundle", help="Bundle number (1-based)."),
    code: Optional[str] = typer.Option(None, "--code", help="Blind code shown for the rollout."),
    success: Optional[str] = typer.Option(None, "--success", help="yes or no."),
    milestones: Optional[str] = typer.Option(None, "--milestones", help="Rubric answers, e.g. 1,1,0."),
    status: Optional[FailStatus] = typer.Option(None, "--status", help="Mark the rollout infra_failure or invalid."),
    undo: bool = typer.Option(False, "--undo", help="Retract the last entry (of --station if given)."),
    evaluator: Optional[str] = typer.Option(None, "--evaluator"),
    station: Optional[str] = typer.Option(None, "--station"),
    duration: Optional[str] = typer.Option(None, "--duration", help="Rollout duration in seconds."),
    started_at: Optional[str] = typer.Option(None, "--started-at", help="ISO timestamp of the rollout start."),
    note: Optional[str] = typer.Option(None, "--note"),
    continue_after_stop: bool = typer.Option(False, "--continue-after-stop",
                                             help="Accept the outcome although the session is decided."),
    fmt: OutFormat = typer.Option(OutFormat.table, "--format"),
) -> None:
    """Record one outcome (or --undo) non-interactively."""
    from lbmstats.session import display
    from lbmstats.session.parse import parse_milestones, parse_yes_no

    with _open(session) as store:
        ev = evaluator or _default_evaluator()
        if undo:
            if any(v is not None for v in (bundle, code, success, milestones, status)):
                raise SessionError("--undo takes no outcome options")
            u, target, after = store.undo_last(evaluator=ev, station=station)
            if fmt is OutFormat.json:
                _emit_json({"undone": target.id, "entry": u.id})
            else:
                typer.echo(f"undone #{target.id} (bundle {target.bundle}, code {target.code}) by entry #{u.id}")
            return
        if bundle is None or code is None:
            raise SessionError("record needs --bundle and --code (or --undo)")
        try:
            bundle_no = int(bundle)
        except ValueError:
            raise SessionError(f"--bundle '{bundle}' is not a whole number") from None
        seconds = None
        if duration is not None:
            try:
                seconds = float(duration)
            except ValueError:
                raise SessionError(f"--duration '{duration}' is not a number of seconds") from None
            if not (math.isfinite(seconds) and seconds >= 0):
                raise SessionError(f"--duration must be a finite number of seconds >= 0 (got {duration})")
        code = code.strip().upper()
        if status is not None:
            if success is not None or milestones is not None:
                raise SessionError(f"a rollout marked {status.value} takes no --success or --milestones")
            st, ok, ms = status.value, None, None
        else:
            if success is None:
                raise SessionError("give --success yes/no (or --status infra_failure/invalid)")
            st, ok = "ok", parse_yes_no(success, "--success")
            ms = None
            if milestones is not None:
                if not store.plan.n_milestones:
                    raise SessionError("this session has no rubric; --milestones is not accepted")
                ms = parse_milestones(milestones, store.plan.n_milestones)
        if started_at is not None:
            from datetime import datetime

            try:
                datetime.fromisoformat(started_at)
            except ValueError:
                raise SessionError(f"--started-at '{started_at}' is not an ISO timestamp") from None
        entry, before, after = store.record(bundle_no, code, status=st, success=ok, milestones=ms, evaluator=ev,
                                            station=station or _default_station(), started_at=started_at,
                                            duration_s=seconds, continue_after_stop=continue_after_stop,
                                            note=note)
        completed = after.counted > before.counted
        if fmt is OutFormat.json:
            _emit_json({"entry": entry.id, "bundle": entry.bundle, "code": entry.code, "status": entry.status,
                        "success": entry.success, "after_stop": entry.after_stop,
                        "bundle_completed": completed,
                        "status_after": display.status_dict(after, store.unblinded())})
            return
        from lbmstats.session.live import _ack

        typer.echo(_ack(entry))
        contradiction = outcome_contradiction(entry.success, entry.milestones)
        if entry.status == "ok" and contradiction:
            typer.echo(f"note: {contradiction}; check the answers (`record --undo` retracts them)")
        planned = [c for c in store.plan.schedule[bundle_no - 1] if before.slot_open(bundle_no, c)]
        if entry.status == "ok" and planned and planned[0] != entry.code:
            typer.echo(f"note: recorded out of the planned run order (next planned in bundle {bundle_no} "
                       f"was {planned[0]})")
        if entry.after_stop:
            typer.echo("note: the session was already decided; this outcome does not change the decision")
        if completed:
            console = _console()
            console.print(display.pairs_table(after))
            for line in display.stop_lines(after) if after.stopped and not before.stopped else []:
                console.print(line, markup=False)


class _LogInfo(TypedDict):
    """What `status` says of the verified log (its JSON "log" object)."""

    verified: bool
    entries: int
    head_entry: int
    head: str
    plan_hash: str
    key_fingerprint: str


def _log_info(store: SessionStore) -> _LogInfo:
    """The verified hash chain: entries, the last entry's id and hash (note it to anchor the log)."""
    head_id, head = store.head()
    return {"verified": True, "entries": len(store.entries()), "head_entry": head_id, "head": head,
            "plan_hash": store.plan.plan_hash, "key_fingerprint": store.plan.key_fingerprint}


def _log_line(log: _LogInfo) -> str:
    where = f"entry #{log['head_entry']}" if log["head_entry"] else "the plan"
    return (f"log: {log['entries']} entries, hash chain verified; head ({where}) {log['head'][:16]}; "
            f"key fingerprint {log['key_fingerprint']}")


def _check_anchor(store: SessionStore, anchor: str) -> None:
    """`--expect-head N:HASH`: entry #N (0: the plan) must still have the hash noted earlier."""
    n, sep, want = anchor.partition(":")
    want = want.strip().lower()
    n = n.strip()
    if not sep or not (n.isascii() and n.isdigit()) or len(want) < 16 or any(c not in "0123456789abcdef"
                                                                                 for c in want):
        raise SessionError(f"--expect-head '{anchor}': expected ENTRY:HASH with at least 16 hex digits "
                           "(as printed by `lbmstats status`)")
    n_id = int(n)
    got = store.hash_of(n_id)
    if got is None:
        raise SessionError(f"{store.path}: the session log is broken at entry #{n_id}: it was noted with hash "
                           f"{want[:16]} but is not in the log (entries removed)")
    if not got.startswith(want):
        where = "the plan" if n_id == 0 else f"entry #{n_id}"
        raise SessionError(f"{store.path}: the session log was rewritten at or before {where}: its hash is "
                           f"{got[:16]}, noted earlier as {want[:16]}")


def status_cmd(
    session: Path = typer.Argument(..., help="Session file."),
    fmt: OutFormat = typer.Option(OutFormat.table, "--format"),
    expect_head: Optional[List[str]] = typer.Option(
        None, "--expect-head", help="ENTRY:HASH of a head noted earlier (the `log:` line); refuse unless the "
        "log still has it. Repeatable."),
) -> None:
    """Show progress, pair tests and per-code posteriors (blind); verifies the session's hash chain."""
    from lbmstats.session import display

    with _open(session) as store:
        for anchor in expect_head or []:
            _check_anchor(store, anchor)
        state = store.state()
        log = _log_info(store)
        if fmt is OutFormat.json:
            d = display.status_dict(state, store.unblinded())
            d["log"] = log
            _emit_json(d)
        else:
            display.render_status(state, _console(), store.unblinded())
            typer.echo(_log_line(log))


def unblind_cmd(
    session: Path = typer.Argument(..., help="Session file."),
    output: Path = typer.Option(..., "--output", "-o", help="Rollout table to write (.parquet)."),
    key: Optional[Path] = typer.Option(None, "--key", help="The scientist's key file written by `lbmstats plan`."),
    force: bool = typer.Option(False, "--force", help="Unblind although the session is not finished."),
    include_incomplete: bool = typer.Option(False, "--include-incomplete",
                                            help="Also export bundles that did not enter the live tests."),
    evaluator: Optional[str] = typer.Option(None, "--evaluator"),
) -> None:
    """Reveal which code is which policy (needs the key) and export the rollouts for `lbmstats compare`."""
    from lbmstats.atomic import check_output_path
    from lbmstats.entry import printable
    from lbmstats.schema import write_rollouts
    from lbmstats.session.export import export_table
    from lbmstats.session.keyfile import load_key

    if output.suffix.lower() not in (".parquet", ".pq"):
        raise SessionError(f"{output}: the export is Parquet; use a .parquet name")
    if key is None:
        raise SessionError("unblind needs the scientist's key file written by `lbmstats plan`: --key session.key")
    check_output_path(output, "--output")  # before the session is touched
    with _open(session) as store:
        skey = load_key(key)
        store.check_key(skey)
        exported: dict[str, Export] = {}  # set inside the write transaction
        logged: dict[str, str] = {}

        def prepare(state: SessionState) -> dict[str, Any]:  # runs inside the write transaction of the unblind entry
            if not state.finished and not force:
                raise SessionError(f"{session}: the session is not finished ({state.counted} of {store.plan.n_max} "
                                   "bundles, some pairs undecided); pass --force to unblind anyway")
            exp = export_table(state, skey.mapping, include_incomplete=include_incomplete,
                               key_fingerprint=skey.fingerprint)
            if exp.table.empty:
                raise SessionError(f"{session}: no recorded outcomes to export")
            exported["exp"] = exp
            return {"output": str(output), "rows": int(len(exp.table)), "bundles": state.counted}

        def write(entry: Entry, head: str) -> None:
            exported["exp"].table["log_head"] = head
            logged["head"] = head
            write_rollouts(exported["exp"].table, output)

        entry = store.unblind(skey, evaluator or _default_evaluator(), prepare, write)
        exp = exported["exp"]
        from rich.table import Table
        from rich.text import Text

        t = Table(title="blind codes revealed", title_justify="left")
        t.add_column("code")
        t.add_column("policy")
        for c in store.plan.codes:
            t.add_row(Text(printable(c)), Text(printable(exp.mapping[c])))  # data, never markup
        console = _console()
        console.print(t)
        console.print(f"wrote {output}: {len(exp.table)} rollouts of {exp.table['bundle'].nunique()} bundles",
                      markup=False)
        if exp.left_out:
            console.print(f"left out {exp.left_out} rollout(s) of bundles that did not enter the live tests "
                          "(--include-incomplete exports them)", markup=False)
        console.print(f"unblinding logged as entry #{entry.id}, countersigned with key {skey.fingerprint}; "
                      f"log head {logged['head'][:16]}", markup=False)


def power_cmd(
    pa: Optional[float] = typer.Option(None, "--pa", help="Success rate of policy A (one pair)."),
    pb: Optional[float] = typer.Option(None, "--pb", help="Success rate of policy B (one pair)."),
    p: Optional[str] = typer.Option(None, "--p", help="Success rates of all k policies of a session, e.g. 0.5,0.6,0.8."),
    n_max: Optional[int] = typer.Option(None, "--n-max", help="Budget in bundles."),
    policies: int = typer.Option(2, "--policies", help="Policies in the session (Bonferroni over the pairs; with --pa/--pb)."),
    alpha: float = typer.Option(0.05, "--alpha", help="Family-wise error rate."),
    target_power: Optional[float] = typer.Option(None, "--target-power",
                                                 help="Find the least n_max with this power (with --p: of the full ranking)."),
    correction: SessionCorrection = typer.Option(SessionCorrection.holm, "--correction",
                                                 help="With --p: the session's family correction."),
    sessions: Optional[int] = typer.Option(
        None, "--sessions", help="With --p: simulated sessions (seeded; default 20000, 5000 per n_max tried by --target-power)."),
    seed: int = typer.Option(0, "--seed", help="With --p: seed of the simulation."),
    fmt: OutFormat = typer.Option(OutFormat.table, "--format"),
) -> None:
    """Power and expected bundles: one pair (exact DP), or a whole k-policy session (--p)."""
    from lbmstats.lai import N_MAX_LIMIT
    from lbmstats.session.power import least_n_max, pair_power

    if n_max is not None and not 1 <= n_max <= N_MAX_LIMIT:
        raise SessionError(f"--n-max must be between 1 and {N_MAX_LIMIT} bundles (got {n_max})")
    if (n_max is None) == (target_power is None):
        raise SessionError("give exactly one of --n-max (compute power) or --target-power (find n_max)")
    if p is not None:
        if pa is not None or pb is not None:
            raise SessionError("give either --p (a whole session) or --pa and --pb (one pair), not both")
        _session_power_cmd(p, n_max, alpha, target_power, correction.value, sessions, seed, fmt)
        return
    if pa is None or pb is None:
        raise SessionError("give --pa and --pb (one pair) or --p 0.5,0.6,0.8 (a whole session)")
    if target_power is not None:
        from rich.progress import Progress

        with Progress(transient=True, console=_stderr_console(), disable=not sys.stderr.isatty()) as prog:
            task = prog.add_task("searching n_max", total=None)
            res = least_n_max(pa, pb, target_power, k=policies, alpha=alpha,
                              progress=lambda n: prog.update(task, description=f"trying n_max={n}"))
    else:
        assert n_max is not None  # exactly one of --n-max and --target-power (checked above)
        res = pair_power(pa, pb, n_max, k=policies, alpha=alpha)
    if fmt is OutFormat.json:
        d = res.to_dict()
        if target_power is not None:
            d["target_power"] = target_power
        _emit_json(d)
        return
    lines = []
    if target_power is not None:
        lines.append(f"least n_max with P(declare the better policy) >= {target_power:g}: {res.n_max} bundles")
    lines += [f"pair with p_a={res.p_a:g}, p_b={res.p_b:g}; {res.k} policies -> alpha per pair "
              f"{res.alpha_pair:.4g}; n_max={res.n_max}",
              f"P(decide a>b) = {res.p_a_better:.4f}",
              f"P(decide b>a) = {res.p_b_better:.4f}",
              f"P(undecided)  = {res.p_undecided:.4f}",
              f"P(decide)     = {res.p_decide:.4f}",
              f"expected bundles until this pair stops = {res.expected_bundles:.2f} (n_max counted when undecided)",
              f"exact worst-case false-decision probability per pair = {res.type_one_error:.4g} "
              f"(<= {res.alpha_pair:.4g})"]
    for line in lines:
        typer.echo(line)


def _session_power_cmd(p: str, n_max: Optional[int], alpha: float, target_power: Optional[float],
                       correction: Correction, sessions: Optional[int], seed: int, fmt: OutFormat) -> None:
    from lbmstats.session.power import least_n_max_session, session_power

    try:
        rates = [float(x) for x in p.split(",") if x.strip()]
    except ValueError:
        raise SessionError(f"--p '{p}': expected comma-separated success rates, e.g. 0.5,0.6,0.8") from None
    if target_power is not None:
        from rich.progress import Progress

        with Progress(transient=True, console=_stderr_console(), disable=not sys.stderr.isatty()) as prog:
            task = prog.add_task("searching n_max", total=None)
            res = least_n_max_session(rates, target_power, alpha=alpha, correction=correction,
                                      n_sessions=sessions or 5000, seed=seed,
                                      progress=lambda n: prog.update(task, description=f"trying n_max={n}"))
    else:
        assert n_max is not None  # exactly one of --n-max and --target-power (checked by power_cmd)
        res = session_power(rates, n_max, alpha=alpha, correction=correction, n_sessions=sessions or 20000, seed=seed)
    if fmt is OutFormat.json:
        d = res.to_dict()
        if target_power is not None:
            d["target_power"] = target_power
        _emit_json(d)
        return
    names = [f"P{i + 1}({x:g})" for i, x in enumerate(res.p)]
    lines = []
    if target_power is not None:
        lines.append(f"least n_max with P(full ranking) >= {target_power:g}: {res.n_max} bundles "
                     "(simulation estimate)")
    lines.append(f"{len(res.p)} policies, n_max={res.n_max}, family-wise alpha {res.alpha:g}, correction "
                 f"{res.correction}, Lai {res.mode}; seeded simulation of {res.n_sessions} sessions (seed {res.seed}), "
                 "± one standard error")
    for row in res.pairs:
        line = (f"{names[row['a']]} vs {names[row['b']]}: P(decide) {row['p_decide']:.4f} ± {row['p_decide_se']:.4f}, "
                f"P(correct) {row['p_correct']:.4f}, E[bundles] {row['expected_bundles']:.1f} ± "
                f"{row['expected_bundles_se']:.1f}")
        if "exact_p_decide" in row:
            line += f" (exact DP: P(decide) {row['exact_p_decide']:.4f}, E[bundles] {row['exact_expected_bundles']:.1f})"
        lines.append(line)
    lines += [f"P(every pair decided) = {res.p_all_decided:.4f} ± {res.p_all_decided_se:.4f}",
              f"P(full ranking, every pair in its true direction) = {res.p_full_ranking:.4f} ± {res.p_full_ranking_se:.4f}",
              f"expected bundles until every pair is decided = {res.expected_bundles:.1f} ± {res.expected_bundles_se:.1f} "
              "(n_max counted when some pair is not)"]
    for line in lines:
        typer.echo(line)


def _stderr_console() -> Console:
    from rich.console import Console

    return Console(stderr=True)


def qa_cmd(
    primary: Path = typer.Argument(..., help="First rater's rollout table."),
    review: Path = typer.Argument(..., help="Second rater's rollout table (the same rollouts, re-scored)."),
    key: Optional[str] = typer.Option(None, "--key", help="Columns identifying a rollout (default: "
                                      "domain,condition,task,policy,trial, those present in both)."),
    level: float = typer.Option(0.95, "--level", help="Confidence level of the intervals."),
    fmt: OutFormat = typer.Option(OutFormat.table, "--format"),
    corrections: Optional[Path] = typer.Option(None, "--corrections", help="Write the rollouts to correct as CSV."),
) -> None:
    """Rubric QA: discrepancy rates and Cohen's kappa between two raters, and what to correct."""
    from lbmstats.atomic import atomic_write, check_output_path
    from lbmstats.safecsv import guard_frame
    from lbmstats.session.qa import compare_raters, read_for_qa, render_qa

    if corrections is not None:
        check_output_path(corrections, "--corrections")
    keys = [c.strip() for c in key.split(",") if c.strip()] if key else None
    a = read_for_qa(primary)
    b = read_for_qa(review)
    res = compare_raters(a, b, key=keys, level=level, sources=(str(primary), str(review)))
    if corrections is not None:
        text = guard_frame(res.corrections).to_csv(index=False)
        atomic_write(corrections, lambda f: f.write(text.encode()), what="--corrections")
    if fmt is OutFormat.json:
        _emit_json(res.to_dict())
    else:
        render_qa(res, _console())


def register(app: typer.Typer) -> None:
    """Add the session commands (plan, sequential, record, status, unblind, power, qa) to the main app.

    Parameters
    ----------
    app : typer.Typer
        The `lbmstats` app (lbmstats/cli.py).
    """
    app.command("plan", context_settings={"allow_extra_args": True})(plan_cmd)
    app.command("sequential")(sequential_cmd)
    app.command("record")(record_cmd)
    app.command("status")(status_cmd)
    app.command("unblind")(unblind_cmd)
    app.command("power")(power_cmd)
    app.command("qa")(qa_cmd)
