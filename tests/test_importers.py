"""The importers of lbmstats.io (`lbmstats import FORMAT ...`), from fixtures written here.

Each fixture follows the published schema of its format (the source files are cited in
docs/importers.md); the values are made up here, never copied from real evaluations.
"""

from __future__ import annotations

import csv
import io
import json
import os
import zlib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from lbmstats.cli import _register_plugins, app
from lbmstats.errors import UserError
from lbmstats.io import sniff
from lbmstats.io.dryad import SCHEMAS, grouping, parse_panel, published_letters, read_dryad
from lbmstats.io.fieldtrial import read_fieldtrial
from lbmstats.io.lbm_eval import read_lbm_eval
from lbmstats.io.lerobot import read_lerobot, read_lerobot_files
from lbmstats.io.table import parse_map, parse_outcomes, read_table
from lbmstats.schema import read_rollouts, validate_rollouts

_register_plugins()


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


# ------------------------------------------------------------------ dryad: all 20 files

def _bools(xs) -> str:
    return "[" + ",".join("True" if x else "False" for x in xs) + "]"


def _floats(xs) -> str:
    return "[" + ",".join(f"{x:.0f}." if float(x).is_integer() else f"{x:.8f}" for x in xs) + "]"


def _row(schema, panel, task, method, xs, letters, fraction=None, m=4):
    if schema in "AB":
        xs = [bool(x) for x in xs]
        row = [panel, task, method, _bools(xs), str(sum(xs)), str(len(xs)), repr(sum(xs) / len(xs)), letters]
    else:
        bins = [i / m for i in range(m + 1)]
        row = [panel, task, method, _floats(xs), _floats(bins), repr(float(np.mean(xs))), str(len(xs)), str(m),
               letters]
    if schema in "BD":
        row.insert(1, str(fraction))
    return row


def _write_dryad(path: Path, schema: str, rows) -> Path:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SCHEMAS[schema])
    w.writerows(rows)
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


# The README's file table gives each file's schema; panel names follow its naming convention
# (those of FigS14, S16 and S32 are the real ones quoted in issue 12, the others are written
# from the convention and the file descriptions).
DRYAD_FILES = {
    "Fig2": ("A", ["Fig2A_HW_Seen_Nominal", "Fig2B_HW_Seen_NovelStation"]),
    "Fig3": ("A", ["Fig3A_Sim_Unseen_Nominal", "Fig3B_Sim_Unseen_DistShift"]),
    "Fig4_AB": ("A", ["Fig4A_HW_Unseen_Nominal", "Fig4B_Sim_Unseen_Nominal"]),
    "Fig4_C": ("B", ["Fig4C_Sim_Unseen_Nominal_Scaling"]),
    "Fig4_DE": ("C", ["Fig4D_HW_Unseen_Nominal_Progress", "Fig4E_Sim_Unseen_Nominal_Progress"]),
    "Fig4_F": ("D", ["Fig4F_Sim_Unseen_Nominal_Progress_Scaling"]),
    "Fig5_A": ("A", ["Fig5A_Sim_Unseen_DistShift"]),
    "Fig5_B": ("B", ["Fig5B_Sim_Unseen_DistShift_Scaling"]),
    "Fig5_C": ("C", ["Fig5C_Sim_Unseen_DistShift_Progress"]),
    "Fig5_D": ("D", ["Fig5D_Sim_Unseen_DistShift_Progress_Scaling"]),
    "Fig6": ("C", ["Fig6_HW_Unseen_Nominal_Progress"]),
    "Fig7": ("D", ["Fig7_Sim_Unseen_Nominal_MeanProgress_Scaling"]),
    "FigS14": ("A", ["FigS14A_DiT-FP_Sim_Unseen_DistShift", "FigS14B_UNet-DP_Sim_Unseen_Nominal"]),
    "FigS15": ("A", ["FigS15A_DiT-FP_Sim_Unseen_Nominal", "FigS15B_UNet-DP_Sim_Unseen_Nominal"]),
    "FigS16": ("A", ["FigS16a_DiT-FP_Sim_Unseen_DistShift", "FigS16b_UNet-DP_Sim_Unseen_DistShift"]),
    "FigS28": ("C", ["FigS28A_HW_Unseen_Nominal_MeanProgress", "FigS28B_Sim_Unseen_Nominal_MeanProgress"]),
    "FigS29": ("C", ["FigS29_Sim_Unseen_DistShift_MeanProgress"]),
    "FigS32": ("A", ["FigS32A_Sim_Seen_Nominal", "FigS32B_Sim_Seen_Nominal_Filtered"]),
    "FigS33": ("A", ["FigS33A_Sim_Seen_Nominal", "FigS33B_Sim_Seen_DistShift"]),
}


