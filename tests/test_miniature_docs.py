"""docs/miniature.md quotes success counts that its committed rollout tables reproduce.

The tables under docs/miniature/ are what the experiment measured; a sentence of the doc that
quotes them must say what they hold (a rerun or a hand edit that changes one shows up here).
"""
from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
FRACTIONS = (10, 25, 50, 100)


def _doc() -> str:
    return re.sub(r"\s+", " ", (DOCS / "miniature.md").read_text())  # phrases wrap over lines


def _successes(table: str, condition: str = "nominal") -> dict[str, int]:
    df = pd.read_parquet(DOCS / "miniature" / table)
    df = df[df["condition"] == condition]
    assert (df.groupby("policy").size() == 100).all(), "a policy lacks its 100 trials"
    return {str(k): int(v) for k, v in df.groupby("policy")["success"].sum().items()}


def _counts(s: dict[str, int], kind: str) -> str:
    return " / ".join(str(s[f"{kind}_{p}"]) for p in FRACTIONS)


@pytest.mark.parametrize("table", ["v2/mug_on_coaster_rollouts.parquet", "v2/carrot_in_blue_bin_rollouts.parquet"])
def test_v2_success_counts_are_the_tables(table: str) -> None:
    s = _successes(table)
    phrase = (f"single-task {_counts(s, 'single_task')} of 100 at 10 / 25 / 50 / 100 %, "
              f"finetuned {_counts(s, 'finetuned')}")
    assert phrase in _doc(), f"miniature.md does not quote {table}'s nominal successes: {phrase!r}"


def test_lbm_pretraining_task_counts_are_the_table() -> None:
    s = pd.read_parquet(DOCS / "miniature" / "v2" / "lbm_pretraining_tasks.parquet")
    assert set(s["policy"]) == {"lbm_3000"} and set(s["condition"]) == {"nominal"}
    per_task = s.groupby("task")["success"].agg(["sum", "size"])
    assert (per_task["size"] == 20).all() and len(per_task) == 9
    doc = _doc()
    for task, row in per_task.iterrows():
        assert f"| `{task}` | {int(row['sum'])} |" in doc, f"miniature.md misquotes the LBM on {task}"
    assert f"{int(per_task['sum'].sum())} of 180 in all" in doc


V2_SECTIONS = {"mug_on_coaster": "**`mug_on_coaster`, measured 2026-12-17.**",
               "carrot_in_blue_bin": "**`carrot_in_blue_bin` under v2, measured 2026-12-17**"}


def _v2_section(task: str) -> str:
    """The doc's v2 results of one target: from its opening phrase to the next target's or heading."""
    doc = _doc()
    start = doc.index(V2_SECTIONS[task])
    ends = [i for i in (doc.find(m, start + 1) for m in (*V2_SECTIONS.values(), "### ")) if i > start]
    return doc[start:min(ends)]


def _welch(table: str, task: str, condition: str = "nominal") -> dict[float, tuple[str, float]]:
    """Data fraction -> (decision symbol, Welch p) of the pair in each fraction's task-completion
    group of a `compare --by domain,condition,data_fraction` text output under docs/miniature/."""
    text = re.sub(r"\s+", " ", (DOCS / "miniature" / table).read_text())
    out = {}
    head = rf"task completion · domain=sim, condition={condition}, data_fraction=([\d.]+), task={task}\b"
    for m in re.finditer(head, text):
        w = re.compile(r"\S+ ([<>~]) \S+ \(welch, α=0\.05; p=([0-9.e+-]+)\)").search(text, m.end())
        assert w is not None
        out[float(m.group(1))] = (w.group(1), float(w.group(2)))
    return out


def _welch_p(task: str, condition: str = "nominal") -> dict[float, float]:
    """Data fraction -> Welch p of finetuned against single-task in v2's compare_by_fraction.txt."""
    return {f: p for f, (_, p) in _welch("v2/compare_by_fraction.txt", task, condition).items()}


@pytest.mark.parametrize("task", list(V2_SECTIONS))
def test_v2_welch_p_values_are_the_compare_output(task: str) -> None:
    p = _welch_p(task)
    assert sorted(p) == [0.1, 0.25, 0.5, 1.0]
    m = re.search(r"Welch: single-task better at 25, 50,? (?:and )?100 % \(p = ([^,]+), ([^,]+), ([^)]+)\), "
                  r"undecided at 10 % \(p = ([\d.]+)\)", _v2_section(task))
    assert m is not None, f"miniature.md's {task} section no longer states its Welch p-values"
    quoted = [float(x) for x in m.groups()]
    for q, actual in zip(quoted, [p[0.25], p[0.5], p[1.0], p[0.1]]):
        assert q == pytest.approx(actual, rel=0.03), f"{task}: quoted p = {q}, compare says {actual}"


def test_v2_carrot_physical_shift_counts_are_the_table() -> None:
    s = _successes("v2/carrot_in_blue_bin_rollouts.parquet", "physical_shift")
    phrase = f"success single-task {_counts(s, 'single_task')}, finetuned {_counts(s, 'finetuned')} of 100"
    assert phrase in _v2_section("carrot_in_blue_bin")


def test_lbm_closest_tasks_sum_is_the_table() -> None:
    s = pd.read_parquet(DOCS / "miniature" / "v2" / "lbm_pretraining_tasks.parquet")
    closest = s[s["task"].isin(["mug_on_plate", "apple_on_plate", "lemon_in_red_bin"])]
    assert f"have {int(closest['success'].sum())} success in {len(closest)}" in _doc()


