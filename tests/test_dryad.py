"""The Dryad importer (lbmstats.io.dryad, `lbmstats import dryad`).

Synthetic files written here exercise every rule and every rejection; tests marked `dryad` check
the real published files in ../shared/lbm-dryad (skipped when absent; never copied into the repo).
"""

from __future__ import annotations

import csv
import io
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import typer
from typer.testing import CliRunner

from lbmstats.errors import RolloutTableError
from lbmstats.io.cli import register
from lbmstats.io.dryad import SCHEMAS, parse_panel, published_letters, read_dryad
from lbmstats.schema import read_rollouts, validate_rollouts, write_rollouts

DRYAD_FILES = ("Fig2.csv", "Fig4_C.csv", "Fig4_DE.csv", "Fig4_F.csv", "Fig6.csv")


# ------------------------------------------------------------------ helpers for synthetic files

def _bools(xs) -> str:
    return "[" + ",".join("True" if x else "False" for x in xs) + "]"


def _floats(xs) -> str:
    # numpy's repr style: 1. and 0. for whole numbers, 8 decimals otherwise
    return "[" + ",".join(f"{x:.0f}." if float(x).is_integer() else f"{x:.8f}".rstrip("0") for x in xs) + "]"


def _row_a(panel, task, method, xs, letters, fraction=None):
    xs = [bool(x) for x in xs]
    k = sum(xs)
    row = [panel, task, method, _bools(xs), str(k), str(len(xs)), repr(k / len(xs)), letters]
    if fraction is not None:
        row.insert(1, str(fraction))
    return row


def _row_c(panel, task, method, tc, m, letters, fraction=None, bins=None):
    tc = [float(x) for x in tc]
    bins = [i / m for i in range(m + 1)] if bins is None else bins
    row = [panel, task, method, _floats(tc), _floats(bins), repr(float(np.mean(tc))), str(len(tc)),
           str(len(bins) - 1), letters]
    if fraction is not None:
        row.insert(1, str(fraction))
    return row


def _write(path: Path, schema: str, rows) -> Path:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SCHEMAS[schema])
    w.writerows(rows)
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


@pytest.fixture
def fig_a(tmp_path: Path) -> Path:
    """Schema A: a real panel with 2 tasks x 2 methods plus its aggregate, and a sim DistShift panel."""
    g = _rng(1)
    rows = []
    pooled: dict[str, list[bool]] = {"Single Task": [], "LBM finetuned": []}
    for task in ("TaskOne", "TaskTwo"):
        for method, p, letters in (("Single Task", 0.3, "b"), ("LBM finetuned", 0.8, "a")):
            xs = list(g.random(10) < p)
            pooled[method] += xs
            rows.append(_row_a("Fig9A_HW_Seen_Nominal", task, method, xs, letters))
    for method, xs in pooled.items():
        rows.append(_row_a("Fig9A_HW_Seen_Nominal", "Aggregate - Hardware", method, xs[::-1],
                           "b" if method == "Single Task" else "a"))
    rows.append(_row_a("Fig9B_Sim_Unseen_DistShift", "TaskOne", "Single Task", g.random(12) < 0.5, "a"))
    rows.append(_row_a("Fig9B_Sim_Unseen_DistShift", "TaskOne", "LBM finetuned", g.random(11) < 0.5, "a"))
    return _write(tmp_path / "FigA.csv", "A", rows)


# ------------------------------------------------------------------ panel names

def test_parse_panel_decodes_the_naming_convention():
    p = parse_panel("Fig4F_Sim_Unseen_Nominal_Progress_Scaling")
    assert (p.figure, p.domain, p.seen, p.condition, p.variants) == (
        "4F", "sim", False, "nominal", ("Progress", "Scaling"))
    p = parse_panel("Fig2B_HW_Seen_DistShift")
    assert (p.domain, p.seen, p.condition, p.variants) == ("real", True, "distribution_shift", ())
    assert parse_panel("Fig2B_HW_Seen_NovelStation").condition == "station_shift"
    assert parse_panel("FigS13_Sim_Seen_Nominal").figure == "S13"