def _dryad_fixture(tmp_path: Path, name: str) -> Path:
    schema, panels = DRYAD_FILES[name]
    g = np.random.default_rng(zlib.crc32(name.encode()))
    rows = []
    for panel in panels:
        fractions = [0.15, 1.0] if schema in "BD" else [None]
        for f in fractions:
            task = "Aggregate - Unseen Sim" if schema in "BD" else "TaskOne"
            for method in ("Single Task", "LBM finetuned"):
                xs = (g.random(12) < 0.5) if schema in "AB" else g.integers(0, 5, 12) / 4
                rows.append(_row(schema, panel, task, method, xs, "a", fraction=f))
    return _write_dryad(tmp_path / f"{name}.csv", schema, rows)


@pytest.mark.parametrize("name", list(DRYAD_FILES))
def test_every_published_dryad_file_imports(tmp_path: Path, name: str):
    path = _dryad_fixture(tmp_path, name)
    out = tmp_path / "r.parquet"
    res = invoke("import", "dryad", str(path), "-o", str(out), "--letters", str(tmp_path / "l.csv"))
    assert res.exit_code == 0, res.output
    df = read_dryad(path)
    by = grouping(df)
    back = read_rollouts(out, group_by=by)
    assert len(back) == len(df)
    assert set(df["panel"]) == set(DRYAD_FILES[name][1])
    # every published panel is its own group under the printed --by
    assert df.groupby(by)["panel"].nunique().max() == 1
    assert (f"--by {','.join(by)}" in res.output) == (by != ["domain", "condition"])


def test_the_nineteen_fixtures_cover_all_files_but_figs13():
    assert len(DRYAD_FILES) == 19 and "FigS13" not in DRYAD_FILES


def test_architecture_and_variant_tokens_become_columns(tmp_path: Path):
    p = parse_panel("FigS16b_UNet-DP_Sim_Unseen_DistShift")
    assert (p.figure, p.architecture, p.domain, p.seen, p.condition) == (
        "S16b", "UNet-DP", "sim", False, "distribution_shift")
    p = parse_panel("FigS32B_Sim_Seen_Nominal_Filtered")
    assert (p.variant, p.architecture, p.condition) == ("Filtered", None, "nominal")
    assert parse_panel("Fig4F_Sim_Unseen_Nominal_Progress_Scaling").variant is None
    with pytest.raises(ValueError, match="unknown architecture 'ViT-XX'"):
        parse_panel("FigS14A_ViT-XX_Sim_Unseen_Nominal")

    df = read_dryad(_dryad_fixture(tmp_path, "FigS14"))
    assert dict(zip(df["panel"], df["architecture"])) == {
        "FigS14A_DiT-FP_Sim_Unseen_DistShift": "DiT-FP", "FigS14B_UNet-DP_Sim_Unseen_Nominal": "UNet-DP"}
    assert "variant" not in df.columns
    ref = published_letters(tmp_path / "FigS14.csv")
    assert set(ref["architecture"]) == {"DiT-FP", "UNet-DP"}

    df = read_dryad(_dryad_fixture(tmp_path, "FigS32"))
    assert dict(zip(df["panel"], df["variant"])) == {"FigS32A_Sim_Seen_Nominal": "none",
                                                     "FigS32B_Sim_Seen_Nominal_Filtered": "Filtered"}
    # panels A and B share domain, condition, task and method: only the variant tells them apart
    assert grouping(df) == ["domain", "condition", "variant"]
    with pytest.raises(Exception, match="duplicate rollout"):
        validate_rollouts(df)
    validate_rollouts(df, group_by=grouping(df))


