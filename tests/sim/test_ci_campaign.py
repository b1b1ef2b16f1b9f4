"""CI-sized paired campaign: 2 tasks x 3 policies x 2 conditions x 16 trials on a process pool.

Checks (seeded simulation, so the numbers are reproducible on this mujoco build):
- the scripted expert succeeds on >= 90% of the nominal trials;
- `lbmstats.compare` separates the expert from the noisy variant (no shared letter) and ranks the
  expert first; the `lbmstats compare` CLI accepts the table;
- the physical shift lowers the expert's success: exact one-sided McNemar (binomial test on the
  discordant pairs of the same trials) p < 0.05;
- no MuJoCo warnings and no infra failures over the whole campaign.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

from lbmstats.compare import compare
from lbmstats_sim.campaign import run_campaign

# one worker runs the module under pytest-xdist, so the module's campaign is simulated once
pytestmark = pytest.mark.xdist_group("ci_campaign")

TASKS = ["mug_on_coaster", "apple_on_plate"]
POLICIES = ["expert", "expert:wrong_task=0.5", "expert:noise=0.04"]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("ci") / "rollouts.parquet"
    df = run_campaign(TASKS, POLICIES, ["nominal", "physical_shift"], trials=16, seed=2026,
                      executor="process", workers=2, out=out, progress=False)
    return df, out


@pytest.mark.slow
def test_campaign_is_complete_and_clean(campaign):
    df, _ = campaign
    assert len(df) == 2 * 3 * 2 * 16
    assert (df["status"] == "ok").all(), df.loc[df["status"] != "ok", "error"].tolist()
    assert (df["mj_warnings"] == 0).all()
    nominal_expert = df[(df["policy"] == "expert") & (df["condition"] == "nominal")]
    assert nominal_expert["success"].mean() >= 0.9


@pytest.mark.slow
def test_compare_letters_separate_expert_from_noisy(campaign):
    df, out = campaign
    res = compare(df[df["condition"] == "nominal"], metric="success")
    agg = [r for r in res.results if r.is_aggregate and r.metric == "success"]
    assert agg, "expected a pooled group over the two tasks"
    letters = agg[0].letters
    assert "a" in letters["expert"]
    for degraded in ("expert:noise=0.04", "expert:wrong_task=0.5"):
        assert not set(letters["expert"]) & set(letters[degraded]), letters
    rates = df[df["condition"] == "nominal"].groupby("policy")["success"].mean()
    assert rates["expert"] > rates["expert:wrong_task=0.5"] > rates["expert:noise=0.04"]
    exe = Path(sys.executable).with_name("lbmstats")
    if exe.exists():
        r = subprocess.run([str(exe), "compare", str(out)], capture_output=True, text=True,
                           env={**os.environ, "COLUMNS": "200"}, check=False)
        assert r.returncode == 0, r.stderr
        assert "expert:noise=0.04" in r.stdout


@pytest.mark.slow
def test_physical_shift_lowers_expert_success(campaign):
    df, _ = campaign
    e = df[df["policy"] == "expert"].pivot_table(index=["task", "trial"], columns="condition", values="success")
    nominal, shifted = e["nominal"].astype(bool).to_numpy(), e["physical_shift"].astype(bool).to_numpy()
    worse, better = int(np.sum(nominal & ~shifted)), int(np.sum(~nominal & shifted))
    assert worse > better
    p = binomtest(worse, worse + better, 0.5, alternative="greater").pvalue
    assert p < 0.05, (worse, better, p)
