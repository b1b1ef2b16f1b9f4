"""Start-up of `lbmstats status` / `record` (issue 11): the heavy libraries stay unimported.

An operator's tablet script starts one process per outcome, so what these commands import is what
they cost. Wall-clock is measured in benchmarks/bench_startup.py; here the *set* of modules is
checked, in one fresh interpreter that runs `record` (opening and completing a bundle) and
`status` (with the dependence check over recorded bundles) in-process.
"""

from __future__ import annotations

import json
import subprocess
import sys

from session_testutil import cli_env, make_session

# never needed to record an outcome or show the blind status
NOT_AT_START = ("pandas", "pyarrow", "scipy.stats", "scipy.optimize", "statsmodels", "numba", "altair",
                "vl_convert", "matplotlib", "yaml", "lbmstats.lai", "lbmstats.compare", "lbmstats.schema")

_PROBE = r"""
import json, sys
from lbmstats.cli import main

def run(*args):
    try:
        main(list(args))
    except SystemExit as e:
        assert e.code in (0, None), (args, e.code)

session, codes = sys.argv[1], sys.argv[2].split(",")
run("record", session, "--bundle", "3", "--code", codes[0], "--success", "yes")
after_record = sorted(m for m in sys.modules)
run("record", session, "--bundle", "3", "--code", codes[1], "--success", "no")  # completes a bundle: a table
run("status", session)
run("status", session, "--format", "json")
sys.stderr.write("\nMODULES " + json.dumps({"record": after_record, "all": sorted(sys.modules)}) + "\n")
"""


def test_record_and_status_import_no_heavy_module(tmp_path):
    p = tmp_path / "s.lbms"
    store = make_session(p, policies=("A", "B"), n_max=10)
    codes = list(store.plan.codes)
    for b in (1, 2):
        for c, ok in zip(codes, (True, False)):
            store.record(b, c, success=ok, evaluator="t", station="s")
    store.close()
    r = subprocess.run([sys.executable, "-c", _PROBE, str(p), ",".join(codes)], capture_output=True, text=True,
                       env=cli_env(), timeout=300)
    assert r.returncode == 0, r.stderr
    assert "pairs after 3 complete bundle(s)" in r.stdout and "log:" in r.stdout
    line = [x for x in r.stderr.splitlines() if x.startswith("MODULES ")][-1]
    mods = json.loads(line[len("MODULES "):])
    for name in ("record", "all"):
        loaded = set(mods[name])
        heavy = [m for m in NOT_AT_START if m in loaded]
        assert not heavy, f"{name}: {heavy}"
    assert "rich" not in set(mods["record"])  # an outcome that completes nothing draws no table
    assert "lbmstats.dependence" in set(mods["all"])  # status did run the dependence check