def test_figs15_architectures_in_one_condition_are_two_groups(tmp_path: Path):
    df = read_dryad(_dryad_fixture(tmp_path, "FigS15"))
    assert grouping(df) == ["domain", "condition", "architecture"]


def test_figs13_counts_only_stays_refused(tmp_path: Path):
    path = tmp_path / "FigS13.csv"
    path.write_text("Panel,Task,Method,Num_Successes,Num_Rollouts,Success_Rate,CLD_Letter\n"
                    "FigS13A_Sim_Seen_Nominal,T,M,1,2,0.5,a\n")
    res = invoke("import", "dryad", str(path), "-o", str(tmp_path / "r.parquet"))
    assert res.exit_code == 2 and "schema E (pre-aggregated counts)" in res.output
    assert not (tmp_path / "r.parquet").exists()


def test_bare_compare_on_a_dryad_csv_suggests_the_importer(tmp_path: Path):
    path = _dryad_fixture(tmp_path, "Fig6")
    res = invoke("compare", str(path))
    assert res.exit_code != 0
    with pytest.raises(UserError, match=r"lbmstats import dryad .*Fig6.csv -o rollouts.parquet"):
        from lbmstats.cli import _read_or_suggest_import
        _read_or_suggest_import(path, None)


# ------------------------------------------------------------------ lerobot

def _lerobot_single(path: Path, successes, start=1000, seeds=True) -> Path:
    eps = [{"episode_ix": i, "sum_reward": float(i), "max_reward": 1.0 if s else 0.0, "success": bool(s),
            "seed": (start + i) if seeds else None} for i, s in enumerate(successes)]
    info = {"per_episode": eps, "aggregated": {"avg_sum_reward": 0.0, "avg_max_reward": 0.0,
                                               "pc_success": 100.0 * float(np.mean(successes)),
                                               "eval_s": 1.0, "eval_ep_s": 0.1}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(info, indent=2))
    return path


def _lerobot_multi(path: Path, per_task: dict[tuple[str, int], list[bool]]) -> Path:
    tasks = [{"task_group": g, "task_id": t, "metrics": {"sum_rewards": [0.0] * len(s), "max_rewards": [0.0] * len(s),
                                                         "successes": s, "video_paths": []}}
             for (g, t), s in per_task.items()]
    allv = [x for s in per_task.values() for x in s]
    info = {"per_task": tasks, "per_group": {},
            "overall": {"pc_success": 100.0 * float(np.mean(allv)), "n_episodes": len(allv)}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(info, indent=2))
    return path


def test_lerobot_single_task_pairs_on_the_seed(tmp_path: Path):
    a = _lerobot_single(tmp_path / "act" / "eval_info.json", [1, 0, 1, 1, 0])
    b = _lerobot_single(tmp_path / "diffusion" / "eval_info.json", [0, 0, 1, 1, 1, 0], start=1000)
    r = read_lerobot_files([a, b], task="pusht")
    df = r.df
    assert sorted(df["policy"].unique()) == ["act", "diffusion"]  # default label: the folder
    assert df[df.policy == "act"]["trial"].tolist() == [1000, 1001, 1002, 1003, 1004]
    assert df[df.policy == "act"]["success"].tolist() == [True, False, True, True, False]
    v = validate_rollouts(df)
    # pairs: seeds 1000..1004 are common, 1005 is unpaired
    common = set(v[v.policy == "act"]["trial"]) & set(v[v.policy == "diffusion"]["trial"])
    assert common == set(range(1000, 1005))


