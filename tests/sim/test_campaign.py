"""Campaign runner: pairing, determinism across executors, resume, failures, CLI errors, demos."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from lbmstats.schema import read_rollouts, write_rollouts
from lbmstats_sim import campaign
from lbmstats_sim.campaign import OUTCOME_COLUMNS, run_campaign
from lbmstats_sim.cli import _split_specs, main
from lbmstats_sim.demos import Episode, read_episodes, record_demos, write_episodes
from lbmstats_sim.policy import ExpertFactory, parse_policy

OUT = list(OUTCOME_COLUMNS)


def _outcomes(df: pd.DataFrame) -> pd.DataFrame:
    return df[OUT].reset_index(drop=True)


def test_table_column_order_is_the_schemas():
    """The rollout table's column order has one home, lbmstats.schema.COLUMNS; the sim's own
    columns follow it, and columns nobody knows come last."""
    from lbmstats.schema import COLUMNS
    from lbmstats_sim.table import ORDER, SIM_COLUMNS, finalize

    names = [c.name for c in COLUMNS]
    assert ORDER == names + list(SIM_COLUMNS)
    row = {"zz_extra": 1, "seed": 3, "status": "ok", "trial": 0, "success": True, "task": "t", "policy": "p",
           "started_at": "2026-01-01T00:00:00Z", "condition": "nominal", "task_version": 1}
    df = finalize(pd.DataFrame([row]))
    assert list(df.columns) == [n for n in names if n in row] + ["seed", "zz_extra"]


def test_serial_campaign_schema_pairs_and_resume(tmp_path, monkeypatch):
    out = tmp_path / "r.parquet"
    pols = {"expert": ExpertFactory(), "noisy": ExpertFactory(noise=0.03)}
    df = run_campaign(["stack_red_on_blue"], pols, ["nominal"], trials=3, seed=5, executor="serial",
                      out=out, chunk_size=2, progress=False)
    back = read_rollouts(out)  # validates against the lead's schema
    assert len(back) == 6 and set(back["policy"]) == {"expert", "noisy"}
    # pairing: the same trial has the same seed and the same initial condition for both policies
    seeds = df.pivot(index="trial", columns="policy", values="seed")
    assert (seeds["expert"] == seeds["noisy"]).all()
    assert df["n_milestones"].eq(3).all() and df["milestones"].map(len).eq(3).all()
    tc = df["milestones"].map(np.mean)
    np.testing.assert_allclose(tc, df["task_completion"])
    assert (df["mj_warnings"] == 0).all()
    # resume: every chunk is on disk, a rerun computes nothing and returns the same outcomes
    calls = []
    real = campaign.run_chunk
    monkeypatch.setattr(campaign, "run_chunk", lambda *a, **k: calls.append(1) or real(*a, **k))
    df2 = run_campaign(["stack_red_on_blue"], pols, ["nominal"], trials=3, seed=5, executor="serial",
                       out=out, chunk_size=2, progress=False)
    assert calls == []
    pd.testing.assert_frame_equal(_outcomes(df), _outcomes(df2))
    # a deleted chunk is recomputed, and only that one
    chunks = sorted((tmp_path / "r.parquet.chunks").glob("*.parquet"))
    assert len(chunks) == 4
    chunks[0].unlink()
    df3 = run_campaign(["stack_red_on_blue"], pols, ["nominal"], trials=3, seed=5, executor="serial",
                       out=out, chunk_size=2, progress=False)
    assert len(calls) == 1
    pd.testing.assert_frame_equal(_outcomes(df), _outcomes(df3))


def test_resumed_chunks_do_not_repeat_the_tables_warnings(tmp_path):
    """A plausibility warning names the table the user wrote, once, not each cached chunk file."""
    import warnings

    from lbmstats.schema import RolloutTableWarning

    out = tmp_path / "r.parquet"
    args = (["stack_red_on_blue"], {"expert": ExpertFactory()}, ["nominal"])
    run_campaign(*args, trials=2, seed=5, executor="serial", out=out, chunk_size=1, progress=False)
    chunks = sorted((tmp_path / "r.parquet.chunks").glob("*.parquet"))
    for c in chunks:  # every milestone reached and still no success: what the validation warns about
        d = pd.read_parquet(c)
        d["success"] = False
        d["milestones"] = [[True] * len(m) for m in d["milestones"]]
        d["task_completion"] = 1.0
        d.to_parquet(c)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        df = run_campaign(*args, trials=2, seed=5, executor="serial", out=out, chunk_size=1, progress=False)
    assert not df["success"].any()  # the cached (edited) rows were used
    messages = [str(w.message) for w in seen if issubclass(w.category, RolloutTableWarning)]
    assert not [m for m in messages if ".chunks" in m], messages
    assert any("task_completion = 1" in m for m in messages), messages  # the table itself still warns


def test_writing_a_chunk_does_not_warn_about_it(tmp_path):
    """A new chunk is cached without the table's plausibility warning (the whole table warns once)."""
    import types
    import warnings

    from lbmstats.schema import RolloutTableWarning
    from lbmstats_sim.resume import ChunkCache

    out = tmp_path / "r.parquet"
    run_campaign(["stack_red_on_blue"], {"expert": ExpertFactory()}, ["nominal"], trials=1, seed=5,
                 executor="serial", out=out, chunk_size=1, progress=False)
    d = pd.read_parquet(next((tmp_path / "r.parquet.chunks").glob("*.parquet")))
    d["success"] = False  # every milestone reached and still no success: what the validation warns about
    d["milestones"] = [[True] * len(m) for m in d["milestones"]]
    d["task_completion"] = 1.0
    with pytest.warns(RolloutTableWarning):  # the check is live for a table the user writes
        write_rollouts(d, tmp_path / "t.parquet")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        ChunkCache(tmp_path).write(types.SimpleNamespace(key="k"), d)
    assert (tmp_path / "k.parquet").exists()
    assert not [w for w in seen if issubclass(w.category, RolloutTableWarning)]