def test_second_training_seed_counts_are_the_table() -> None:
    s = pd.read_parquet(DOCS / "miniature" / "v2" / "mug_on_coaster_seed1_rollouts.parquet")
    assert set(s["condition"]) == {"nominal"} and (s.groupby("policy").size() == 100).all()
    n = {str(k): int(v) for k, v in s.groupby("policy")["success"].sum().items()}
    v2 = _successes("v2/mug_on_coaster_rollouts.parquet")
    phrase = (f"single-task seed 1 {n['single_task_100_seed1']}/100 (seed 0: {v2['single_task_100']}), "
              f"finetuned seed 1 {n['finetuned_100_seed1']}/100 (seed 0: {v2['finetuned_100']})")
    assert phrase in _doc()
    # the same trials as v2's campaign, so the rows pair with it
    v2_seeds = pd.read_parquet(DOCS / "miniature" / "v2" / "mug_on_coaster_rollouts.parquet")
    v2_seeds = v2_seeds[v2_seeds["condition"] == "nominal"].drop_duplicates("trial").set_index("trial")["seed"]
    assert (s.set_index("trial")["seed"].groupby(level=0).first() == v2_seeds).all()


V3_SECTION = "**`mug_on_coaster` under v3, measured 2026-12-17**"


def _v3_section() -> str:
    doc = _doc()
    start = doc.index(V3_SECTION)
    return doc[start:doc.index("### ", start)]


def test_v3_success_counts_are_the_table_and_the_reused_single_task_rows_are_v2s() -> None:
    v3 = _successes("v3/mug_on_coaster_rollouts.parquet")
    v2 = _successes("v2/mug_on_coaster_rollouts.parquet")
    phrase = (f"finetuned {_counts(v3, 'finetuned')} of 100 at 10 / 25 / 50 / 100 % (v2: {_counts(v2, 'finetuned')}); "
              f"single-task {_counts(v3, 'single_task')} (v2's checkpoints)")
    assert phrase in _v3_section(), f"miniature.md does not quote v3's nominal successes: {phrase!r}"
    key = ["policy", "condition", "trial"]
    a, b = (pd.read_parquet(DOCS / "miniature" / v / "mug_on_coaster_rollouts.parquet") for v in ("v2", "v3"))
    a, b = (d[d["policy"].str.startswith("single_task")].sort_values(key).reset_index(drop=True) for d in (a, b))
    for col in ("seed", "success", "task_completion"):
        assert (a[col] == b[col]).all(), f"v3's single-task {col} differs from v2's"


def test_v3_welch_p_values_are_the_compare_output() -> None:
    p = {f: q for f, (_, q) in _welch("v3/compare_by_fraction.txt", "mug_on_coaster").items()}
    m = re.search(r"single-task better at 25, 50 and 100 % \(p = ([^,]+), ([^,]+), ([^)]+)\), "
                  r"undecided at 10 % \(p = ([\d.]+)\)", _v3_section())
    assert m is not None and sorted(p) == [0.1, 0.25, 0.5, 1.0]
    for q, actual in zip((float(x) for x in m.groups()), [p[0.25], p[0.5], p[1.0], p[0.1]]):
        assert q == pytest.approx(actual, rel=0.03)


def test_v3_lbm_table_is_both_lbm_checks_on_the_same_trials() -> None:
    v2, v3 = (pd.read_parquet(DOCS / "miniature" / v / "lbm_pretraining_tasks.parquet") for v in ("v2", "v3"))
    assert set(v3["policy"]) == {"lbm"} and set(v3["condition"]) == {"nominal"}
    key = ["task", "trial"]
    assert (v2.sort_values(key)["seed"].to_numpy() == v3.sort_values(key)["seed"].to_numpy()).all()
    n2, n3 = (d.groupby("task")["success"].agg(["sum", "size"]) for d in (v2, v3))
    assert (n3["size"] == 20).all() and len(n3) == 9
    section = _v3_section()
    for task in n3.index:
        assert f"| `{task}` | {int(n2.loc[task, 'sum'])} | {int(n3.loc[task, 'sum'])} |" in section, task
    assert f"{int(n3['sum'].sum())} of 180 (v2: {int(n2['sum'].sum())})" in section


def test_v3_lbm_against_single_task_on_a_pretraining_task_is_the_tables() -> None:
    lbm = pd.read_parquet(DOCS / "miniature" / "v3" / "lbm_pretraining_tasks.parquet")
    lbm = lbm[lbm["task"] == "mug_on_plate"].sort_values("trial")
    st = pd.read_parquet(DOCS / "miniature" / "v3" / "single_task_mug_on_plate.parquet").sort_values("trial")
    assert len(st) == 20 and (st["seed"].to_numpy() == lbm["seed"].to_numpy()).all()  # the same trials
    doc = re.sub(r"\s+", " ", _doc())
    assert f"LBM {int(lbm['success'].sum())}/20, single-task {int(st['success'].sum())}/20" in doc


def test_v3_against_v2_finetuned_p_values_are_the_compare_output() -> None:
    p = _welch("v3/compare_finetuned_v2_v3.txt", "mug_on_coaster")
    assert sorted(p) == [0.1, 0.25, 0.5, 1.0]
    assert [p[f][0] for f in (0.5, 1.0)] == [">", ">"] and [p[f][0] for f in (0.1, 0.25)] == ["~", "~"]
    q = float(re.search(r"lower under v3 at 50 and 100 % \(Welch p = ([\d.]+) each", _v3_section()).group(1))
    for f in (0.5, 1.0):
        assert q == pytest.approx(p[f][1], rel=0.03)