@pytest.mark.parametrize("name, what", [
    ("Fig2A_Lab_Seen_Nominal", "environment"),
    ("Fig2A_HW_Maybe_Nominal", "task set"),
    ("Fig2A_HW_Seen_Windy", "condition"),
    ("Fig2A_HW_Seen_Nominal_Fancy", "variant"),
    ("Figure2_HW_Seen_Nominal", "does not follow"),
])
def test_parse_panel_rejects_unknown_parts(name, what):
    with pytest.raises(ValueError, match=what):
        parse_panel(name)


# ------------------------------------------------------------------ schema A

def test_schema_a_rollouts_and_mapping(fig_a: Path):
    df = read_dryad(fig_a)
    src = list(csv.reader(fig_a.open()))[1:]
    # aggregate rows of a panel with per-task rows are reference, not data
    assert set(df["task"]) == {"TaskOne", "TaskTwo"}
    assert len(df) == sum(int(r[5]) for r in src if not r[1].startswith("Aggregate"))
    # every published array comes back in order, trial = index in the array
    for r in src:
        if r[1].startswith("Aggregate"):
            continue
        sub = df[(df.panel == r[0]) & (df.task == r[1]) & (df.policy == r[2])]
        assert sub["trial"].tolist() == list(range(int(r[5])))
        assert _bools(sub["success"].tolist()) == r[3]
    real = df[df.panel == "Fig9A_HW_Seen_Nominal"]
    assert set(real["domain"]) == {"real"} and set(real["condition"]) == {"nominal"} and real["seen"].all()
    sim = df[df.panel == "Fig9B_Sim_Unseen_DistShift"]
    assert set(sim["domain"]) == {"sim"} and set(sim["condition"]) == {"distribution_shift"}
    assert not sim["seen"].any()
    assert (df["status"] == "ok").all()
    assert "data_fraction" not in df.columns and "task_completion" not in df.columns
    # unequal counts (12 vs 11) are accepted as published
    assert sim.groupby("policy").size().to_dict() == {"Single Task": 12, "LBM finetuned": 11}
    validate_rollouts(df)  # a valid rollout table with the default grouping


def test_published_letters_keep_aggregates_as_reference(fig_a: Path):
    ref = published_letters(fig_a)
    assert len(ref) == 8
    agg = ref[ref.is_aggregate]
    assert agg["task"].unique().tolist() == ["Aggregate - Hardware"]
    assert dict(zip(agg.method, agg.letters)) == {"Single Task": "b", "LBM finetuned": "a"}
    assert (agg["n"] == 20).all() and not agg["pooled_only"].any()
    assert set(ref["metric"]) == {"success"}
    assert ref["line"].tolist() == list(range(2, 10))
    src = list(csv.reader(fig_a.open()))[1:]
    assert np.allclose(ref["mean"], [float(r[6]) for r in src])


def test_stray_quote_after_array_is_accepted(tmp_path: Path):
    row = _row_a("Fig1A_Sim_Seen_Nominal", "T", "M", [True, False, True], "a")
    row[3] += "'"
    df = read_dryad(_write(tmp_path / "q.csv", "A", [row]))
    assert df["success"].tolist() == [True, False, True]


# ------------------------------------------------------------------ schemas B, C, D