def test_failed_rollout_is_recorded_not_fatal():
    df = run_campaign(["mug_on_coaster"], {"bad": "sim_test_policies:exploding_factory", "expert": "expert"},
                      ["nominal"], trials=2, seed=0, executor="serial", progress=False)
    bad = df[df["policy"] == "bad"]
    assert (bad["status"] == "infra_failure").all() and bad["error"].str.contains("boom").all()
    assert (df[df["policy"] == "expert"]["status"] == "ok").all()


@pytest.mark.slow
def test_process_pool_matches_serial():
    kw = dict(tasks=["mug_on_coaster"], policies={"e": "expert", "n": "expert:noise=0.02"},
              conditions=["nominal", "distribution_shift"], trials=2, seed=9, chunk_size=1, progress=False)
    a = run_campaign(executor="serial", **kw)
    b = run_campaign(executor="process", workers=2, **kw)
    pd.testing.assert_frame_equal(_outcomes(a), _outcomes(b))


def test_split_specs_keeps_degraded_policies_and_shift_lists_whole():
    assert _split_specs(["expert,expert:noise=0.02,lag=2", "expert:pause=2"], "policy") == \
        ["expert", "expert:noise=0.02,lag=2", "expert:pause=2"]
    assert _split_specs(["nominal,shift:lighting,scene_camera,physical_shift"], "condition") == \
        ["nominal", "shift:lighting,scene_camera", "physical_shift"]