def test_lerobot_multi_task_needs_the_start_seed(tmp_path: Path):
    f = _lerobot_multi(tmp_path / "pi0" / "eval_info.json",
                       {("libero_10", 0): [True, False, True], ("libero_10", 1): [False, False, True]})
    with pytest.raises(UserError, match=r"per_task'.*--start-seed N"):
        read_lerobot(f, "pi0")
    r = read_lerobot(f, "pi0", start_seed=7)
    assert r.df["task"].unique().tolist() == ["libero_10/0", "libero_10/1"]
    assert r.df["trial"].tolist() == [7, 8, 9, 7, 8, 9]
    assert r.df["seed"].tolist() == [7, 8, 9, 7, 8, 9]
    assert "seeds reconstructed as 7 + episode index" in r.notes[0]
    data = json.loads(f.read_text())
    data["per_task"][1]["n_success"] = 2  # newer lerobot_eval adds counts per task; they are checked
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(UserError, match=r"per_task\[1\], field 'n_success': 2 but metrics.successes has 1"):
        read_lerobot(tmp_path / "bad.json", "pi0", start_seed=7)
    u = read_lerobot_files([f, f], ["x", "y"], unpaired=True).df
    # unpaired: the two files share no trial number, so no pair forms
    assert not set(u[u.policy == "x"]["trial"]) & set(u[u.policy == "y"]["trial"])


def test_lerobot_single_task_seed_is_checked_against_start_seed(tmp_path: Path):
    f = _lerobot_single(tmp_path / "p" / "eval_info.json", [1, 0, 1], start=5)
    with pytest.raises(UserError, match=r"per_episode\[0\], field 'seed': 5 is not start seed 1000"):
        read_lerobot(f, "p", start_seed=1000)


def test_lerobot_unseeded_episodes_need_unpaired(tmp_path: Path):
    f = _lerobot_single(tmp_path / "p" / "eval_info.json", [1, 0, 1], seeds=False)
    with pytest.raises(UserError, match=r"record per_episode\[0\], field 'seed': null.*--unpaired"):
        read_lerobot(f, "p")
    assert read_lerobot(f, "p", unpaired=True).df["seed"].isna().all()


# ------------------------------------------------------------------ lbm_eval

def _lbm_eval(path: Path, entries) -> Path:
    evals = []
    for skill, idx, state in entries:
        e = {"skill_type": skill, "scenario_index": idx, "is_pending": state == "pending",
             "total_time": None, "is_success": None, "failure_message": None}
        if state in ("ok", "fail"):
            e.update(total_time=12.5, is_success=state == "ok")
        elif state == "crash":
            e.update(is_success=False, failure_message="Traceback (most recent call last):\n  boom\n")
        evals.append(e)
    done = [e for e in evals if not e["is_pending"]]
    data = {"num_processes": 1, "elapsed_time": 3.0, "num_requested_evaluations": len(evals),
            "num_evaluated": len(done), "num_success": sum(bool(e["is_success"]) for e in done),
            "success_rate": 0.0, "evaluations": evals}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2))
    return path


def test_lbm_eval_pairs_on_skill_and_scenario_and_reports_pending(tmp_path: Path):
    f = _lbm_eval(tmp_path / "lbm" / "results-2025.json",
                  [("put_mug", 0, "ok"), ("put_mug", 1, "fail"), ("put_mug", 2, "pending"),
                   ("turn_cup", 0, "crash"), ("turn_cup", 1, "ok")])
    r = read_lbm_eval(f, "lbm")
    df = r.df
    assert list(zip(df["task"], df["trial"], df["success"])) == [
        ("put_mug", 0, True), ("put_mug", 1, False), ("turn_cup", 0, False), ("turn_cup", 1, True)]
    assert any("1 pending evaluation(s) not counted (put_mug 1)" in n for n in r.notes)
    assert any("1 evaluation(s) ended in an exception" in n for n in r.notes)
    validate_rollouts(df)


def test_lbm_eval_counts_are_checked(tmp_path: Path):
    f = _lbm_eval(tmp_path / "x" / "results.json", [("a", 0, "ok")])
    data = json.loads(f.read_text())
    data["num_success"] = 0
    f.write_text(json.dumps(data))
    with pytest.raises(UserError, match="field 'num_success': 0 but the evaluations hold 1"):
        read_lbm_eval(f, "x")


# ------------------------------------------------------------------ fieldtrial

FT_HEADER = ("trial_id,seq,block,replicate,condition,arm,status,attempt,stage_index,success,termination,"
             "duration_s,failure_tags,operator,rig,session_id,started_at,origin,invalid_reason,notes")


