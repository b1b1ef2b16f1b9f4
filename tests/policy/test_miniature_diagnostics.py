"""The miniature experiment's diagnostic scripts measure what docs/miniature.md says they do."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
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