def test_schema_b_pooled_only_panel_is_data_grouped_by_fraction(tmp_path: Path):
    g = _rng(2)
    rows = [_row_a("Fig9C_Sim_Unseen_Nominal_Scaling", "Aggregate - Unseen Sim", "LBM finetuned",
                   g.random(30) < 0.1, "a", fraction=0.0)]
    for f in (0.15, 1.0):
        rows.append(_row_a("Fig9C_Sim_Unseen_Nominal_Scaling", "Aggregate - Unseen Sim", "Single Task",
                           g.random(29) < 0.2, "b", fraction=f))
        rows.append(_row_a("Fig9C_Sim_Unseen_Nominal_Scaling", "Aggregate - Unseen Sim", "LBM finetuned",
                           g.random(30) < 0.6, "a", fraction=f))
    path = _write(tmp_path / "B.csv", "B", rows)
    df = read_dryad(path)
    assert len(df) == 30 + 2 * 59
    assert df["task"].unique().tolist() == ["Aggregate - Unseen Sim"]
    assert sorted(df["data_fraction"].unique()) == [0.0, 0.15, 1.0]
    ref = published_letters(path)
    assert ref["pooled_only"].all() and ref["is_aggregate"].all()
    assert ref["data_fraction"].tolist() == [0.0, 0.15, 0.15, 1.0, 1.0]
    # the same (task, trial) recurs at every fraction: the default grouping would pair rollouts of
    # different fractions, which validation refuses; with data_fraction in the grouping it is valid
    with pytest.raises(RolloutTableError, match="duplicate rollout"):
        validate_rollouts(df)
    validate_rollouts(df, group_by=["domain", "condition", "data_fraction"])


def test_schema_c_task_completion_snapped_and_success_is_full_completion(tmp_path: Path):
    m = 7
    ks = np.array([0, 1, 7, 3, 7, 6])
    rows = [_row_c("Fig9D_HW_Unseen_Nominal_Progress", "Litter", "Single Task", ks / m, m, "b"),
            _row_c("Fig9D_HW_Unseen_Nominal_Progress", "Litter", "LBM Finetuned", (ks[::-1]) / m, m, "a")]
    path = _write(tmp_path / "C.csv", "C", rows)
    text = path.read_text()
    assert "1.," in text and "[0.," in text and "0.14285714" in text  # numpy-style, 8 decimals
    df = read_dryad(path)
    st = df[df.policy == "Single Task"]
    # exact fractions k/M, not the 8-decimal published roundings
    assert st["task_completion"].tolist() == (ks / m).tolist()
    assert st["success"].tolist() == (ks == m).tolist()
    assert str(df["n_milestones"].dtype) == "Int32" and (df["n_milestones"] == m).all()
    ref = published_letters(path)
    assert set(ref["metric"]) == {"task_completion"}
    assert ref["mean"].tolist() == pytest.approx([np.mean(ks / m), np.mean(ks / m)])
    validate_rollouts(df)


def test_schema_d_pooled_rows_use_the_union_of_milestone_grids(tmp_path: Path):
    # a pooled array over a 4-milestone and a 6-milestone task: bins are the union of both grids
    bins = sorted({k / 4 for k in range(5)} | {k / 6 for k in range(7)})
    tc = [0.25, 1 / 6, 1.0, 0.0, 5 / 6, 0.75]
    rows = [_row_c("Fig9F_Sim_Unseen_Nominal_Progress_Scaling", "Aggregate - Unseen Sim", "Single Task",
                   tc, 0, "a", fraction=0.5, bins=bins),
            _row_c("Fig9F_Sim_Unseen_Nominal_Progress_Scaling", "Aggregate - Unseen Sim", "LBM finetuned",
                   tc[::-1], 0, "a", fraction=0.5, bins=bins)]
    df = read_dryad(_write(tmp_path / "D.csv", "D", rows))
    st = df[df.policy == "Single Task"]
    assert st["task_completion"].tolist() == tc  # exact: 1/6 and 5/6 recovered from 8 decimals
    assert df["n_milestones"].isna().all()  # a pooled array mixes milestone counts
    assert (df["data_fraction"] == 0.5).all()
    assert st["success"].tolist() == [False, False, True, False, False, False]


# ------------------------------------------------------------------ rejections

def _good_a():
    return _row_a("Fig1A_Sim_Seen_Nominal", "T", "M", [True, False, True, True], "a")


def _good_c():
    return _row_c("Fig1D_HW_Unseen_Nominal_Progress", "T", "M", [0.0, 0.5, 1.0, 0.25], 4, "a")


def _edit(row, index, value):
    row = list(row)
    row[index] = value(row[index]) if callable(value) else value
    return row


