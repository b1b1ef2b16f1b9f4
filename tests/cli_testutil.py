"""Run a CLI's entry function in this process, as a user would run the command.

A subprocess per case pays the interpreter start and the imports of numpy, scipy, pandas and altair
every time (4-8 s each on a loaded 2-core machine); in-process the imports are paid once per test
worker. The result has the fields of `subprocess.CompletedProcess` (returncode, stdout, stderr), so
a test reads the same either way. Keep a few true subprocess tests for what only a process shows
(the exit status of the console script, no traceback on stderr, signals, what is imported).
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


class _Stream(io.TextIOWrapper):
    """A text stream with a binary `.buffer`, like sys.stdout (some writers use the buffer)."""

    def __init__(self) -> None:
        super().__init__(io.BytesIO(), encoding="utf-8", errors="replace", write_through=True)

    def text(self) -> str:
        self.flush()
        # universal newlines, as subprocess.run(text=True) decodes a child's output
        return self.buffer.getvalue().decode("utf-8", "replace").replace("\r\n", "\n").replace("\r", "\n")

    def isatty(self) -> bool:
        return False


def run_main(main: Callable[..., Any], *args: Any, cwd: str | Path | None = None) -> subprocess.CompletedProcess:
    """Call ``main(argv)`` with stdout and stderr captured and, if given, ``cwd`` as the working
    directory; the exit code is main's return value or its SystemExit code (0 for None)."""
    argv = [str(a) for a in args]
    out, err = _Stream(), _Stream()
    old = os.getcwd()
    code: Any = 0
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as e:
                code = e.code
    finally:
        os.chdir(old)
    if code is None:
        code = 0
    elif not isinstance(code, int):  # SystemExit("message"): Python prints it and exits 1
        err.write(f"{code}\n")
        code = 1
    return subprocess.CompletedProcess(argv, code, out.text(), err.text())


def lbmstats(*args: Any, cwd: str | Path | None = None) -> subprocess.CompletedProcess:
    """`lbmstats ARGS` in this process."""
    from lbmstats.cli import main

    return run_main(main, *args, cwd=cwd)


def run_subprocess(module: str, args: Sequence[Any], cwd: str | Path | None = None,
                   timeout: float = 300) -> subprocess.CompletedProcess:
    """`python -m MODULE ARGS` as a separate process (for the few tests that need a real one)."""
    import sys

    return subprocess.run([sys.executable, "-m", module, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)
