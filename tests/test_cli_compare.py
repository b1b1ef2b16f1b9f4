"""`lbmstats compare` as a user runs it: formats, outputs, bad input (one line, exit 2).

The cases call the entry function in this process (tests/cli_testutil.py); the tests named
`..._subprocess` run the real `python -m lbmstats.cli` for what only a process shows."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest
from cli_testutil import lbmstats as run
from cli_testutil import run_subprocess

from lbmstats.examples import example_path


def test_example_json_is_the_documented_interface():
    r = run("compare", "--example", "--format", "json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) >= {"lbmstats_version", "alpha", "results", "seed"}
    first = d["results"][0]
    assert first["metric"] == "success" and set(first["group"]) == {"domain", "condition", "task"}
    p = first["policies"][0]
    assert set(p) >= {"policy", "n", "successes", "mean", "interval", "letters"}
    q = first["pairs"][0]
    assert set(q) >= {"a", "b", "test", "alpha", "decision", "stopped_at", "n_pairs"}
    aggs = [x for x in d["results"] if x["group"]["task"] == "*"]
    assert {(x["metric"], x["group"]["condition"]) for x in aggs} == {
        (m, c) for m in ("success", "task_completion") for c in ("nominal", "distribution_shift")}
    tc = [x for x in d["results"] if x["metric"] == "task_completion"][0]
    assert "successes" not in tc["policies"][0] and tc["pairs"][0]["test"] == "welch"
    assert "p_value" in tc["pairs"][0]


def test_table_csv_and_output_file(tmp_path):
    r = run("compare", "--example", "--metric", "success")
    assert r.returncode == 0 and "letters" in r.stdout and "lbm_finetuned" in r.stdout
    out = tmp_path / "res.csv"
    r = run("compare", "--example", "--format", "csv", "--output", out)
    assert r.returncode == 0 and r.stdout == ""
    df = pd.read_csv(out)
    assert {"metric", "task", "policy", "letters", "interval_lo", "interval_hi"} <= set(df.columns)
    assert len(df) == 2 * (4 + 1) * 2 * 3  # metrics x (tasks + aggregate) x conditions x policies


@pytest.mark.parametrize("args, words", [
    (["compare", "missing.parquet"], "no such file"),
    (["compare", "--example", "--by", "nope"], "column 'nope'"),
    (["compare", "--example", "--alpha", "2"], "alpha"),
    (["compare", "--example", "--correction", "hochberg"], "'hochberg' is not one of 'bonferroni', 'holm', 'shaffer'"),
    (["compare", "--example", "--plot", "x.gif"], "unsupported suffix"),
    (["compare"], "give a rollout table"),
])
def test_bad_input_one_line_exit_2(tmp_path, args, words):
    r = run(*args, cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("how", ["in-process", "subprocess"])
def test_bad_table_names_file_row_column(tmp_path, how):
    bad = tmp_path / "r.csv"
    pd.DataFrame({"policy": ["A", "B"], "task": "T", "success": ["true", "maybe"], "trial": [0, 0]}).to_csv(bad, index=False)
    out = tmp_path / "out.json"
    args = ("compare", bad, "--format", "json", "--output", out)
    r = run(*args) if how == "in-process" else run_subprocess("lbmstats.cli", args)
    assert r.returncode == 2 and not out.exists() and r.stdout == ""
    assert r.stderr.strip() == f"lbmstats: error: {bad}, row 2 (line 3), column 'success': 'maybe' is not a boolean (use true/false)"


def test_usage_error_subprocess_one_line_exit_2(tmp_path):
    """A click usage error through a real process: exit status 2, one line, no traceback."""
    r = run_subprocess("lbmstats.cli", ["compare", "--example", "--correction", "hochberg"], cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "'hochberg' is not one of 'bonferroni', 'holm', 'shaffer'" in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_core_imports_no_torch_or_mujoco():
    code = ("import sys, lbmstats, lbmstats.cli, lbmstats.compare, lbmstats.plots; "
            "print(','.join(m for m in ('torch', 'mujoco') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == ""


def test_example_ships_with_package():
    assert example_path().exists()