A_CASES = [
    # (description, row edit, expected column, message fragment)
    ("bad bool", lambda: _edit(_good_a(), 3, "[True,Maybe,True,True]"), "Success/Failure", "item 1 is 'Maybe'"),
    ("not an array", lambda: _edit(_good_a(), 3, "True,False"), "Success/Failure", "not an array"),
    ("empty array", lambda: _edit(_good_a(), 3, "[]"), "Success/Failure", "empty array"),
    ("other trailing junk", lambda: _edit(_good_a(), 3, "[True,False,True,True]x"), "Success/Failure",
     "not an array"),
    ("count mismatch", lambda: _edit(_good_a(), 5, "5"), "Success/Failure", "Num_Rollouts is 5"),
    ("successes mismatch", lambda: _edit(_good_a(), 4, "2"), "Num_Successes", "array has 3 True"),
    ("rate mismatch", lambda: _edit(_good_a(), 6, "0.7"), "Success_Rate", "differs from 3/4"),
    ("not an integer", lambda: _edit(_good_a(), 5, "4.0"), "Num_Rollouts", "not a non-negative integer"),
    ("bad letters", lambda: _edit(_good_a(), 7, "A*"), "CLD_Letter", "not a CLD letter"),
    ("empty task", lambda: _edit(_good_a(), 1, " "), "Task", "empty value"),
    ("bad panel", lambda: _edit(_good_a(), 0, "Fig1A_Sim_Seen_Sunny"), "Panel", "unknown condition"),
]


@pytest.mark.parametrize("desc, make, column, fragment", A_CASES, ids=[c[0] for c in A_CASES])
def test_schema_a_rejections_name_file_row_line_column(tmp_path, desc, make, column, fragment):
    path = _write(tmp_path / "bad.csv", "A", [_good_a(), make()])
    with pytest.raises(RolloutTableError) as e:
        read_dryad(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}, row 2 (line 3), column '{column}': ")
    assert fragment in msg and "\n" not in msg


C_CASES = [
    ("off-grid value", lambda: _edit(_good_c(), 3, "[0.,0.5,1.,0.3]"), "Task_Progress_Results",
     "item 3 = 0.3 is not one of"),
    ("nan value", lambda: _edit(_good_c(), 3, "[0.,nan,1.,0.25]"), "Task_Progress_Results", "not a number"),
    ("value > 1", lambda: _edit(_good_c(), 3, "[0.,0.5,1.25,0.25]"), "Task_Progress_Results", "item 2"),
    ("bins vs milestones", lambda: _edit(_good_c(), 7, "5"), "Task_Progress_Bins", "Num_Milestones is 5"),
    ("bins not k/M", lambda: _edit(_good_c(), 4, "[0.,0.2,0.5,0.75,1.]"), "Task_Progress_Bins", "bin 1"),
    ("bins decreasing", lambda: _edit(_good_c(), 4, "[0.,0.5,0.25,0.75,1.]"), "Task_Progress_Bins",
     "increase strictly"),
    ("average mismatch", lambda: _edit(_good_c(), 5, "0.6"), "Avg_Task_Progress", "differs from the array mean"),
    ("zero milestones", lambda: _edit(_good_c(), 7, "0"), "Num_Milestones", "less than 1"),
]


@pytest.mark.parametrize("desc, make, column, fragment", C_CASES, ids=[c[0] for c in C_CASES])
def test_schema_c_rejections_name_file_row_line_column(tmp_path, desc, make, column, fragment):
    path = _write(tmp_path / "bad.csv", "C", [_good_c(), make()])
    with pytest.raises(RolloutTableError) as e:
        read_dryad(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}, row 2 (line 3), column '{column}': ")
    assert fragment in msg and "\n" not in msg


def test_schema_b_fraction_outside_unit_interval(tmp_path):
    row = _row_a("Fig1C_Sim_Unseen_Nominal_Scaling", "Aggregate", "M", [True], "a", fraction=1.5)
    with pytest.raises(RolloutTableError, match=r"row 1 \(line 2\), column 'Fraction': fraction 1.5"):
        read_dryad(_write(tmp_path / "b.csv", "B", [row]))


