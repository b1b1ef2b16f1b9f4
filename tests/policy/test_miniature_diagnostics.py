"""The miniature experiment's diagnostic scripts measure what docs/miniature.md says they do."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lbmstats.action_observation import OBJECT_VOCABULARY, OBJECTS_DIM, PROPRIO_DIM, SLOT_DIM, SLOT_PRESENT

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _objects(positions: dict[str, tuple[float, float, float]]) -> np.ndarray:
    v = np.zeros(OBJECTS_DIM)
    for name, xyz in positions.items():
        base = OBJECT_VOCABULARY.index(name) * SLOT_DIM
        v[base:base + 3] = xyz
        v[base + SLOT_PRESENT] = 1.0
    return v


def test_moved_objects_counts_present_objects_displaced_over_5_cm() -> None:
    mod = _load("miniature_which_object_moves")
    first = _objects({"mug": (0.5, 0.0, 0.05), "apple": (0.4, 0.1, 0.04), "plate": (0.5, -0.2, 0.01)})
    last = _objects({"mug": (0.5, 0.06, 0.05), "apple": (0.4, 0.14, 0.04), "plate": (0.5, -0.2, 0.01)})
    assert mod.moved_objects(first, last) == ["mug"]  # 6 cm moved; the apple's 4 cm is under the threshold
    last[OBJECT_VOCABULARY.index("coaster") * SLOT_DIM] = 0.3  # an absent slot never counts
    assert mod.moved_objects(first, last) == ["mug"]


def test_closest_approach_is_the_nearer_arm_at_its_nearest_step() -> None:
    mod = _load("miniature_which_object_moves")
    proprio = np.zeros((3, PROPRIO_DIM))
    proprio[:, 0:3] = [(0.5, 0.3, 0.2), (0.5, 0.1, 0.1), (0.5, 0.2, 0.1)]  # left end effector
    proprio[:, 9:12] = [(0.5, -0.3, 0.2), (0.5, -0.2, 0.05), (0.5, -0.05, 0.05)]  # right
    objects = np.stack([_objects({"mug": (0.5, 0.0, 0.05)})] * 3)
    assert mod.closest_approach(proprio, objects, "mug") == pytest.approx(0.05)  # right arm, last step


def _tables():
    import warnings

    from lbmstats.schema import read_rollouts

    docs = SCRIPTS.parent / "docs" / "miniature"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return (read_rollouts(docs / "v3" / "mug_on_coaster_rollouts.parquet"),
                read_rollouts(docs / "v2" / "mug_on_coaster_rollouts.parquet"),
                read_rollouts(docs / "v2" / "carrot_in_blue_bin_rollouts.parquet"),
                read_rollouts(docs / "v2" / "mug_on_coaster_seed1_rollouts.parquet"))


def test_swap_baseline_keeps_the_runs_finetunes_and_the_baselines_single_task_rows() -> None:
    mod = _load("miniature_swap_baseline")
    v3, v2_mug, v2_carrot, v2_seed1 = _tables()
    out = mod.swap_baseline(v3, [v2_mug, v2_carrot, v2_seed1])
    # carrot: not a task of the run; the second training seed's single_task_100_seed1: not a fraction
    assert len(out) == 1600 and set(out["task"]) == {"mug_on_coaster"} and out["policy"].nunique() == 8
    ft, st = (out[out["policy"].str.startswith(k)] for k in ("finetuned_", "single_task_"))
    assert ft.equals(v3[v3["policy"].str.startswith("finetuned_")].reset_index(drop=True))
    assert st["started_at"].max() < v3["started_at"].min()  # the single-task rows are v2's
    # every finetuned rollout keeps a single-task partner on the same trial
    assert set(zip(ft["condition"], ft["seed"])) == set(zip(st["condition"], st["seed"]))


def test_swap_baseline_refuses_tables_that_would_not_pair() -> None:
    mod = _load("miniature_swap_baseline")
    v3, v2_mug, _, _ = _tables()
    with pytest.raises(ValueError, match="two rollouts of one trial"):
        mod.swap_baseline(v3, [v2_mug, v2_mug])
    with pytest.raises(ValueError, match="different trials"):
        mod.swap_baseline(v3, [v2_mug[v2_mug["seed"] != v2_mug["seed"].iloc[0]]])
    other = v2_mug.copy()
    other["task_version"] = 1
    with pytest.raises(ValueError, match="task versions"):
        mod.swap_baseline(v3, [other])
    with pytest.raises(ValueError, match="no single_task"):
        mod.swap_baseline(v3, [v2_mug[v2_mug["policy"].str.startswith("finetuned_")]])
    assert mod.main(["a.parquet", "-o"]) == 2  # usage


def _single(df, pct: int):
    return df["policy"] == f"single_task_{pct}"


@pytest.mark.parametrize("damage, message", [
    ("permuted trial indices", "did not run the same trials"),
    ("a truncated policy", "did not run the same trials"),
    ("a missing fraction", "fractions"),
    ("a repeated run row", "two rollouts of one trial"),
    ("a rollout not ok", "status is not ok"),
    ("no task_version", "no task_version"),
])
def test_swap_baseline_refuses_each_way_of_losing_a_pair(damage: str, message: str) -> None:
    mod = _load("miniature_swap_baseline")
    v3, v2_mug, _, _ = _tables()
    run, base = v3.copy(), v2_mug.copy()
    st50 = _single(base, 50)
    if damage == "permuted trial indices":  # the same seeds, but trial i no longer holds seed i
        base.loc[st50, "trial"] = base.loc[st50, "trial"].to_numpy()[::-1]
    elif damage == "a truncated policy":
        base = base[~(st50 & (base["trial"] >= 50))]
    elif damage == "a missing fraction":
        base = base[~_single(base, 25)]
    elif damage == "a repeated run row":
        run = pd.concat([run, run[run["policy"] == "finetuned_10"].head(1)], ignore_index=True)
    elif damage == "a rollout not ok":
        base.loc[base.index[st50][0], "status"] = "error"
    elif damage == "no task_version":
        base = base.drop(columns="task_version")
    with pytest.raises(ValueError, match=message):
        mod.swap_baseline(run, [base])


def test_swap_baseline_cli_writes_the_table_or_one_error_line(tmp_path, capsys) -> None:
    mod = _load("miniature_swap_baseline")
    docs = SCRIPTS.parent / "docs" / "miniature"
    out = tmp_path / "vs" / "rollouts.parquet"
    run, base = str(docs / "v3" / "mug_on_coaster_rollouts.parquet"), str(docs / "v2" / "mug_on_coaster_rollouts.parquet")
    assert mod.main([run, base, "-o", str(out)]) == 0 and len(pd.read_parquet(out)) == 1600
    assert mod.main([run, str(tmp_path / "missing.parquet"), "-o", str(tmp_path / "x.parquet")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("miniature_swap_baseline: error:") and "missing.parquet" in err[0]
    assert not (tmp_path / "x.parquet").exists()


def test_relabel_prefixes_one_kind_of_each_run_and_refuses_bad_runs() -> None:
    mod = _load("miniature_relabel")
    v3, v2_mug, _, _ = _tables()
    out = mod.relabel("single_task", [("v2", v2_mug), ("v3", v3)])
    assert sorted(out["policy"].unique()) == sorted(f"{v}_single_task_{p}" for v in ("v2", "v3") for p in (10, 25, 50, 100))
    assert len(out) == 1600 and (out.groupby("policy").size() == 200).all()
    with pytest.raises(ValueError, match="own prefix"):
        mod.relabel("finetuned", [("a", v3), ("a", v2_mug)])
    with pytest.raises(ValueError, match="no finetuned"):
        mod.relabel("finetuned", [("a", v3), ("b", v2_mug[v2_mug["policy"].str.startswith("single")])])
    with pytest.raises(ValueError, match="KIND"):
        mod.relabel("lbm", [("a", v3)])
    assert mod.main(["single_task", "out.parquet"]) == 2  # usage


def test_instruction_check_distances_read_only_the_tcp_positions() -> None:
    from lbmstats.action_observation import ACTION_DIM, GRIPPERS, LEFT_ROT, RIGHT_POS

    mod = _load("miniature_instruction_check")
    a = np.zeros((4, ACTION_DIM))
    b = a.copy()
    b[:, LEFT_ROT] = 1.0  # rotations and grippers do not count
    b[:, GRIPPERS] = 0.04
    assert mod.tcp_distance(a, b) == 0.0
    b[:, RIGHT_POS.start] = [0.0, 0.1, 0.2, 0.3]  # right x: the mean over steps of the 6-D distance
    assert mod.tcp_distance(a, b) == pytest.approx(0.15)
    a[-1, RIGHT_POS] = (0.5, -0.1, 0.1)
    assert mod.nearest_arm_distance(a, np.array([0.5, -0.1, 0.2])) == pytest.approx(0.1)  # right arm, last step


def test_two_tasks_of_one_scene_start_from_the_same_state_at_a_trial_seed() -> None:
    # what the instruction check relies on: only the instruction tells mug_on_plate from apple_on_plate
    env_mod = pytest.importorskip("lbmstats_sim.env")
    from lbmstats_sim.rollout import trial_seed

    seed = trial_seed(0, 3)
    mug, _ = env_mod.LbmSimEnv("mug_on_plate", "nominal").reset(seed=seed)
    apple, _ = env_mod.LbmSimEnv("apple_on_plate", "nominal").reset(seed=seed)
    assert np.array_equal(mug["objects"], apple["objects"]) and np.array_equal(mug["proprio"], apple["proprio"])
    assert mug["instruction"] != apple["instruction"]


def test_instruction_check_pairs_the_noise_so_a_policy_without_language_has_no_instruction_effect(
        tmp_path, capsys) -> None:
    pytest.importorskip("lbmstats_sim.env")
    from typer.testing import CliRunner

    from lbmstats_policy.cli import app
    from lbmstats_sim.demos import record_demos, write_episodes
    from lbmstats_sim.policy import ExpertFactory

    mod = _load("miniature_instruction_check")
    demos = tmp_path / "demos.parquet"
    write_episodes(demos, record_demos("mug_on_plate", 1, 100000, ExpertFactory()))
    ckpt = tmp_path / "blind.safetensors"
    res = CliRunner().invoke(app, ["train", "--data", str(demos), "-o", str(ckpt), "--steps", "30", "--batch-size", "8",
                                   "--threads", "1", "--no-language", "--no-low-motion-filter"])
    assert res.exit_code == 0, res.output
    mod.main("mug_on_plate", "apple_on_plate", 1, [str(ckpt)])
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    assert summary.startswith("blind.safetensors: d_I 0.00, d_N ") and "R = d_I / d_E = 0.00" in summary
    d_n = float(summary.split("d_N ")[1].split(",")[0])
    assert d_n > 0  # different noises do move its chunks: the zero above is the pairing, not a dead policy
    with pytest.raises(ValueError, match="different scenes"):
        mod.main("mug_on_plate", "lemon_in_red_bin", 1, [str(ckpt)])
    with pytest.raises(ValueError, match="twice"):
        mod.main("mug_on_plate", "apple_on_plate", 1, [str(ckpt), str(ckpt)])


def test_instruction_scale_splits_the_first_layer_at_the_state_language_boundary() -> None:
    import torch

    from lbmstats_policy.config import PolicyConfig
    from lbmstats_policy.model import DiTNoisePredictor

    mod = _load("miniature_instruction_scale")
    torch.manual_seed(0)
    net = DiTNoisePredictor(PolicyConfig(d_model=32, n_layers=1, n_heads=4, objects_dim=9, lang_proj_dim=8))
    state, lang = torch.randn(5, 2, net.cfg.state_dim), torch.randn(2, net.cfg.lang_dim)
    d_lang, d_state = mod.first_layer_terms(net, state, lang)
    first = net.obs_encoder.mlp[0]  # the same terms from the layer itself, on the concatenated input
    with torch.no_grad():
        flat = state.reshape(5, -1)
        by_lang = [first(torch.cat([flat[:1], net.obs_encoder.lang(lang[i:i + 1])], dim=-1)) for i in range(2)]
        one_lang = net.obs_encoder.lang(lang[:1]).expand(5, -1)  # one instruction: its term cancels in the spread
        by_state = first(torch.cat([flat, one_lang], dim=-1))
    assert d_lang == pytest.approx((by_lang[0] - by_lang[1]).norm().item(), rel=1e-5)
    assert d_state == pytest.approx((by_state - by_state.mean(0)).norm(dim=1).mean().item(), rel=1e-5)
