"""Start-up of `lbmstats status` / `record` (issue 11): the heavy libraries stay unimported.

An operator's tablet script starts one process per outcome, so what these commands import is what
they cost. Wall-clock is measured in benchmarks/bench_startup.py; here the *set* of modules is
checked, in one fresh interpreter that runs `record` (opening and completing a bundle) and
`status` (with the dependence check over recorded bundles; the table, then --format json) in-process.
"""

from __future__ import annotations

import json
import subprocess
import sys

from session_testutil import cli_env, make_session

# never needed to record an outcome or show the blind status
NOT_AT_START = ("pandas", "pyarrow", "scipy.stats", "scipy.optimize", "statsmodels", "numba", "altair",
                "vl_convert", "matplotlib", "yaml", "lbmstats.lai", "lbmstats.compare", "lbmstats.schema")
# nor to draw the status table (its Beta quantiles and dependence p-values: lbmstats.exact_tails;
# the log's replay and Lai's rule in pure Python: lbmstats.session.state, lbmstats.stopping_rule)
NOT_FOR_TABLE = ("scipy", "scipy.special", "numpy", "lbmstats.posteriors", "lbmstats.sequential_family")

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
after_table = sorted(m for m in sys.modules)
run("status", session, "--format", "json")  # the JSON's numbers are scipy's
sys.stderr.write("\nMODULES " + json.dumps({"record": after_record, "table": after_table,
                                             "all": sorted(sys.modules)}) + "\n")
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
    for name in ("record", "table"):
        heavy = [m for m in NOT_FOR_TABLE if m in set(mods[name])]
        assert not heavy, f"{name}: {heavy}"
    assert "rich" not in set(mods["record"])  # an outcome that completes nothing draws no table
    assert "lbmstats.dependence" in set(mods["table"])  # status did run the dependence check
    assert "lbmstats.exact_tails" in set(mods["table"])


def test_table_intervals_print_scipy_digits():
    """The status table's intervals come from lbmstats.exact_tails (no scipy): printed with 3
    decimals they are exactly scipy's (BetaPosterior.interval): every code of up to 60 bundles, and
    a spread of codes with 250 and 1000."""
    from lbmstats.posteriors import BetaPosterior
    from lbmstats.session.display import LEVEL, _posterior

    cases = [(s, n) for n in range(61) for s in range(n + 1)] + [(s, n) for n in (250, 1000) for s in range(0, n + 1, 37)]
    for s, n in cases:
        mean, (lo, hi) = _posterior(s, n, digits=3)
        post = BetaPosterior(s, n)
        assert mean == post.mean  # the table's own uniform-prior posterior is BetaPosterior's
        ref_lo, ref_hi = post.interval(LEVEL)
        assert f"{mean:.3f} [{lo:.3f}, {hi:.3f}]" == f"{post.mean:.3f} [{ref_lo:.3f}, {ref_hi:.3f}]", (s, n)
        assert abs(lo - ref_lo) < 1e-10 and abs(hi - ref_hi) < 1e-10
    assert _posterior(3, 10) == (BetaPosterior(3, 10).mean, tuple(BetaPosterior(3, 10).interval(LEVEL)))


def test_table_falls_back_to_scipy_at_a_rounding_boundary(monkeypatch):
    """A quantile within 1e-9 of a 3-decimal rounding boundary is taken from scipy instead."""
    import lbmstats.exact_tails as et
    from lbmstats.posteriors import BetaPosterior
    from lbmstats.session.display import LEVEL, _posterior

    ref = tuple(BetaPosterior(3, 10).interval(LEVEL))
    monkeypatch.setattr(et, "beta_ppf", lambda a, b, q: 0.1234999999999 if q < 0.5 else 0.7)
    assert _posterior(3, 10, digits=3)[1] == ref
    monkeypatch.setattr(et, "beta_ppf", lambda a, b, q: 0.1234 if q < 0.5 else 0.7)
    assert _posterior(3, 10, digits=3)[1] == (0.1234, 0.7)


def test_dependence_line_decides_with_scipy_at_the_level(tmp_path, monkeypatch):
    """The line's verdict uses the exact p-values unless a Holm-adjusted one lies at the level."""
    from lbmstats.dependence import GroupDependence
    from lbmstats.session import display

    p = tmp_path / "s.lbms"
    store = make_session(p, policies=("A", "B"), n_max=40)
    codes = list(store.plan.codes)
    for b in range(1, 21):  # complementary outcomes: negative dependence, all pairs discordant
        for c, ok in zip(codes, (b % 2 == 0, b % 2 == 1)):
            store.record(b, c, success=ok, evaluator="t", station="s")
    state = store.state()
    store.close()
    line = display.dependence_line(state)
    assert line.startswith("warning: the data contradict the independent null")
    real = display.dependence
    calls = []

    def fake(st, exact=False):
        calls.append(exact)
        checks, group = real(st, exact=exact)
        if exact:  # an adjusted p-value at the level: the exact path must not decide
            group = GroupDependence(group.level, {k: (group.level, 1.0) for k in group.p_adjusted}, (), checks)
        return checks, group

    monkeypatch.setattr(display, "dependence", fake)
    assert display.dependence_line(state) == line  # scipy's verdict, as before
    assert calls == [True, False]