def _ft(path: Path, rows) -> Path:
    lines = [FT_HEADER]
    for i, (block, cond, arm, status, success) in enumerate(rows, start=1):
        lines.append(f"t{i},{i},{block},1,\"slot={cond}\",{arm},{status},1,2,{success},done,31.5,,rok,rig1,s1,"
                     f"2026-05-01T10:{i:02d}:00+00:00,console,,")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_fieldtrial_randomized_blocks_pair_on_block(tmp_path: Path):
    f = _ft(tmp_path / "ft.csv", [(1, 3, "base", "completed", "True"), (1, 3, "new", "completed", "False"),
                                  (2, 5, "new", "completed", "True"), (2, 5, "base", "invalid", ""),
                                  (2, 5, "base", "completed", "True")])
    r = read_fieldtrial(f, task="stack")
    df = validate_rollouts(r.df)
    assert df["trial"].tolist() == [1, 1, 2, 2, 2]
    assert df["status"].tolist() == ["ok", "ok", "ok", "invalid", "ok"]
    assert df["start_condition"].iloc[0] == "slot=3" and df["evaluator"].iloc[0] == "rok"
    assert "randomized blocks" in r.notes[0] and "1 invalid" in r.notes[1]


def test_fieldtrial_crossover_pairs_on_cycle_and_condition(tmp_path: Path):
    rows = [(1, 1, "a", "completed", "True"), (1, 2, "a", "completed", "False"),
            (2, 1, "b", "completed", "False"), (2, 2, "b", "completed", "True"),
            (3, 1, "b", "completed", "True"), (3, 2, "b", "completed", "True"),
            (4, 1, "a", "completed", "True"), (4, 2, "a", "completed", "False")]
    r = read_fieldtrial(_ft(tmp_path / "x.csv", rows))
    df = validate_rollouts(r.df)
    keys = list(zip(df["cycle"], df["start_condition"], df["trial"]))
    # the same (cycle, condition) gets the same trial for both arms, different ones differ
    assert len({(c, s) for c, s, _ in keys}) == len({t for *_, t in keys}) == 4
    assert "crossover" in r.notes[0]


# ------------------------------------------------------------------ generic table

def test_table_with_mapping_and_outcome_encoding(tmp_path: Path):
    f = tmp_path / "runs.csv"
    f.write_text("ckpt,env,is_success,episode\nv1,push,1,0\nv1,push,0,1\nv2,push,1,0\nv2,push,1,1\n")
    mapping = parse_map("policy=ckpt,task=env,success=is_success,trial=episode")
    with pytest.raises(UserError, match=r"row 1 \(line 2\), column 'success': '1' is not true or false; "
                                        r".*--outcomes 1/0"):
        read_table(f, mapping)
    df = validate_rollouts(read_table(f, mapping, parse_outcomes("1/0")).df)
    assert df["success"].tolist() == [True, False, True, True]
    assert df["policy"].tolist() == ["v1", "v1", "v2", "v2"]
    j = tmp_path / "runs.jsonl"
    j.write_text("\n".join(json.dumps({"task": "t", "outcome": o, "trial": i}) for i, o in
                           enumerate(["success", "failure", "SUCCESS"])) + "\n")
    df = read_table(j, parse_map("success=outcome"), parse_outcomes("success/failure"), policy="p").df
    assert df["success"].tolist() == [True, False, True]
    with pytest.raises(UserError, match="neither a success"):
        read_table(j, parse_map("success=outcome"), parse_outcomes("1/0"), policy="p")


@pytest.mark.parametrize("spec, fragment", [("success", "expected schema_column=file_column"),
                                            ("winner=x", "not a rollout-table column")])
def test_table_bad_mapping(spec, fragment):
    with pytest.raises(UserError, match=fragment):
        parse_map(spec)


# ------------------------------------------------------------------ bad input, every importer, through the CLI