def test_duplicate_group_row_is_rejected(tmp_path):
    path = _write(tmp_path / "dup.csv", "A", [_good_a(), _good_a()])
    with pytest.raises(RolloutTableError, match=r"row 2 \(line 3\), column 'Method': duplicate row .* "
                                                r"\(first on line 2\)"):
        read_dryad(path)


def test_file_level_rejections(tmp_path):
    cases = {
        "no such file": tmp_path / "missing.csv",
        "empty file": tmp_path / "empty.csv",
        "matches none of the Dryad schemas": tmp_path / "header.csv",
        "schema E": tmp_path / "e.csv",
        "not UTF-8": tmp_path / "latin.csv",
        "no data rows": tmp_path / "nodata.csv",
        "9 fields, expected 8": tmp_path / "fields.csv",
    }
    (tmp_path / "empty.csv").write_text("")
    (tmp_path / "header.csv").write_text("policy,task,success\nA,T,True\n")
    (tmp_path / "e.csv").write_text("Panel,Task,Method,Num_Successes,Num_Rollouts,Success_Rate,CLD_Letter\n"
                                    "Fig1A_Sim_Seen_Nominal,T,M,1,2,0.5,a\n")
    (tmp_path / "latin.csv").write_bytes(",".join(SCHEMAS["A"]).encode() + b"\nFig1A_Sim_Seen_Nominal,T\xe9\n")
    (tmp_path / "nodata.csv").write_text(",".join(SCHEMAS["A"]) + "\n\n")
    _write(tmp_path / "fields.csv", "A", [_good_a() + ["extra"]])
    for fragment, path in cases.items():
        with pytest.raises(RolloutTableError) as e:
            read_dryad(path)
        assert str(e.value).startswith(str(path)) and fragment in str(e.value), (fragment, str(e.value))
    with pytest.raises(RolloutTableError, match=r"row 1 \(line 2\)"):
        read_dryad(tmp_path / "fields.csv")


# ------------------------------------------------------------------ CLI

def _app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def main() -> None:
        """test harness"""

    register(app)
    return app


def test_cli_writes_a_valid_rollout_table_and_letters(fig_a: Path, tmp_path: Path):
    out, letters = tmp_path / "r.parquet", tmp_path / "letters.csv"
    res = CliRunner().invoke(_app(), ["import", "dryad", str(fig_a), "-o", str(out), "--letters", str(letters)])
    assert res.exit_code == 0, res.output
    assert "wrote 63 rollouts" in res.output
    back = read_rollouts(out)
    pd.testing.assert_frame_equal(back[["policy", "task", "trial", "success", "panel"]],
                                  read_dryad(fig_a)[["policy", "task", "trial", "success", "panel"]],
                                  check_dtype=False)
    ref = pd.read_csv(letters)
    assert len(ref) == 8 and ref["is_aggregate"].sum() == 2
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]  # atomic writes left no temp files


def test_cli_bad_input_exits_2_with_one_line(tmp_path: Path):
    path = _write(tmp_path / "bad.csv", "A", [_edit(_good_a(), 4, "9")])
    out = tmp_path / "r.parquet"
    res = CliRunner().invoke(_app(), ["import", "dryad", str(path), "-o", str(out)])
    assert res.exit_code == 2
    assert res.exception is None or isinstance(res.exception, SystemExit)
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "column 'Num_Successes'" in lines[0] and "Traceback" not in res.output
    assert not out.exists()


# ------------------------------------------------------------------ the real published files

@pytest.fixture(scope="module")
def dryad_dir() -> Path:
    env = os.environ.get("LBMSTATS_DRYAD_DIR")
    d = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "lbm-dryad"
    if not all((d / f).is_file() for f in DRYAD_FILES):
        pytest.skip(f"../shared/lbm-dryad not present: need {', '.join(DRYAD_FILES)} in {d} "
                    "(or set LBMSTATS_DRYAD_DIR)")
    return d


