"""Start-up of the `lbmstats` CLI: a whole process per call, as an operator's tablet script pays it.

Times (median of --runs fresh processes) `lbmstats --version`, `lbmstats status S` (the table;
also with --format json, whose numbers stay scipy's) and `lbmstats record S ...` on a throwaway two-policy session in a temporary folder, against a bare
`python -c pass`, and prints for each the wall-clock and CPU (user + sys) milliseconds, their
ratio to the bare interpreter, and the heavy modules the command imported. On a loaded machine
the wall clock mostly measures the queue for a core; the CPU time and the ratios travel better.

The children run with bytecode caching on (PYTHONDONTWRITEBYTECODE removed from their
environment, one untimed warm-up round), as an installed package runs; --no-bytecode-cache keeps
the variable when it is set, so every lbmstats module is compiled again in every process.

Each `record` adds one outcome (success on both codes of a bundle, so the session never stops);
the session is planned with enough bundles for every run. The commands run as
`python -m lbmstats.cli ...` with the interpreter running this script (the console script
`lbmstats` does the same import, `lbmstats.cli:main`).

A second table prices the libraries these commands import or used to, each alone in a fresh
`python -c "import ..."` (same runs, interleaved with the bare interpreter): numpy (which `status`
and `record` no longer import; --format json and holm / shaffer sessions still do), typer, typer's
parameter conversion through pydantic (typer >= 0.29 converts every non-flag parameter with a
pydantic TypeAdapter), rich (the tables), and scipy.special, which the status table no longer
imports (lbmstats/exact_tails.py) but --format json still does.

Run: .venv/bin/python benchmarks/bench_startup.py [--runs 15] [--no-libraries]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HEAVY = ("pandas", "pyarrow", "scipy", "scipy.stats", "scipy.special", "statsmodels", "numba", "altair",
         "vl_convert", "matplotlib", "yaml", "numpy", "rich", "pydantic")

# what the commands' remaining start-up is made of: each library alone, as a fresh process
LIBRARIES = (
    ("import numpy", "import numpy"),
    ("import typer", "import typer"),
    ("import pydantic + TypeAdapter", "import pydantic; pydantic.TypeAdapter(int).validate_python('1')"),
    ("import rich.table", "import rich.console, rich.table"),
    ("import scipy.special", "import scipy.special"),
)

# prints the heavy modules a command imported (run in a separate process, not timed)
_PROBE = """
import sys
from lbmstats.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
finally:
    sys.stderr.write("\\nHEAVY " + ",".join(m for m in {heavy!r} if m in sys.modules) + "\\n")
    sys.stderr.write("FROM " + sys.modules["lbmstats"].__file__ + "\\n")
"""


def _env(bytecode_cache: bool) -> dict[str, str]:
    """The children import lbmstats from this checkout (they run in a temporary folder)."""
    env = dict(os.environ)
    if bytecode_cache:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _time(args: list[str], env: dict[str, str], cwd: str) -> tuple[float, float, int]:
    """Wall and CPU seconds of one child process, and its exit code."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    rc = subprocess.run(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=cwd,
                        check=False).returncode
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), rc