def _bad_inputs(tmp_path: Path):
    """(format, file, extra args, expected fragments of the one error line)."""
    d = tmp_path
    lr = _lerobot_single(d / "lr" / "eval_info.json", [1, 0])
    data = json.loads(lr.read_text())
    del data["per_episode"][1]["success"]
    (d / "lr_missing.json").write_text(json.dumps(data))
    (d / "lr_empty.json").write_text(json.dumps({"per_episode": [], "aggregated": {}}))
    (d / "lr_unknown.json").write_text(json.dumps({"episodes": []}))
    le = _lbm_eval(d / "le" / "results.json", [("a", 0, "ok")])
    data = json.loads(le.read_text())
    del data["evaluations"][0]["scenario_index"]
    (d / "le_missing.json").write_text(json.dumps(data))
    (d / "le_version.json").write_text(json.dumps({"schema_version": 3, "evaluations": []}))
    (d / "le_pending.json").write_text(json.dumps(json.loads(_lbm_eval(d / "x" / "p.json", [("a", 0, "pending")]).read_text())))
    ft = _ft(d / "ft_ok.csv", [(1, 1, "a", "completed", "True")])
    (d / "ft_missing.csv").write_text(ft.read_text().replace("success,", "outcome,", 1))
    (d / "ft_empty.csv").write_text(FT_HEADER + "\n")
    (d / "ft_bad.csv").write_text(ft.read_text().replace(",completed,", ",running,"))
    (d / "tb_empty.csv").write_text("policy,task,success\n")
    return [
        ("lerobot", d / "lr_missing.json", [], ["per_episode[1]", "field 'success'", "missing"]),
        ("lerobot", d / "lr_empty.json", [], ["field 'per_episode'", "empty evaluation"]),
        ("lerobot", d / "lr_unknown.json", [], ["unknown eval_info.json layout"]),
        ("lerobot", le, [], ["lbm_eval results file", "lbmstats import lbm_eval"]),
        ("lerobot", ft, [], ["not JSON"]),
        ("lbm_eval", d / "le_missing.json", [], ["evaluations[0]", "field 'scenario_index'", "missing"]),
        ("lbm_eval", d / "le_version.json", [], ["field 'schema_version'", "unknown schema version 3"]),
        ("lbm_eval", d / "le_pending.json", [], ["empty evaluation: all 1 entries are pending"]),
        ("lbm_eval", lr, [], ["LeRobot's eval_info.json", "lbmstats import lerobot"]),
        ("fieldtrial", d / "ft_missing.csv", [], ["column 'success'", "not a fieldtrial export"]),
        ("fieldtrial", d / "ft_empty.csv", [], ["empty evaluation"]),
        ("fieldtrial", d / "ft_bad.csv", [], ["row 1 (line 2), column 'status'", "unknown status 'running'"]),
        ("fieldtrial", lr, [], ["not a fieldtrial export"]),
        ("table", d / "tb_empty.csv", [], ["empty evaluation"]),
        ("table", ft, ["--map", "policy=arm,success=outcome"], ["--map success=outcome: no such column"]),
        ("dryad", ft, [], ["matches none of the Dryad schemas"]),
    ]


def test_bad_input_of_every_importer_is_one_line_exit_2_nothing_written(tmp_path: Path):
    for fmt, path, extra, fragments in _bad_inputs(tmp_path):
        out = tmp_path / "out" / "r.parquet"
        res = CliRunner().invoke(app, ["import", fmt, str(path), "-o", str(out), *extra])
        assert res.exit_code == 2, (fmt, path, res.output)
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and "Traceback" not in res.output, (fmt, res.output)
        assert str(path) in lines[0], (fmt, lines[0])
        for frag in fragments:
            assert frag in lines[0], (fmt, frag, lines[0])
        assert not out.exists() and not (out.parent.exists() and os.listdir(out.parent)), fmt


def test_a_bad_second_file_writes_nothing(tmp_path: Path):
    good = _lerobot_single(tmp_path / "a" / "eval_info.json", [1, 0, 1])
    bad = tmp_path / "b" / "eval_info.json"
    bad.parent.mkdir()
    bad.write_text("{")
    out = tmp_path / "r.parquet"
    out.write_bytes(b"old")
    res = invoke("import", "lerobot", str(good), str(bad), "-o", str(out))
    assert res.exit_code == 2 and "not JSON" in res.output
    assert out.read_bytes() == b"old"  # the previous file is untouched