@pytest.mark.dryad
@pytest.mark.parametrize("name", DRYAD_FILES)
def test_real_files_import_and_round_trip(dryad_dir: Path, tmp_path: Path, name: str):
    path = dryad_dir / name
    df = read_dryad(path)
    ref = published_letters(path)
    data_rows = ref[~ref.is_aggregate | ref.pooled_only]
    assert len(df) == data_rows["n"].sum()
    # every imported group has exactly the published count and mean
    keys = ["panel", "task", "policy"] + (["data_fraction"] if "data_fraction" in df.columns else [])
    got = df.groupby(keys, dropna=False).agg(n=("trial", "size"), mean=(
        "task_completion" if "task_completion" in df.columns else "success", "mean")).reset_index()
    exp = data_rows.rename(columns={"method": "policy"})
    exp_keys = [k for k in keys if k != "data_fraction"] + (["data_fraction"] if "data_fraction" in df else [])
    merged = exp.merge(got, on=exp_keys, suffixes=("_pub", ""))
    assert len(merged) == len(exp)
    assert (merged["n"] == merged["n_pub"]).all()
    assert np.allclose(merged["mean"], merged["mean_pub"], atol=1e-6)
    by = ["domain", "condition"] + (["data_fraction"] if "data_fraction" in df.columns else [])
    out = tmp_path / "r.parquet"
    write_rollouts(df, out, group_by=by)
    back = read_rollouts(out, group_by=by)
    assert len(back) == len(df) and back["success"].sum() == df["success"].sum()


@pytest.mark.dryad
@pytest.mark.parametrize("name", ["Fig2.csv", "Fig4_DE.csv"])
def test_real_aggregates_are_pooled_copies_of_the_task_rows(dryad_dir: Path, name: str):
    """The claim behind leaving aggregates out: same multiset of outcomes as the per-task rows."""
    path = dryad_dir / name
    rows = list(csv.DictReader(path.open(newline="")))
    col = "Success/Failure" if "Success/Failure" in rows[0] else "Task_Progress_Results"
    df = read_dryad(path)
    value = "success" if col == "Success/Failure" else "task_completion"
    checked = 0
    for r in rows:
        if not r["Task"].startswith("Aggregate"):
            continue
        items = r[col].rstrip("'").strip("[]").split(",")
        pub = Counter(round(float(x), 6) if value != "success" else x == "True" for x in items)
        sub = df[(df.panel == r["Panel"]) & (df.policy == r["Method"])][value]
        ours = Counter(round(float(x), 6) if value != "success" else bool(x) for x in sub)
        assert pub == ours, (r["Panel"], r["Method"])
        checked += 1
    assert checked == {"Fig2.csv": 15, "Fig4_DE.csv": 4}[name]


@pytest.mark.dryad
def test_real_novel_station_panel_is_its_own_group(dryad_dir: Path):
    df = read_dryad(dryad_dir / "Fig2.csv")
    groups = df.groupby(["domain", "condition"])["panel"].unique()
    # the default grouping (domain, condition) separates the five panels of Fig. 2
    assert sorted(len(v) for v in groups) == [1, 1, 1, 1, 1]
    assert groups[("real", "station_shift")].tolist() == ["Fig2B_HW_Seen_NovelStation"]


def test_lbmstats_cli_end_to_end(fig_a: Path, tmp_path: Path):
    """Through the real entry point (lbmstats.cli.main registers the import sub-app), in this
    process (tests/cli_testutil.py)."""
    from cli_testutil import lbmstats as run

    out = tmp_path / "r.parquet"
    ok = run("import", "dryad", str(fig_a), "-o", str(out))
    assert ok.returncode == 0, ok.stderr
    assert len(read_rollouts(out)) == 63
    bad = _write(tmp_path / "bad.csv", "A", [_edit(_good_a(), 0, "Fig1A_Mars_Seen_Nominal")])
    res = run("import", "dryad", str(bad), "-o", str(tmp_path / "x.parquet"))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "row 1 (line 2), column 'Panel'" in res.stderr and "unknown environment 'Mars'" in res.stderr
