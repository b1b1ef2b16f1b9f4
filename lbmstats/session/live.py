"""`lbmstats sequential`: the terminal loop an operator keeps open beside the robot.

Each turn re-reads the session (so entries made meanwhile by another operator or by `record`
count), shows the next open slot (bundle, initial condition, blind code), reads one answer and
commits it before acknowledging it ("recorded #id"). A kill at any moment therefore loses at most
the answer being typed, and the next start resumes at the first open slot.
"""

from __future__ import annotations

import signal
import threading
from datetime import datetime
from typing import TYPE_CHECKING, Callable

from lbmstats.session import display
from lbmstats.session.errors import SessionError
from lbmstats.session.model import Entry
from lbmstats.session.parse import outcome_contradiction, parse_milestones
from lbmstats.session.state import SessionState
from lbmstats.session.store import SessionStore, utc_now

if TYPE_CHECKING:  # `record` imports this module for `_ack`; rich loads with the console that is passed in
    from rich.console import Console

PROMPT_KEYS = ("[y] success  [n] failure  [f] infra failure (robot fault)  [x] invalid  [u] undo last  "
               "[p] pause  [q] quit")


class _Quit(Exception):
    pass


def run_live(store: SessionStore, console: Console, evaluator: str, station: str,
             continue_after_stop: bool = False, ask: Callable[[str], str] = input) -> int:
    """Run the live loop of `lbmstats sequential` until the session finishes or the operator quits.

    Each rollout's outcome is saved (hash-chained) before the next is asked for; quitting
    (q, Ctrl-C, end of input) loses no acknowledged entry.

    Parameters
    ----------
    store : SessionStore
        The open session.
    console : rich.console.Console
        Where to print.
    evaluator : str
        The operator, recorded in every entry.
    station : str
        The station, recorded in every entry (undo retracts this station's last entry).
    continue_after_stop : bool
        Keep recording after every pair is decided (extra data that cannot change the decisions).
    ask : callable
        Reads one answer given a prompt (default `input`).

    Returns
    -------
    int
        The exit code (0).
    """
    # Ctrl-C must quit cleanly even when the process inherited SIGINT as ignored (a program started
    # in the background by a non-interactive shell does): restore Python's KeyboardInterrupt handler.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    out = _Out(console)
    plan = store.plan
    for line in display.plan_lines(plan):
        out.line(line)
    if store.unblinded():
        out.line("WARNING: this session has been unblinded; outcomes recorded now are not blind")
    state = store.state()
    out.line(display.progress_line(state))
    if state.counted:
        out.tables(state)
    announced = False  # STOP / END already printed after the last entry
    try:
        while True:
            state = store.state()
            if state.finished and not continue_after_stop:
                if not announced:
                    for line in display.stop_lines(state):
                        out.line(line)
                if state.stopped:
                    out.line("The session is decided; `lbmstats sequential --continue-after-stop` records "
                             "more (it will not change the decision).")
                return 0
            slot = state.next_slot()
            if slot is None:
                out.line("every slot of every bundle is recorded; nothing left to run")
                for line in display.stop_lines(state):
                    out.line(line)
                return 0
            out.line("")
            extra = " (after the decision: extra data, does not change it)" if state.stopped else ""
            out.line(f"== bundle {slot.bundle} of {plan.n_max} | initial condition "
                     f"{plan.initial_conditions[slot.bundle - 1]} | rollout {slot.position} of {plan.k} | "
                     f"code {slot.code}{extra}")
            failed = [e for e in state.attempts(slot.bundle, slot.code) if e.status != "ok"]
            if failed:
                out.line(f"re-run: {len(failed)} earlier attempt(s) of this rollout marked "
                         f"{', '.join(str(e.status) for e in failed)}")
            started = utc_now()
            answer = _ask(ask, f"{PROMPT_KEYS}\noutcome of {slot.code}> ").strip().lower()
            if answer in ("q", "quit"):
                raise _Quit
            if answer in ("p", "pause"):
                _ask(ask, "paused; press Enter to resume> ")
                continue
            if answer in ("u", "undo"):
                _undo(store, out, ask, evaluator, station)
                continue
            if answer in ("y", "yes", "n", "no"):
                status, success = "ok", answer.startswith("y")
            elif answer in ("f", "x"):
                status, success = ("infra_failure" if answer == "f" else "invalid"), None
            else:
                out.line(f"unknown answer '{answer}'; type one of y n f x u p q")
                continue
            milestones = None
            if status == "ok" and plan.milestones:
                milestones = _ask_milestones(ask, out, plan.milestones)
                if milestones is None:
                    out.line("cancelled; nothing recorded")
                    continue
            try:
                entry, before, after = store.record(
                    slot.bundle, slot.code, status=status, success=success, milestones=milestones,
                    evaluator=evaluator, station=station, started_at=started,
                    duration_s=_seconds_since(started), continue_after_stop=continue_after_stop)
            except SessionError as e:  # e.g. another operator filled this slot meanwhile
                out.line(f"not recorded: {e}")
                continue
            out.line(_ack(entry))
            contradiction = outcome_contradiction(entry.success, entry.milestones)
            if entry.status == "ok" and contradiction:
                out.line(f"note: {contradiction}; check the answers (u undoes them)")
            if after.counted > before.counted:
                out.tables(after)
                if after.finished and not before.finished:
                    for line in display.stop_lines(after):
                        out.line(line)
                    announced = True
                elif after.undecidable and not before.undecidable:
                    out.line("note: " + display.undecidable_line(after))
    except (_Quit, EOFError, KeyboardInterrupt):
        out.line("")
        out.line("quit: every acknowledged entry is saved; `lbmstats sequential` resumes here")
        return 0


