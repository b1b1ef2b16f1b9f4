"""Task-completion intervals: the default prior's frequentist coverage, and the --tc-prior plumbing.

The slow test measures, by seeded simulation on the grid of issue 9 (true distributions uniform,
good, poor, bimodal, all-complete, all-zero; supports M = 3, 4, 6, 12, 16 and the pooled
37-point union; n = 20, 50, 200), how often the default 95% interval contains the true mean.
The grid and the simulation are those of benchmarks/coverage_tc.py (imported from there), which
prints the table in docs/posteriors.md with more replicates.
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from cli_testutil import lbmstats as lbmstats_cli

from lbmstats.compare import compare
from lbmstats.errors import UserError
from lbmstats.examples import example_path
from lbmstats.posteriors import DirichletMeanPosterior

ROOT = Path(__file__).resolve().parents[1]


def _coverage_module():
    spec = importlib.util.spec_from_file_location("coverage_tc", ROOT / "benchmarks" / "coverage_tc.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ------------------------------------------------------------------ coverage (slow)

REPS, DRAWS, SEED = 600, 400, 9
SE = (0.95 * 0.05 / REPS) ** 0.5  # 0.0089 per cell
TOL = 3 * SE  # per-cell Monte Carlo tolerance (3 SE, 0.027)


@pytest.mark.slow
def test_default_interval_covers_on_the_issue_grid():
    """Default prior ("perks"), 95% intervals, 600 seeded data sets per cell, 400 posterior draws
    each (the quantile noise of 400 draws lowers coverage by about 0.002, estimated from the
    posterior's tail density; production uses 10 000).

    * non-degenerate truths (72 cells): every cell in [0.93 - TOL, 0.97 + TOL], TOL = 3 SE = 0.027;
      the mean over each n (24 cells, 14 400 data sets, SE 0.0018) in [0.93, 0.97] widened by
      3 of its SE; and the grand mean (SE 0.0010) within 0.01 of 0.95.
    * point-mass truths (all-complete, all-zero): the data are always the same, so any
      non-randomised interval covers with probability 0 or 1; the boundary convention makes it 1
      (the band's upper limit 0.97 cannot be met by any deterministic interval there).
    * negative control: the paper's uniform prior, on "good" (mean 0.9) with M = 12 and n = 50, is
      below 0.5 (it was 0.25 in the docs table), so the check can fail.
    """
    cov = _coverage_module()
    cells = {}
    for kind in cov.KINDS:
        for m in cov.SUPPORTS:
            for n in cov.NS:
                cells[kind, m, n] = cov.coverage(kind, m, n, "perks", REPS, DRAWS, SEED)
    degenerate = {k: v for k, v in cells.items() if k[0] in ("all-complete", "all-zero")}
    assert len(degenerate) == 36 and all(v == 1.0 for v in degenerate.values()), degenerate
    rest = {k: v for k, v in cells.items() if k not in degenerate}
    assert len(rest) == 72
    outside = {k: v for k, v in rest.items() if not 0.93 - TOL <= v <= 0.97 + TOL}
    assert not outside, outside
    for n in cov.NS:
        vals = np.array([v for k, v in rest.items() if k[2] == n])
        se_n = SE / np.sqrt(vals.size)
        assert 0.93 - 3 * se_n <= vals.mean() <= 0.97 + 3 * se_n, (n, vals.mean())
    grand = np.mean(list(rest.values()))
    assert abs(grand - 0.95) < 0.01, grand
    assert cov.coverage("good", 12, 50, "uniform", REPS, DRAWS, SEED) < 0.5


def test_coverage_grid_is_the_issue_grid():
    cov = _coverage_module()
    assert cov.support_of("pooled").size == 37
    for kind in cov.KINDS:
        for m in cov.SUPPORTS:
            sup, w = cov.true_distribution(kind, m)
            assert w.shape == sup.shape and abs(w.sum() - 1) < 1e-12 and np.all(w >= 0)
    means = {k: float(np.dot(*cov.true_distribution(k, 12)[::-1])) for k in cov.KINDS}
    assert means == pytest.approx({"uniform": 0.5, "good": 0.9, "poor": 0.1, "bimodal": 0.5,
                                   "all-complete": 1.0, "all-zero": 0.0})
    # a small seeded cell is reproducible and counts hits: all-complete under perks always covers
    assert cov.coverage("all-complete", 4, 20, "perks", 30, 50, 1) == 1.0
    assert cov.coverage("all-complete", 4, 20, "uniform", 30, 50, 1) == 0.0
    a = cov.coverage("poor", 6, 20, "perks", 60, 100, 3)
    assert a == cov.coverage("poor", 6, 20, "perks", 60, 100, 3) and 0 < a <= 1


# ------------------------------------------------------------------ compare / CLI plumbing


@pytest.fixture(scope="module")
def example() -> pd.DataFrame:
    return pd.read_parquet(example_path())


def test_compare_default_prior_is_perks_and_is_recorded(example):
    res = compare(example, metric="task_completion", seed=1)
    assert res.settings["tc_prior"] == "perks"
    posts = [p.posterior for r in res.results for p in r.policies]
    assert posts and all(p.prior_name == "perks" and p.boundary for p in posts)
    # the printed (empirical) mean lies inside every default interval of the example
    for r in res.results:
        for p in r.policies:
            assert p.interval[0] <= p.mean <= p.interval[1], (r.group, p.policy, p.mean, p.interval)
    uni = compare(example, metric="task_completion", seed=1, tc_prior="uniform")
    assert uni.settings["tc_prior"] == "uniform"
    assert all(p.posterior.prior == 1.0 and not p.posterior.boundary for r in uni.results for p in r.policies)
    # the success metric alone records no task-completion prior
    assert "tc_prior" not in compare(example, metric="success").settings


@pytest.mark.parametrize("bad", ["jeffreys", -1.0, float("nan")])
def test_compare_rejects_a_bad_tc_prior(example, bad):
    with pytest.raises(UserError, match="tc_prior"):
        compare(example, metric="task_completion", tc_prior=bad)


def _cli(*args):
    return lbmstats_cli(*args)  # in this process (tests/cli_testutil.py)


def test_cli_tc_prior_option_and_json_field():
    r = _cli("compare", "--example", "--metric", "task_completion", "--format", "json", "--tc-prior", "uniform")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["tc_prior"] == "uniform" and d["seed"] == 0
    r = _cli("compare", "--example", "--metric", "task_completion", "--format", "json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["tc_prior"] == "perks"
    r = _cli("compare", "--example", "--tc-prior", "flat")
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--tc-prior" in lines[0] and "perks" in lines[0] and "uniform" in lines[0]


# ------------------------------------------------------------------ the paper's SetUpBreakfastTable


def _dryad_dir() -> Path:
    env = os.environ.get("LBMSTATS_DRYAD_DIR")
    d = Path(env) if env else ROOT.parent / "shared" / "lbm-dryad"
    if not (d / "Fig4_DE.csv").is_file():
        pytest.skip(f"Fig4_DE.csv not in {d} (set LBMSTATS_DRYAD_DIR to the Dryad files)")
    return d


@pytest.mark.dryad
def test_fig4d_default_intervals_contain_the_printed_mean():
    """Fig. 4D (the paper's real task-completion data): under the default prior every policy's
    printed mean lies inside its interval; under the paper's uniform prior LBM Finetuned on
    SetUpBreakfastTable (n = 50, M = 12, mean 0.850) is outside it (docs/plots.md, compare.md)."""
    from lbmstats.io.dryad import read_dryad

    df = read_dryad(_dryad_dir() / "Fig4_DE.csv")
    res = compare(df, metric="task_completion", seed=0)
    for r in res.results:
        for p in r.policies:
            assert p.interval[0] <= p.mean <= p.interval[1], (r.group, p.policy, p.mean, p.interval)
    cell = res.select("task_completion", task="SetUpBreakfastTable")[0].policy("LBM Finetuned")
    assert cell.n == 50 and round(cell.mean, 3) == 0.85
    uni = compare(df, metric="task_completion", seed=0, tc_prior="uniform")
    paper = uni.select("task_completion", task="SetUpBreakfastTable")[0].policy("LBM Finetuned")
    assert paper.interval[1] < paper.mean
    outside = [(r.group["task"], p.policy) for r in uni.results for p in r.policies
               if not p.interval[0] <= p.mean <= p.interval[1]]
    assert sorted(outside) == [("CutAppleIntoSlices", "LBM Finetuned"), ("SetUpBreakfastTable", "LBM Finetuned")]
    assert isinstance(paper.posterior, DirichletMeanPosterior) and paper.posterior.prior_name == "uniform"


def test_violin_subtitle_names_the_tc_prior(example):
    from lbmstats.plots import _subtitle

    for prior in ("perks", "uniform"):
        res = compare(example, metric="task_completion", tc_prior=prior)
        assert {p.posterior.prior_name for r in res.results for p in r.policies} == {prior}
        text = " ".join(_subtitle("task_completion", "posterior", 0.05, res))
        assert f"prior '{prior}'" in text
        assert ("uniform Dirichlet prior over the k/M support pulls" in text) == (prior == "uniform")
    res = compare(example, metric="success")
    assert "prior 'perks'" not in " ".join(_subtitle("success", "posterior", 0.05, res))
