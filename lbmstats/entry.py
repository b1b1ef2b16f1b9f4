"""What every console entry point (lbmstats, lbmstats-sim, lbmstats-policy) does the same way.

- SIGINT: a program started in the background by a non-interactive shell (`lbmstats compare … &`
  in a script) inherits SIGINT as *ignored*, and Python then never raises KeyboardInterrupt.
  `run_typer` restores Python's handler, so Ctrl-C / `kill -INT` always quits, with one
  "<prog>: interrupted" line and exit code 130. CPython 3.11 marks a KeyboardInterrupt as
  unhandled when it leaves code run by exec() of a string (scipy does that while importing), even
  when we catch it later, and then (run as `python -m …`) ends the process by SIGINT instead of
  with our exit code (a trade-off: see there);
  `forget_handled_interrupt` clears that mark.
- A user error (lbmstats.errors.UserError, the one base class of every error a person can fix,
  in all three CLIs) is printed as one line "<prog>: error: …" (`error_line`), exit code 2.
- Warnings (ours and those of pandas, numpy, ...) are printed as one line "<prog>: warning: …".
- Text that came from data (policy, task, condition names) and is printed to a terminal goes
  through `printable`: control characters (terminal escape sequences, newlines) are shown as
  escapes, never sent to the terminal.
"""

from __future__ import annotations

import re
import signal
import sys
import threading
import warnings
from typing import Any, Sequence

INTERRUPTED_EXIT = 130

# C0/C1 controls (ESC starts terminal escape sequences), DEL, the Unicode line/paragraph
# separators and the bidirectional overrides/isolates (which reorder what a terminal shows).
_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def printable(text: object) -> str:
    """`text` as one line that a terminal shows literally: unsafe characters become \\xNN / \\uNNNN.

    Parameters
    ----------
    text : object
        Any value (its str()).

    Returns
    -------
    str
        The text with C0/C1 control characters (newlines included), line separators and
        bidirectional controls escaped.
    """
    def esc(m: re.Match[str]) -> str:
        c = ord(m.group())
        return f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}"

    return _UNSAFE.sub(esc, str(text))


def error_line(prog: str, message: object) -> str:
    """The one form in which every CLI reports a user error: '<prog>: error: <message>', printable.

    Parameters
    ----------
    prog : str
        The program name (lbmstats, lbmstats-sim, lbmstats-policy).
    message : object
        The error (its str()).

    Returns
    -------
    str
        The line.
    """
    return f"{prog}: error: {printable(message)}"


def markup_safe(text: object) -> str:
    """`printable(text)` with rich markup escaped: for strings that a rich console renders.

    Parameters
    ----------
    text : object
        Any value (its str()).

    Returns
    -------
    str
        The escaped text.
    """
    from rich.markup import escape

    return escape(printable(text))


def restore_sigint() -> None:
    """Make SIGINT raise KeyboardInterrupt even when the process inherited it as ignored."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)


def forget_handled_interrupt() -> None:
    """Tell CPython that the KeyboardInterrupt it saw leave an exec() was handled after all.

    An interrupt that arrives while a library runs exec("…") (scipy's array-API shim does, at
    import) sets the interpreter's "unhandled KeyboardInterrupt" flag even though we catch it; run
    as `python -m …`, the process then ends by SIGINT (a parent sees returncode -2) instead of with
    our exit code 130. The console scripts exit with 130 either way. CPython 3.11-3.13 reset that
    flag at the start of every exec() of source code, so running one empty exec() clears it.

    A trade-off, chosen for one behaviour on every entry: a process killed by SIGINT also stops a
    calling shell loop (`while …; do python -m lbmstats …; done`), one that exits 130 may not; our
    console scripts have always exited 130, and now `python -m` does too. On 3.14 and later the flag
    lives elsewhere and this does nothing (a `python -m` run may then end by SIGINT; a shell shows
    $? = 130 either way).
    """
    exec("pass", {})  # a constant: what matters is exec's reset of the flag


def one_line_warnings(prog: str) -> None:
    """Show every warning as one line on stderr: '<prog>: warning: <first line of the message>'.

    Parameters
    ----------
    prog : str
        The program name.
    """
    def show(message: Any, category: type, filename: str, lineno: int, file: Any = None,
             line: str | None = None) -> None:
        text = str(message).strip().splitlines()
        out = file if file is not None else sys.stderr
        try:
            out.write(f"{prog}: warning: {printable(text[0] if text else category.__name__)}\n")
        except (OSError, ValueError):
            pass

    warnings.showwarning = show


def run_typer(app: Any, argv: Sequence[str] | None, prog: str) -> int:
    """Run a typer app in non-standalone mode with SIGINT restored and one-line warnings.

    An interrupt (KeyboardInterrupt, which typer turns into exit code 130) prints one
    '<prog>: interrupted' line. Other exceptions (user errors, click usage errors) propagate to the
    caller, which reports them in its own format.

    Parameters
    ----------
    app : typer.Typer
        The app.
    argv : sequence of str or None
        Arguments without the program name; None reads sys.argv.
    prog : str
        The program name.

    Returns
    -------
    int
        The exit code (130 when interrupted).
    """
    restore_sigint()
    before = warnings.showwarning
    one_line_warnings(prog)
    try:
        code = app(args=list(argv) if argv is not None else None, prog_name=prog, standalone_mode=False)
    except KeyboardInterrupt:
        code = INTERRUPTED_EXIT
    finally:
        warnings.showwarning = before  # in-process callers (tests) get their own hook back
    if code == INTERRUPTED_EXIT:
        forget_handled_interrupt()
        sys.stderr.write(f"{prog}: interrupted\n")
    return code if isinstance(code, int) else 0
