"""scripts/miniature_lbm_own_tasks.py: the LBM's own-task successes against pretraining steps."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
V4, V5 = (ROOT / "docs" / "miniature" / v / "lbm_pretraining_tasks.parquet" for v in ("v4", "v5"))

_spec = importlib.util.spec_from_file_location("own_tasks", ROOT / "scripts" / "miniature_lbm_own_tasks.py")
assert _spec and _spec.loader
mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mod)


def test_points_are_the_tables_counts_with_beta_intervals() -> None:
    a, b = pd.read_parquet(V4), pd.read_parquet(V5)
    pts = mod.own_task_points([("v4", 27000, a, V4), ("v5", 27000, b, V5)])
    for name, df in (("v4", a), ("v5", b)):
        mine = pts[pts["name"] == name].set_index("task")
        per = df.groupby("task")["success"].agg(["sum", "size"])
        for task, row in per.iterrows():
            assert (mine.loc[task, "successes"], mine.loc[task, "n"]) == (row["sum"], row["size"])
        k, n = int(df["success"].sum()), len(df)
        assert (mine.loc[mod.ALL, "successes"], mine.loc[mod.ALL, "n"]) == (k, n)
        ref = stats.beta(1 + k, 1 + n - k)  # uniform prior, equal-tailed 95 %
        assert mine.loc[mod.ALL, "success_low"] == pytest.approx(ref.ppf(0.025), rel=1e-9)
        assert mine.loc[mod.ALL, "success_high"] == pytest.approx(ref.ppf(0.975), rel=1e-9)
        assert mine.loc[mod.ALL, "success_mean"] == pytest.approx((1 + k) / (2 + n))


def test_tables_on_other_trials_or_of_two_policies_are_refused() -> None:
    a = pd.read_parquet(V4)
    other = a.copy()
    other.loc[other.index[3], "seed"] += 1
    with pytest.raises(ValueError, match="same tasks and trial seeds"):
        mod.own_task_points([("a", 1, a, V4), ("b", 2, other, Path("other.parquet"))])
    two = a.copy()
    two.loc[two.index[0], "policy"] = "someone_else"
    with pytest.raises(ValueError, match="one policy's nominal rollouts"):
        mod.own_task_points([("a", 1, two, V4)])


@pytest.mark.parametrize("spec", ["v5:27000", "v5:x:t.parquet", ":3:t.parquet", "v5:0:t.parquet"])
def test_malformed_specs_are_refused(spec: str) -> None:
    with pytest.raises(ValueError, match="NAME:STEPS:TABLE"):
        mod.parse_spec(spec)


def test_cli_writes_figure_and_table_and_refuses_bad_input_in_one_line(tmp_path: Path) -> None:
    script = str(ROOT / "scripts" / "miniature_lbm_own_tasks.py")
    out = tmp_path / "curve"
    r = subprocess.run([sys.executable, script, str(out), f"v4:27000:{V4}", f"v5:27000:{V5}"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert out.with_suffix(".png").stat().st_size > 1000 and out.with_suffix(".svg").exists()
    last = out.with_suffix(".txt").read_text().splitlines()[-1]
    k4, k5 = (int(pd.read_parquet(p)["success"].sum()) for p in (V4, V5))
    assert last == f"all tasks | {k4}/180 | {k5}/180"
    r = subprocess.run([sys.executable, script, str(tmp_path / "x"), f"v4:27000:{tmp_path / 'missing.parquet'}"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "missing.parquet: no such file" in r.stderr
    assert not (tmp_path / "x.png").exists()


def test_a_point_given_twice_is_refused() -> None:
    a = pd.read_parquet(V4)
    with pytest.raises(ValueError, match="given twice"):
        mod.own_task_points([("v4", 27000, a, V4), ("v4", 27000, a, V4)])
