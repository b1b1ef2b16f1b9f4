"""The miniature experiment's pass mark (scripts/miniature_figures.py) reads decisions correctly."""
from __future__ import annotations

import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location(
    "miniature_figures", Path(__file__).resolve().parents[1] / "scripts" / "miniature_figures.py")
assert _spec and _spec.loader
mf = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mf)

GROUP = {"domain": "sim", "condition": "nominal", "task": "t"}


def _result(metric: str, pairs: list[tuple[str, str, str]]) -> dict:
    return {"metric": metric, "group": GROUP,
            "pairs": [{"a": a, "b": b, "decision": d} for a, b, d in pairs]}


def _jsons(ft_vs_st: dict[int, str], vs_full: dict[int, str]) -> tuple[dict, dict]:
    # by fraction: one pair per fraction, written single-task first for 25 % (orientation must not matter)
    by_fraction = {"results": []}
    for pct, dec in ft_vs_st.items():
        if pct == 25:
            flipped = {"a>b": "b>a", "b>a": "a>b"}.get(dec, dec)
            pair = (f"single_task_{pct}", f"finetuned_{pct}", flipped)
        else:
            pair = (f"finetuned_{pct}", f"single_task_{pct}", dec)
        by_fraction["results"].append(_result("success", [pair]))
    across = {"results": [_result("success", [("single_task_100", f"finetuned_{pct}",
                                                {"a>b": "b>a", "b>a": "a>b"}.get(d, d))
                                               for pct, d in vs_full.items()])]}
    return by_fraction, across


def test_pass_needs_both_small_fractions_and_not_worse_at_half():
    bf, ac = _jsons({10: "a>b", 25: "a>b"}, {10: "b>a", 25: "b>a", 50: "undecided"})
    (m,) = mf.pass_mark(bf, ac, ["t"], ["nominal"])
    assert m["success_ft_vs_st_25"] == "better"       # the flipped pair is read from finetuned's side
    assert m["success_ft10_vs_st100"] == "worse"
    assert (m["A"], m["B"], m["passes"], m["smallest_not_worse_percent"]) == (True, True, True, 50)
    assert m["task_completion_ft_vs_st_10"] is None   # no task-completion results given


def test_fails_when_one_small_fraction_is_undecided_or_half_is_worse():
    bf, ac = _jsons({10: "a>b", 25: "undecided"}, {10: "undecided", 25: "undecided", 50: "undecided"})
    (m,) = mf.pass_mark(bf, ac, ["t"], ["nominal"])
    assert (m["A"], m["B"], m["passes"], m["smallest_not_worse_percent"]) == (False, True, False, 10)
    bf, ac = _jsons({10: "a>b", 25: "a>b"}, {10: "b>a", 25: "b>a", 50: "b>a"})
    (m,) = mf.pass_mark(bf, ac, ["t"], ["nominal"])
    assert (m["A"], m["B"], m["passes"], m["smallest_not_worse_percent"]) == (True, False, False, None)


def test_funnel_counts_each_milestone_over_ok_rollouts():
    import pandas as pd

    df = pd.DataFrame({
        "task": "t", "condition": "nominal", "policy": ["a"] * 4 + ["b"] * 2,
        "status": ["ok", "ok", "ok", "infra_failure", "ok", "ok"],
        "milestones": [[True, True], [True, False], [False, False], [True, True], [True, True], [True, True]],
        "milestone_names": "grasped,placed", "success": [True, False, False, True, True, False]})
    got = {r["policy"]: r for r in mf.funnel(df)}
    assert got["a"]["n"] == 3 and got["a"]["reached"] == {"grasped": 2 / 3, "placed": 1 / 3}
    assert got["a"]["success"] == 1 / 3  # the infra failure is left out
    assert got["b"]["reached"] == {"grasped": 1.0, "placed": 1.0} and got["b"]["success"] == 0.5
    assert mf.funnel(df.drop(columns="milestones")) == []


def test_pretraining_check_counts_ok_rollouts_per_task():
    import pandas as pd

    df = pd.DataFrame({"task": ["a", "a", "a", "b", "a"], "success": [True, False, True, False, True],
                       "status": ["ok", "ok", "infra_failure", "ok", "ok"],
                       "policy": ["lbm"] * 4 + ["other"], "condition": "nominal"})
    checks = mf.pretraining_check(df)
    assert [(r["policy"], r["task"]) for r in checks] == [("lbm", "a"), ("lbm", "b"), ("other", "a")]  # not pooled
    rows = {r["task"]: r for r in checks if r["policy"] == "lbm"}
    assert (rows["a"]["successes"], rows["a"]["n"]) == (1, 2)      # the infra failure is left out
    assert rows["a"]["success_mean"] == 2 / 4                       # Beta(1 + 1, 1 + 1)
    assert (rows["b"]["successes"], rows["b"]["n"], rows["b"]["success_mean"]) == (0, 1, 1 / 3)
    assert 0 < rows["b"]["success_low"] < rows["b"]["success_mean"] < rows["b"]["success_high"] < 1