def test_import_cli_end_to_end_and_compare(tmp_path: Path):
    a = _lerobot_single(tmp_path / "act" / "eval_info.json", [1] * 18 + [0] * 2)
    b = _lerobot_single(tmp_path / "diff" / "eval_info.json", [0] * 15 + [1] * 5)
    out = tmp_path / "r.parquet"
    res = invoke("import", "lerobot", str(a), str(b), "-o", str(out), "--policy", "ACT", "--policy", "DP",
                 "--task", "pusht")
    assert res.exit_code == 0, res.output
    assert "wrote 40 rollouts (2 policies, 1 tasks)" in res.output
    df = read_rollouts(out)
    assert sorted(df["policy"].unique()) == ["ACT", "DP"]
    res = invoke("compare", str(out), "--summary")
    assert res.exit_code == 0, res.output
    assert res.output.strip() == "sim / nominal / pusht: ACT=a DP=b"


def test_sniff_names_the_format(tmp_path: Path):
    assert sniff(_lerobot_single(tmp_path / "a" / "eval_info.json", [1])) == "lerobot"
    assert sniff(_lbm_eval(tmp_path / "b" / "r.json", [("a", 0, "ok")])) == "lbm_eval"
    assert sniff(_ft(tmp_path / "f.csv", [(1, 1, "a", "completed", "True")])) == "fieldtrial"
    assert sniff(_dryad_fixture(tmp_path, "Fig2")) == "dryad"
    (tmp_path / "plain.csv").write_text("policy,task,success\n")
    assert sniff(tmp_path / "plain.csv") is None


def test_version_option():
    from lbmstats import __version__

    res = invoke("--version")
    assert res.exit_code == 0 and res.output.strip() == f"lbmstats {__version__}"
    # one version source: pyproject.toml reads lbmstats.__version__ instead of repeating it
    import tomllib

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert "version" not in project["project"] and project["project"]["dynamic"] == ["version"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "lbmstats.__version__"}


def test_table_validation_names_the_input_file_and_line(tmp_path: Path):
    f = tmp_path / "runs.csv"
    f.write_text("policy,task,success,trial\np,t,true,0\np,t,false,x\n")
    out = tmp_path / "r.parquet"
    res = invoke("import", "table", str(f), "-o", str(out))
    assert res.exit_code == 2
    assert f"{f}, row 2 (line 3), column 'trial': 'x' is not an integer" in res.output
    assert not out.exists()


def test_duplicates_across_files_name_the_inputs(tmp_path: Path):
    a = _lerobot_single(tmp_path / "same" / "eval_info.json", [1, 0])
    b = _lerobot_single(tmp_path / "other" / "eval_info.json", [1, 1])
    res = invoke("import", "lerobot", str(a), str(b), "--policy", "p", "--policy", "p", "-o",
                 str(tmp_path / "r.parquet"))
    assert res.exit_code == 2
    assert "the table of 2 files" in res.output and "duplicate rollout" in res.output
    assert "policy='p'" in res.output and "trial=1000" in res.output


@pytest.mark.parametrize("content, message", [
    (None, "no such file"),
    (b"trial_id,arm\n\xe9t\xe9,A\n", r"not UTF-8 text \(byte 13\)"),
    (b'"trial_id,arm\nA,B\n', "malformed CSV"),  # a quote left open in the header
])
def test_csv_exports_share_one_reading_rule(tmp_path: Path, content, message):
    """Dryad and fieldtrial exports are opened by lbmstats.io._common.open_csv: the same one line
    for a missing file, non-UTF-8 bytes and malformed CSV."""
    import re

    from lbmstats.errors import RolloutTableError
    from lbmstats.io.dryad import read_dryad

    f = tmp_path / "x.csv"
    if content is not None:
        f.write_bytes(content)
    for read in (read_fieldtrial, read_dryad):
        with pytest.raises(RolloutTableError, match=f"^{re.escape(str(f))}: {message}"):
            read(f)
