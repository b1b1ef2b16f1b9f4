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