@pytest.mark.parametrize("argv, msg", [
    (["run", "--tasks", "nope", "-o", "x.parquet"], "unknown task"),
    (["run", "--tasks", "mug_on_coaster", "-p", "expert:noise=abc", "-o", "x.parquet"], "must be a number"),
    (["run", "--tasks", "mug_on_coaster", "-c", "sideways", "-o", "x.parquet"], "unknown condition"),
    (["run", "--tasks", "mug_on_coaster", "-n", "0", "-o", "x.parquet"], "--trials"),
    (["render", "--task", "mug_on_coaster", "-o", "x.jpg"], ".png"),
    (["run", "--bogus"], "No such option"),
    (["demos", "--task", "mug_on_coaster", "-o", "x.parquet", "--image-size", "128"], "--image-size expects WxH"),
    (["render", "--task", "mug_on_coaster", "-o", "x.png", "--size", "4x4"], "--size '4x4'"),
])
def test_cli_bad_input_is_one_line_and_exit_2(argv, msg, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_cli_subprocess_exit_code():
    r = subprocess.run([sys.executable, "-m", "lbmstats_sim.cli", "run", "--tasks", "x", "-o", "y.parquet"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 2 and r.stderr.strip().startswith("lbmstats-sim: error:") and "Traceback" not in r.stderr


def test_parse_policy_errors():
    with pytest.raises(ValueError, match="unknown key"):
        parse_policy("expert:speed=2")
    with pytest.raises(ValueError, match="wrong_task"):
        parse_policy("expert:wrong_task=1.5")
    with pytest.raises(ValueError, match="cannot import"):
        parse_policy("no_such_mod:thing")


def test_demos_roundtrip_with_images(tmp_path):
    eps = record_demos("mug_on_coaster", 2, 0, ExpertFactory(), cameras=("scene_left",), image_size=(24, 32))
    assert all(e.success for e in eps)
    path = tmp_path / "demos.parquet"
    write_episodes(path, eps)
    back = read_episodes(path)
    assert len(back) == 2
    for a, b in zip(eps, back):
        assert (a.task, a.instruction, a.seed, a.success) == (b.task, b.instruction, b.seed, b.success)
        np.testing.assert_array_equal(a.actions, b.actions)
        assert b.actions.dtype == np.float32 and b.actions.shape[1] == 20
        np.testing.assert_array_equal(a.obs["proprio"], b.obs["proprio"])
        np.testing.assert_array_equal(a.obs["objects"], b.obs["objects"])
        np.testing.assert_array_equal(a.obs["images/scene_left"], b.obs["images/scene_left"])
        assert b.obs["images/scene_left"].shape[1:] == (24, 32, 3)
    with pytest.raises(ValueError, match="actions must be"):
        write_episodes(tmp_path / "bad.parquet", [Episode("t", "i", 0, {}, np.zeros((3, 5)), True)])


def test_cli_image_size_is_width_by_height(tmp_path, monkeypatch):
    """`--image-size 32x24` is 32 wide, 24 high: the code gets (H, W) = (24, 32), as lbmstats-policy does."""
    import lbmstats_sim.demos as demos_mod

    seen = {}

    def fake_record(task, n, seed, factory, **kw):
        seen.update(kw)
        return []

    monkeypatch.setattr(demos_mod, "record_demos", fake_record)
    monkeypatch.setattr(demos_mod, "write_episodes", lambda out, eps: None)
    assert main(["demos", "--task", "mug_on_coaster", "--n", "1", "-o", str(tmp_path / "d.parquet"),
                 "--cameras", "scene_left", "--image-size", "32x24"]) == 0
    assert seen["image_size"] == (24, 32) and seen["cameras"] == ("scene_left",)


def test_cli_render_and_demos_write_files(tmp_path, capsys):
    png = tmp_path / "ic.png"
    assert main(["render", "--task", "build_tower", "--seed", "3", "--condition", "distribution_shift",
                 "-o", str(png), "--size", "64x48"]) == 0
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    # two rows (nominal, shifted) of two 64x48 cameras with 4-pixel separators
    import struct

    w, h = struct.unpack(">II", data[16:24])
    assert (w, h) == (2 * 64 + 4, 2 * 48 + 4)
    demos = tmp_path / "d.parquet"
    assert main(["demos", "--task", "stack_red_on_blue", "--n", "1", "-o", str(demos)]) == 0
    eps = read_episodes(demos)
    assert len(eps) == 1 and eps[0].success and eps[0].obs["objects"].shape[1] == 180  # observation layout 2


def test_predicate_sidecar_agrees_with_latched_milestone_steps(tmp_path):
    from lbmstats_sim.campaign import predicates_path

    out = tmp_path / "r.parquet"
    assert main(["run", "--tasks", "stack_red_on_blue", "--policies", "expert,expert:noise=0.03",
                 "--trials", "2", "--seed", "1", "-o", str(out), "--executor", "serial", "--predicates"]) == 0
    df = read_rollouts(out)
    pred = pd.read_parquet(predicates_path(out))
    assert set(pred.columns) == {"policy", "task", "condition", "trial", "step", "milestones_now"}
    for _, row in df.iterrows():
        p = pred[(pred["policy"] == row["policy"]) & (pred["trial"] == row["trial"])].sort_values("step")
        assert len(p) == round(row["duration_s"] * 10)  # one row per control step
        vals = np.stack(p["milestones_now"].to_numpy())
        steps = p["step"].to_numpy()
        prev = 0  # milestones latch in task order: the first step at which k holds, at or after k-1 latched
        for k, first in enumerate(row["milestone_steps"]):
            hit = np.flatnonzero(vals[:, k] & (steps >= prev)) if prev >= 0 else []
            expected = int(steps[hit[0]]) if len(hit) else -1
            assert first == expected
            prev = expected