def _ask(ask: Callable[[str], str], prompt: str) -> str:
    return ask(prompt)


def _ask_milestones(ask: Callable[[str], str], out: "_Out", names: tuple[str, ...]) -> list[bool] | None:
    while True:
        raw = _ask(ask, f"milestones {', '.join(names)} (e.g. {'1' * len(names)} or "
                        f"{','.join('1' for _ in names)}; c = cancel)> ").strip()
        if raw.lower() in ("c", "cancel"):
            return None
        try:
            return parse_milestones(raw, len(names))
        except SessionError as e:
            out.line(str(e))


def _undo(store: SessionStore, out: "_Out", ask: Callable[[str], str], evaluator: str, station: str) -> None:
    state = store.state()
    mine = [e for e in state.active if e.station == station]
    if not mine:
        out.line(f"nothing to undo from station '{station}'")
        return
    last = mine[-1]
    if _ask(ask, f"undo entry #{last.id} ({_describe(last)})? [y/N]> ").strip().lower() not in ("y", "yes"):
        out.line("undo cancelled")
        return
    try:
        undo, target, _after = store.undo_last(evaluator=evaluator, station=station)
    except SessionError as e:
        out.line(f"not undone: {e}")
        return
    out.line(f"undone #{target.id} ({_describe(target)}) by entry #{undo.id}")


def _describe(e: Entry) -> str:
    if e.status != "ok":
        what = f"marked {e.status}"
    else:
        what = f"success={'yes' if e.success else 'no'}"
        if e.milestones is not None:
            what += " milestones " + "".join("1" if m else "0" for m in e.milestones)
    return f"bundle {e.bundle}, code {e.code}, {what}"


def _ack(e: Entry) -> str:
    return f"recorded #{e.id}: {_describe(e)}"


def _seconds_since(iso: str) -> float:
    return round((datetime.fromisoformat(utc_now()) - datetime.fromisoformat(iso)).total_seconds(), 3)


class _Out:
    def __init__(self, console: Console):
        self.console = console

    def line(self, text: str) -> None:
        self.console.print(text, markup=False, highlight=False)

    def tables(self, state: SessionState) -> None:
        self.console.print(display.pairs_table(state))
        self.console.print(display.codes_table(state, state.letters() if state.stopped else None))
