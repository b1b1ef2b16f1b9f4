"""The test suite's slowest tests, and how long the quick set and the whole suite take.

    .venv/bin/python benchmarks/bench_suite.py             # quick set (-m "not slow")
    .venv/bin/python benchmarks/bench_suite.py --all       # the whole suite, as CI runs it
    .venv/bin/python benchmarks/bench_suite.py --top 40 -- tests/session   # any pytest arguments
    .venv/bin/python benchmarks/bench_suite.py --workers 0 -- tests/test_lai.py   # one process

Runs pytest as scripts/test.sh does (--workers processes, default 2, pytest-xdist --dist loadgroup)
and prints the wall time, the load average before and after (the machine is shared: compare runs at
similar load), the slowest test phases as pytest's --durations reports them (wall), and the test
phases with the most CPU time (benchmarks/suite_cpu_plugin.py: this process and its waited-for
children, which moves little with the load). The total CPU time divided by the workers is a floor
for the wall time on an otherwise idle machine with that many cores.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--all", action="store_true", help="the whole suite (default: the quick set)")
    ap.add_argument("--top", type=int, default=25, help="how many of the slowest test phases to list")
    ap.add_argument("--workers", type=int, default=int(os.environ.get("PYTEST_WORKERS", "2")),
                    help="pytest-xdist processes, as scripts/test.sh (0: one process)")
    ap.add_argument("pytest_args", nargs="*", help="extra pytest arguments (after --)")
    args = ap.parse_args()
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--durations={args.top}",
           "-p", "suite_cpu_plugin", f"--cpu-top={args.top}"]
    if args.workers > 0:
        cmd += ["-n", str(args.workers), "--dist", "loadgroup", "--no-loadscope-reorder"]
    if not args.all:
        cmd += ["-m", "not slow"]
    cmd += args.pytest_args
    path = os.pathsep.join(p for p in (str(ROOT / "benchmarks"), str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYTHONHASHSEED="0", PYTHONPATH=path,
               LBMSTATS_CACHE_DIR=os.environ.get("LBMSTATS_CACHE_DIR", str(ROOT / ".cache" / "lbmstats")))
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    out = proc.stdout
    m = re.search(r"slowest \d+ durations =+\n(.*?)\n(?=\S*\d+ (?:passed|failed)|=)", out, re.S)
    print(f"{'whole suite' if args.all else 'quick set'}: {wall:.0f} s wall, exit {proc.returncode}, "
          f"load average {load0:.1f} -> {load1:.1f} on {os.cpu_count()} cores, {args.workers or 1} process(es)")
    summary = [ln for ln in out.splitlines() if re.search(r"\d+ (passed|failed)", ln)]
    if summary:
        print(summary[-1].strip("= "))
    if m:
        print(f"slowest {args.top} test phases (wall):")
        print(m.group(1))
    cpu = re.search(r"=+ (cpu time: .*?) =+\n(.*?)(?:\n=|\Z)", out, re.S)
    if cpu:
        print(cpu.group(1))
        print(f"most CPU time, {args.top} test phases:")
        print(cpu.group(2).rstrip())
    return proc.returncode


if __name__ == "__main__":
    raise SystemExit(main())