def _heavy(argv: list[str], env: dict[str, str], cwd: str) -> str:
    r = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY), *argv], capture_output=True, text=True,
                       env=env, cwd=cwd, check=False)
    line = [x for x in r.stderr.splitlines() if x.startswith("HEAVY ")]
    src = [x[5:] for x in r.stderr.splitlines() if x.startswith("FROM ")]
    want = str(Path(__file__).resolve().parents[1] / "lbmstats" / "__init__.py")
    if src and src[-1] != want:
        raise SystemExit(f"the children imported {src[-1]}, not {want}")
    return line[-1][6:] if line else "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=15, help="fresh processes per command (median)")
    ap.add_argument("--no-libraries", action="store_true", help="skip the table of library import costs")
    ap.add_argument("--no-bytecode-cache", action="store_true",
                    help="keep PYTHONDONTWRITEBYTECODE for the children (if set)")
    args = ap.parse_args()
    env = _env(not args.no_bytecode_cache)
    cli = [sys.executable, "-m", "lbmstats.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        session = str(Path(tmp) / "s.lbms")
        subprocess.run([*cli, "plan", "--policies", "A", "B", "--task", "t", "--bundles", str(args.runs + 3),
                        "-o", session], check=True, capture_output=True, env=env, cwd=tmp)
        status = json.loads(subprocess.run([*cli, "status", session, "--format", "json"], check=True,
                                           capture_output=True, text=True, env=env, cwd=tmp).stdout)
        codes = status["codes"]
        slots = iter((b, c) for b in range(1, args.runs + 4) for c in codes)
        cases: list[tuple[str, list[str] | None]] = [
            ("python -c pass", None),
            ("lbmstats --version", ["--version"]),
            ("lbmstats status S", ["status", session]),
            ("lbmstats status S --json", ["status", session, "--format", "json"]),
            ("lbmstats record S ...", ["record", session]),  # bundle/code appended per run
        ]
        walls: dict[str, list[float]] = {name: [] for name, _ in cases}
        cpus: dict[str, list[float]] = {name: [] for name, _ in cases}
        for run in range(args.runs + 1):  # interleaved, so that load changes hit every command alike
            for name, argv in cases:
                if argv is None:
                    cmd = [sys.executable, "-c", "pass"]
                elif argv[0] == "record":
                    b, c = next(slots)
                    cmd = [*cli, *argv, "--bundle", str(b), "--code", c, "--success", "yes"]
                else:
                    cmd = [*cli, *argv]
                w, c_, rc = _time(cmd, env, tmp)
                if rc != 0:
                    raise SystemExit(f"{name}: exit code {rc} ({' '.join(cmd)})")
                if run == 0:
                    continue  # warm-up: writes the bytecode caches
                walls[name].append(w)
                cpus[name].append(c_)
        b, c = next(slots)
        heavy = {"lbmstats --version": _heavy(["--version"], env, tmp),
                 "lbmstats status S": _heavy(["status", session], env, tmp),
                 "lbmstats status S --json": _heavy(["status", session, "--format", "json"], env, tmp),
                 "lbmstats record S ...": _heavy(["record", session, "--bundle", str(b), "--code", c,
                                                  "--success", "yes"], env, tmp)}
    base_w = statistics.median(walls["python -c pass"])
    base_c = statistics.median(cpus["python -c pass"])
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    cache = "off" if args.no_bytecode_cache and os.environ.get("PYTHONDONTWRITEBYTECODE") else "on"
    print(f"CLI start-up, median of {args.runs} processes each ({os.cpu_count()} cores, load average {load:.1f}; "
          f"python {sys.version.split()[0]}; bytecode cache {cache})")
    print(f"{'command':26s} {'wall ms':>8s} {'x bare':>7s} {'cpu ms':>8s} {'x bare':>7s}  heavy modules imported")
    for name, _ in cases:
        w, c_ = statistics.median(walls[name]), statistics.median(cpus[name])
        print(f"{name:26s} {w * 1e3:8.0f} {w / base_w:7.1f} {c_ * 1e3:8.0f} {c_ / base_c:7.1f}  "
              f"{heavy.get(name, '-') or 'none'}")
    if not args.no_libraries:
        _libraries(args.runs, env)


def _libraries(runs: int, env: dict[str, str]) -> None:
    """CPU ms of each library's import alone, minus a bare interpreter's (the medians' difference)."""
    cases = [("python -c pass", "pass"), *LIBRARIES]
    cpus: dict[str, list[float]] = {name: [] for name, _ in cases}
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(runs + 1):
            for name, code in cases:
                _w, c_, rc = _time([sys.executable, "-c", code], env, tmp)
                if rc != 0:
                    raise SystemExit(f"{name}: exit code {rc}")
                if run:
                    cpus[name].append(c_)
    base = statistics.median(cpus["python -c pass"])
    print(f"\nlibraries alone, median of {runs} processes each: CPU ms above a bare interpreter ({base * 1e3:.0f} ms)")
    for name, _ in LIBRARIES:
        print(f"{name:32s} {(statistics.median(cpus[name]) - base) * 1e3:6.0f}")


if __name__ == "__main__":
    main()
