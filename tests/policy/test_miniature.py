"""scripts/lbm_miniature.sh end to end at toy sizes: demos -> pretrain ->
finetune / single-task at two data fractions -> one paired campaign (nominal and physical shift) ->
`lbmstats compare --by ...,data_fraction`, report and figures (slow: a few minutes; one trial per condition)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("lbmstats_sim")
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_miniature_experiment_script_runs_and_is_paired(tmp_path) -> None:
    from lbmstats.schema import read_rollouts

    if shutil.which("bash") is None:
        pytest.skip("needs bash")
    env = {**os.environ, "PRETRAIN_TASKS": "mug_on_plate,apple_on_plate", "TARGETS": "mug_on_coaster",
           "PRE_DEMOS": "2", "PRE_STEPS": "4", "TARGET_DEMOS": "4", "FRACTIONS": "50,100", "FT_STEPS": "3",
           "TRIALS": "1", "LBM_TRIALS": "1", "JOBS": "2", "BATCH": "8", "TRAIN_ARGS": "--lr 0.002",
           "FT_ARGS": "--lr 0.0005",
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    out = tmp_path / "run"
    r = subprocess.run(["bash", str(ROOT / "scripts" / "lbm_miniature.sh"), str(out)], env=env,
                       capture_output=True, text=True, timeout=850)
    assert r.returncode == 0, r.stderr[-3000:]
    df = read_rollouts(out / "rollouts.parquet")
    assert sorted(df["policy"].unique()) == ["finetuned_100", "finetuned_50", "single_task_100", "single_task_50"]
    assert sorted(df["condition"].unique()) == ["nominal", "physical_shift"]
    # each policy records the share of the target's demonstrations it was trained on
    frac = df.groupby("policy")["data_fraction"].unique()
    assert frac.map(lambda v: v.tolist()).to_dict() == {"finetuned_100": [1.0], "finetuned_50": [0.5],
                                                        "single_task_100": [1.0], "single_task_50": [0.5]}
    seeds = df.pivot_table(index=["condition", "trial"], columns="policy", values="seed", aggfunc="first")
    assert len(seeds) == 2 and (seeds.nunique(axis=1) == 1).all()  # same initial condition for every policy
    by_fraction = json.loads((out / "compare_by_fraction.json").read_text())
    assert by_fraction["group_by"] == ["domain", "condition", "data_fraction"]
    assert "finetuned_50" in json.dumps(by_fraction) and "single_task_100" in json.dumps(by_fraction)
    assert (out / "report.html").stat().st_size > 0
    lbm = read_rollouts(out / "lbm_pretraining_tasks.parquet")  # the LBM on its own pretraining tasks
    assert sorted(lbm["task"]) == ["apple_on_plate", "mug_on_plate"] and set(lbm["policy"]) == {"lbm"}
    assert "The LBM on its pretraining tasks" in (out / "figures" / "summary.md").read_text()
    for name in ("success_vs_fraction.png", "completion_vs_fraction.png", "summary.md", "summary.json"):
        assert (out / "figures" / name).stat().st_size > 0
    from lbmstats_policy.checkpoint import load_checkpoint

    ft = load_checkpoint(out / "mug_on_coaster" / "finetuned_50.safetensors")
    assert ft.info["init"] == ["apple_on_plate", "mug_on_plate"]
    assert ft.info["tasks"] == ["mug_on_coaster"] and ft.info["episodes"] == {"mug_on_coaster": 2}
    assert ft.info["data_fraction"] == {"mug_on_coaster": 0.5}
    assert ft.info["normalizer"] == "station"  # the script pretrains station-wide; the finetune inherits it
    st = load_checkpoint(out / "mug_on_coaster" / "single_task_50.safetensors")
    assert st.info["init"] == [] and st.info["steps"] == ft.info["steps"] == 3  # the same budget
    assert ft.info["lr"] == 0.0005 and st.info["lr"] == 0.002  # FT_ARGS reach the finetunes only, over TRAIN_ARGS
    assert not list(out.rglob("*.train-state"))  # finished runs leave no training state behind
    # a second run reuses every output (resumable) and still succeeds
    r2 = subprocess.run(["bash", str(ROOT / "scripts" / "lbm_miniature.sh"), str(out)], env=env,
                        capture_output=True, text=True, timeout=300)
    assert r2.returncode == 0 and r2.stderr.count("reusing") == 10, r2.stderr[-2000:]
