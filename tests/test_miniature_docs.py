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
    """Data fraction -> (decision symbol ">" or "~", Welch p) of the pair in each fraction's
    task-completion group of a `compare --by domain,condition,data_fraction` text output under
    docs/miniature/ (see `_decisions`)."""
    return {f: (">" if winner else "~", p) for f, (winner, p) in _welch_winner(table, task, condition).items()}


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


V4_SECTION = "**Both targets under v4, measured 2026-12-17**"
V4_TABLES = {"mug_on_coaster": "v4/mug_on_coaster_rollouts.parquet",
             "carrot_in_blue_bin": "v4/carrot_in_blue_bin_rollouts.parquet"}


def _v4_section() -> str:
    doc = _doc()
    start = doc.index(V4_SECTION)
    return doc[start:doc.index("### After v4", start)]


def _decisions(table: str, task: str, metric: str, condition: str = "nominal") -> dict[float, tuple[str, str]]:
    """Data fraction -> (the pair's winner or "" when undecided, the rest of its line) in each
    fraction's `metric` group of a `compare --by domain,condition,data_fraction` text output. The
    better policy is printed first: "A > B" (A won) or "A ~ B" (undecided)."""
    text = re.sub(r"\s+", " ", (DOCS / "miniature" / table).read_text())
    out = {}
    head = rf"{metric} · domain=sim, condition={condition}, data_fraction=([\d.]+), task={task}\b"
    for m in re.finditer(head, text):
        w = re.compile(r"(\S+) ([>~]) \S+ \((?:lai|welch), α=0\.05; ([^)]*)\)").search(text, m.end())
        assert w is not None
        out[float(m.group(1))] = (w.group(1) if w.group(2) == ">" else "", w.group(3))
    return out


def _lai(table: str, task: str, condition: str = "nominal") -> dict[float, tuple[str, int | None]]:
    """Data fraction -> (the winner or "", the pair Lai's test stopped at or None)."""
    out = {}
    for f, (winner, rest) in _decisions(table, task, "success", condition).items():
        stop = re.match(r"stopped at pair (\d+)", rest)
        assert (stop is not None) == bool(winner), rest
        out[f] = (winner, int(stop.group(1)) if stop else None)
    return out


def _welch_winner(table: str, task: str, condition: str = "nominal") -> dict[float, tuple[str, float]]:
    """Data fraction -> (the winner or "", Welch's p)."""
    return {f: (w, float(rest.split("p=")[1])) for f, (w, rest) in _decisions(table, task, "task completion",
                                                                                 condition).items()}


def _assert_successes_quoted_on_the_trials_of(version: str, reference: str, section: str) -> None:
    """`section` quotes `version`'s nominal successes per target, and its trials are `reference`'s."""
    for task in V4_TABLES:
        table = f"{version}/{task}_rollouts.parquet"
        s = _successes(table)
        phrase = f"`{task}`: finetuned {_counts(s, 'finetuned')}, single-task {_counts(s, 'single_task')}"
        assert phrase in section, f"miniature.md does not quote {version}'s {task} successes: {phrase!r}"
        key = ["policy", "condition", "trial"]
        a, b = (pd.read_parquet(DOCS / "miniature" / t).sort_values(key)
                for t in (f"{reference}/{task}_rollouts.parquet", table))
        assert (a["seed"].to_numpy() == b["seed"].to_numpy()).all(), f"{version}'s {task} trials are not {reference}'s"


def test_v4_success_counts_are_the_tables_on_v2s_trials() -> None:
    _assert_successes_quoted_on_the_trials_of("v4", "v2", _v4_section())


def test_v4_lai_decisions_are_the_compare_output() -> None:
    section = _v4_section()
    mug, carrot = (_lai("v4/compare_by_fraction.txt", t) for t in V4_TABLES)
    assert sorted(mug) == sorted(carrot) == [0.1, 0.25, 0.5, 1.0]
    assert mug[1.0][0] == "single_task_100" and all(mug[f] == ("", None) for f in (0.1, 0.25, 0.5))
    assert carrot[0.25][0] == "single_task_25" and all(carrot[f] == ("", None) for f in (0.1, 0.5, 1.0))
    assert f"single-task better at 100 % (stopped at pair {mug[1.0][1]})" in section
    assert f"single-task better at 25 % (pair {carrot[0.25][1]})" in section


def test_v4_welch_p_values_are_the_compare_output() -> None:
    section = _v4_section()
    carrot = _welch_winner("v4/compare_by_fraction.txt", "carrot_in_blue_bin")
    mug = _welch_winner("v4/compare_by_fraction.txt", "mug_on_coaster")
    m = re.search(r"single-task better at every fraction of carrot \(p = ([^,]+), ([^,]+), ([^,]+), ([^ ]+) at "
                  r"10 / 25 / 50 / 100 %\) and at 25, 50 and 100 % of mug \(p = ([^,]+), ([^,]+), ([^;]+); "
                  r"10 %: p = ([\d.]+)\)", section)
    assert m is not None, "miniature.md's v4 section no longer states its Welch p-values"
    actual = [carrot[f] for f in (0.1, 0.25, 0.5, 1.0)] + [mug[f] for f in (0.25, 0.5, 1.0, 0.1)]
    for q, (_, p) in zip((float(x) for x in m.groups()), actual):
        assert q == pytest.approx(p, rel=0.06)
    assert all(w.startswith("single_task_") for w, _ in actual[:7]) and actual[7][0] == ""


def test_v4_lbm_check_and_pass_mark_are_the_outputs() -> None:
    tables = {v: pd.read_parquet(DOCS / "miniature" / v / "lbm_pretraining_tasks.parquet") for v in ("v2", "v3", "v4")}
    key = ["task", "trial"]
    assert all((tables["v2"].sort_values(key)["seed"].to_numpy() == t.sort_values(key)["seed"].to_numpy()).all()
               for t in tables.values())
    n = {v: int(t["success"].sum()) for v, t in tables.items()}
    per = tables["v4"].groupby("task")["success"].sum()
    section = _v4_section()
    assert f"{n['v4']} of 180 (v3: {n['v3']}, v2: {n['v2']})" in section
    assert (f"`mug_on_plate` {int(per['mug_on_plate'])} of 20 again, `apple_on_plate` {int(per['apple_on_plate'])}, "
            f"`lemon_in_red_bin` {int(per['lemon_in_red_bin'])}") in section
    rows = {}
    for summary in ("v4/summary.md", "v4/vs_v2_summary.md"):
        text = (DOCS / "miniature" / summary).read_text()
        assert "nominal: the pass mark holds on 0 of 2 targets" in text, summary
        rows.update({(summary, task): r for task, r in _pass_mark_rows(summary).items()})
    assert rows["v4/summary.md", "mug_on_coaster"] == ("no", "no", "no")
    assert rows["v4/summary.md", "carrot_in_blue_bin"] == ("no", "yes", "no")
    assert all(rows["v4/vs_v2_summary.md", t] == ("no", "no", "no") for t in V4_TABLES)
    assert "**Pass mark: not met** on either target (A fails on both; B fails for mug and holds for carrot" in section
    assert "it fails too, B included" in section


def test_v4_single_task_against_v2s_is_the_compare_output() -> None:
    section = _v4_section()
    st = {v: {t: _successes(f"{v}/{t}_rollouts.parquet") for t in V4_TABLES} for v in ("v2", "v4")}
    c = {t: _lai("v4/compare_single_task_v2_v4.txt", t) for t in V4_TABLES}
    assert [c["carrot_in_blue_bin"][f][0] for f in (0.5, 1.0)] == ["v2_single_task_50", "v2_single_task_100"]
    assert c["mug_on_coaster"][0.5][0] == "v2_single_task_50"
    cr = [st[v]["carrot_in_blue_bin"][f"single_task_{p}"] for v in ("v2", "v4") for p in (50, 100)]
    assert cr[0] == cr[1] and cr[2] == cr[3]
    assert (f"on carrot at 50 and 100 % ({cr[0]} against {cr[2]} successes at each; Lai stopped at pairs "
            f"{c['carrot_in_blue_bin'][0.5][1]} and {c['carrot_in_blue_bin'][1.0][1]})") in section
    mug = (st["v2"]["mug_on_coaster"]["single_task_50"], st["v4"]["mug_on_coaster"]["single_task_50"])
    assert f"on mug at 50 % ({mug[0]} against {mug[1]}, pair {c['mug_on_coaster'][0.5][1]})" in section
    assert all(c[t][f] == ("", None) for t in V4_TABLES for f in (0.1, 0.25)
               ) and c["mug_on_coaster"][1.0] == ("", None)


def test_where_it_stands_states_v4s_significant_fractions_as_compare_does() -> None:
    doc = _doc()
    top = doc[doc.index("**Where it stands"):doc.index("## Design")]
    mug, carrot = (_lai("v4/compare_by_fraction.txt", t) for t in V4_TABLES)
    sig = {t: [f"{round(f * 100)} %" for f, (w, _) in sorted(d.items()) if w] for t, d in zip(V4_TABLES, (mug, carrot))}
    assert sig == {"mug_on_coaster": ["100 %"], "carrot_in_blue_bin": ["25 %"]}
    assert ("under v4 at 100 % on `mug_on_coaster` and 25 % on `carrot_in_blue_bin`, the other v4 fractions "
            "undecided") in top
    assert all(not w.startswith("finetuned") for d in (mug, carrot) for w, _ in d.values())


def _section(start: str, end: str) -> str:
    doc = _doc()
    i = doc.index(start)
    return doc[i:doc.index(end, i)]


def _replay(name: str) -> dict[str, dict[str, object]]:
    """Checkpoint stem -> successes, moved-object counts, median and within-2-cm count of a
    `miniature_which_object_moves.py` output under docs/miniature/v4/."""
    out: dict[str, dict[str, object]] = {}
    text = (DOCS / "miniature" / "v4" / name).read_text()
    for m in re.finditer(r"(\w+)\.safetensors: (\d+)/20 successes; trials in which each object moved over 5 cm: "
                         r"(\{[^}]*\}); nothing moved in \d+\n.*median ([\d.]+), within 2 cm in (\d+) of 20", text):
        moved = {k: int(v) for k, v in re.findall(r"'(\w+)': (\d+)", m.group(3))}
        out[m.group(1)] = {"successes": int(m.group(2)), "moved": moved, "median": m.group(4), "near": int(m.group(5))}
    return out


def _same_trials_as_the_lbm_check(table: str) -> pd.Series:
    diag = pd.read_parquet(DOCS / "miniature" / "v4" / table)
    lbm = pd.read_parquet(DOCS / "miniature" / "v4" / "lbm_pretraining_tasks.parquet")
    lbm = lbm[lbm["task"] == "mug_on_plate"].sort_values("trial")
    for policy, g in diag.groupby("policy"):
        g = g.sort_values("trial")
        assert len(g) == 20 and (g["seed"].to_numpy() == lbm["seed"].to_numpy()).all(), policy
    return pd.concat([diag.groupby("policy")["success"].sum(), pd.Series({"lbm": int(lbm["success"].sum())})])


def test_v4_two_task_diagnostic_is_its_table_and_replays() -> None:
    n = _same_trials_as_the_lbm_check("diagnostic_mug_on_plate.parquet")
    mug, apple = _replay("diagnostic_which_object_moves.txt"), _replay("diagnostic_which_object_moves_apple.txt")
    for stem, policy in (("two_task", "two_task"), ("single_mug_on_plate", "single_task"), ("lbm", "lbm")):
        assert mug[stem]["successes"] == n[policy], stem  # the replay is the evaluated policy
    cut = _section("Cut-offs (added after a review", "**The diagnostic's result**")
    assert "committed at 11:21:28 UTC" in cut and "treat these cut-offs as not blind" in cut
    assert ("If the single-task run succeeds in fewer than 3 of 20, the diagnostic cannot separate anything "
            "(inconclusive). Otherwise: two-task at least 3 of 20 reads \"the number of tasks\"; two-task at most "
            "1 of 20 with the apple moved over 5 cm in at least 3 trials reads \"same-scene confusion\"") in cut
    result = _section("**The diagnostic's result**", "**A capacity diagnostic")
    assert (f"single-task {n['single_task']} of 20, two-task {n['two_task']} of 20, the v4 LBM {n['lbm']} of 20, "
            "on the same trials") in result
    reading = ("**inconclusive**" if n["single_task"] < 3 or not (n["two_task"] >= 3 or (
        n["two_task"] <= 1 and mug["two_task"]["moved"].get("apple", 0) >= 3)) else "a reading")
    assert f"By the cut-offs: {reading}" in result
    t, lb, st = mug["two_task"], mug["lbm"], mug["single_mug_on_plate"]
    assert (f"moved the apple over 5 cm in {t['moved']['apple']} trial (LBM {lb['moved']['apple']}, single-task "
            f"{st['moved']['apple']})") in result
    assert (f"median {t['median']} cm, within 2 cm in {t['near']} trials; LBM {lb['median']} cm and {lb['near']}; "
            f"single-task {st['median']} cm and {st['near']})") in result
    assert f"moves the mug in {t['moved']['mug']} trials (LBM {lb['moved']['mug']}, single-task {st['moved']['mug']})" in result
    none = {k: "none" if v["near"] == 0 else str(v["near"]) for k, v in apple.items()}
    assert (f"median of {apple['two_task']['median']} cm, within 2 cm in {none['two_task']} of the 20 trials "
            f"(LBM {apple['lbm']['median']} cm, {none['lbm']};") in result


def test_v4_capacity_diagnostic_is_its_table_and_replay() -> None:
    n = _same_trials_as_the_lbm_check("diagnostic_wide_mug_on_plate.parquet")
    r = _replay("diagnostic_wide_which_object_moves.txt")
    assert r["single_wide"]["successes"] == n["single_task_wide"] and r["two_task_wide"]["successes"] == n["two_task_wide"]
    cut = _section("**A capacity diagnostic, stated before its results**", "**The capacity diagnostic's result**")
    assert ("the wide single-task policy must come within 2 cm of the mug in at least 10 of 20 trials" in cut
            and "within 2 cm in at least 10 of 20 reads \"capacity\"" in cut and "in at most 6 reads \"not the width\"" in cut)
    result = _section("**The capacity diagnostic's result**", "### History")
    sw, tw = r["single_wide"], r["two_task_wide"]
    assert (f"the wide single-task policy came within 2 cm of the mug in {sw['near']} of 20 trials "
            f"(median {sw['median']} cm) and succeeded in {n['single_task_wide']}; the wide two-task "
            f"policy within 2 cm in {tw['near']} of 20 (median {tw['median']} cm) and "
            f"succeeded in {n['two_task_wide']}") in result
    reading = ("inconclusive" if sw["near"] < 10 else "capacity" if tw["near"] >= 10
               else "not the width" if tw["near"] <= 6 else "inconclusive")
    assert f'By the cut-offs: **"{reading}"**' in result


def test_where_it_stands_names_the_one_fraction_where_finetuned_succeeded_more() -> None:
    top = _section("**Where it stands", "## Design")
    more = []
    for v, tasks in (("v2", V4_TABLES), ("v3", ["mug_on_coaster"]), ("v4", V4_TABLES), ("v5", V4_TABLES),
                     ("v6", V4_TABLES)):
        for task in tasks:
            s = _successes(f"{v}/{task}_rollouts.parquet")
            more += [(v, task, p, s[f"finetuned_{p}"], s[f"single_task_{p}"]) for p in FRACTIONS
                     if s[f"finetuned_{p}"] > s[f"single_task_{p}"]]
    assert more == [("v2", "carrot_in_blue_bin", 10, 13, 11)]
    assert "but one (v2 carrot 10 %: 13 against 11, undecided)" in top
    assert _lai("v2/compare_by_fraction.txt", "carrot_in_blue_bin")[0.1] == ("", None)


def _letters(table: str, task: str, condition: str = "nominal") -> dict[str, str]:
    """Policy -> CLD letters in the success group of one task of a `compare --by domain,condition` text."""
    text = (DOCS / "miniature" / table).read_text()
    start = text.index(f"success · domain=sim, condition={condition}, task={task}")
    block = text[start:text.index("\n\n", start)]
    return {m.group(1): m.group(2) for m in re.finditer(r"^(\w+)\s+│.*│ (\w+)\s*$", block, re.M)}


def test_v4_letters_funnel_and_physical_shift_are_the_outputs() -> None:
    section = _v4_section()
    mug, carrot = (_letters("v4/compare_all.txt", t) for t in V4_TABLES)
    assert len(mug) == len(carrot) == 8
    assert mug["single_task_100"] == "a" and {v for k, v in mug.items() if k != "single_task_100"} == {"b"}
    assert "mug, single-task 100 % `a` and every other policy `b`" in section
    assert (carrot["single_task_100"], carrot["finetuned_10"], carrot["finetuned_50"], carrot["finetuned_100"]) == (
        "a", "d", "abcd", "abcd")
    assert "carrot, single-task 100 % `a`, finetuned 10 % `d`, finetuned 50 % and 100 % `abcd`" in section
    summary = (DOCS / "miniature" / "v4" / "summary.md").read_text()
    funnel = {}
    for task in V4_TABLES:
        block = summary[summary.index(f"{task}, nominal:"):]
        for policy in ("finetuned_100", "single_task_100"):
            row = re.search(rf"^\| {policy} \| 100 \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|", block, re.M)
            funnel[task, policy] = " / ".join(row.groups())
    assert (f"mug finetuned {funnel['mug_on_coaster', 'finetuned_100']} against single-task "
            f"{funnel['mug_on_coaster', 'single_task_100']}; carrot {funnel['carrot_in_blue_bin', 'finetuned_100']} "
            f"against {funnel['carrot_in_blue_bin', 'single_task_100']}") in section
    shift = {t: _successes(table, "physical_shift") for t, table in V4_TABLES.items()}
    ranges = {t: f"{min(s.values())}-{max(s.values())}" for t, s in shift.items()}
    assert f"success undecided everywhere (mug {ranges['mug_on_coaster']}, carrot {ranges['carrot_in_blue_bin']} of 100)" in section
    assert all(w == "" for t in V4_TABLES for w, _ in _lai("v4/compare_by_fraction.txt", t, "physical_shift").values())


def test_v4_single_task_comparison_counts_its_decided_tests() -> None:
    decided = sum(bool(w) for t in V4_TABLES for c in ("nominal", "physical_shift")
                  for w, _ in _lai("v4/compare_single_task_v2_v4.txt", t, c).values())
    assert decided == 3 and "16 Lai tests" in _v4_section() and "the other 13 are undecided" in _v4_section()


def _instruction_check_summaries() -> dict[tuple[str, str], dict[str, float]]:
    """(pair, policy) -> d_I, d_N, err, R and the nearer count, from the committed check's output."""
    out: dict[tuple[str, str], dict[str, float]] = {}
    pair = ""
    for line in (DOCS / "miniature" / "v4" / "instruction_check.txt").read_text().splitlines():
        if m := re.match(r"(\w+) vs (\w+), 20 trials", line):
            pair = f"{m[1]}/{m[2]}"
        m = re.match(r"(\S+)\.safetensors: d_I ([\d.]+), d_N ([\d.]+), err ([\d.]+); R = d_I / d_E = ([\d.]+); "
                     r"\w+'s instruction ends nearer the \w+ in (\d+) of 20", line)
        if m:
            out[(pair, m[1])] = dict(zip(("d_I", "d_N", "err", "R", "nearer"), map(float, m.groups()[1:])))
    return out


def test_instruction_check_table_is_the_scripts_output() -> None:
    got = _instruction_check_summaries()
    rows = {("v4 LBM", "mug / apple"): ("mug_on_plate/apple_on_plate", "lbm"),
            ("two-task (small)", "mug / apple"): ("mug_on_plate/apple_on_plate", "two_task"),
            ("two-task (wide)", "mug / apple"): ("mug_on_plate/apple_on_plate", "two_task_wide"),
            ("v4 LBM", "red block / tower"): ("red_block_on_shelf/build_tower", "lbm")}
    doc = _doc()
    for (policy, pair), key in rows.items():
        v = got[key]
        row = (f"| {policy} | {pair} | {v['d_I']:.2f} | {v['d_N']:.2f} | {v['err']:.2f} | {v['R']:.2f} | "
               f"{int(v['nearer'])} of 20 |")
        assert row in doc, f"miniature.md's instruction-check table lacks {row!r}"
    # the readings follow from the stated cut-offs (at most 0.2 barely, at least 0.5 used, else partly)
    assert 0.2 < got[rows[("v4 LBM", "mug / apple")]]["R"] < 0.5 and "v4 LBM reads **\"partly used\"**" in doc
    assert got[rows[("v4 LBM", "red block / tower")]]["R"] <= 0.2 and "\"barely used\" on the shelf pair" in doc
    # the post-hoc single-task references quoted in the text
    single = got[("mug_on_plate/apple_on_plate", "single_mug_on_plate")], got[("mug_on_plate/apple_on_plate", "single_wide")]
    assert (f"give d_N {single[0]['d_N']:.1f} and {single[1]['d_N']:.1f} and err {single[0]['err']:.1f} and "
            f"{single[1]['err']:.1f} cm") in doc


V5_TABLES = {"mug_on_coaster": "v5/mug_on_coaster_rollouts.parquet",
             "carrot_in_blue_bin": "v5/carrot_in_blue_bin_rollouts.parquet"}


def _v5_section() -> str:
    return _section("### v5 (the instruction's own path)", "### v6 (")


def _v6_section() -> str:
    return _section("### v6 (finetunes at a tenth", "### Design change, stated before its results: the pretraining length (v7)")


def _v7_section() -> str:
    return _section("### v7 (three times the pretraining)", "### History")


def _pass_mark_rows(summary: str) -> dict[str, tuple[str, ...]]:
    text = (DOCS / "miniature" / summary).read_text()
    rows = {}
    for task in V4_TABLES:  # the pass-mark table's A, B and passes columns
        m = re.search(rf"^\| {task} \| nominal \|(?:[^|\n]*\|){{5}} (yes|no) \| (yes|no) \| (yes|no) \|$", text, re.M)
        assert m is not None, (summary, task)
        rows[task] = m.groups()
    return rows


def _assert_single_task_wins_as_quoted(version: str, section: str) -> None:
    """v5-v7's Lai pattern, nominal: mug undecided at 10 and 25 %, single-task better at 50 and
    100 %; carrot single-task better at every fraction; finetuned better nowhere; the stopping
    pairs are the ones `section` quotes."""
    mug, carrot = (_lai(f"{version}/compare_by_fraction.txt", t) for t in V5_TABLES)
    assert [mug[f][0] for f in (0.1, 0.25)] == ["", ""]
    assert f"single-task better at 50 % (pair {mug[0.5][1]}) and 100 % (pair {mug[1.0][1]})" in section
    assert all(carrot[f][0] == f"single_task_{round(f * 100)}" for f in carrot)
    stops = ", ".join(str(carrot[f][1]) for f in (0.1, 0.25, 0.5, 1.0))
    assert f"single-task better at every fraction (pairs {stops} at" in section
    assert all(not w.startswith("finetuned") for d in (mug, carrot) for w, _ in d.values())


def test_v5_success_counts_lai_stops_and_pass_mark_are_the_outputs() -> None:
    section = _v5_section()
    _assert_successes_quoted_on_the_trials_of("v5", "v4", section)
    _assert_single_task_wins_as_quoted("v5", section)
    rows = _pass_mark_rows("v5/summary.md")
    assert rows == {"mug_on_coaster": ("no", "no", "no"), "carrot_in_blue_bin": ("no", "yes", "no")}
    assert "**Pass mark: not met** on either target (A fails on both; B fails for mug and holds for carrot" in section


def test_v5_lbm_check_and_instruction_check_are_the_outputs() -> None:
    section = _v5_section()
    n = {v: pd.read_parquet(DOCS / "miniature" / v / "lbm_pretraining_tasks.parquet") for v in ("v4", "v5")}
    per = {v: t.groupby("task")["success"].sum() for v, t in n.items()}
    assert f"{int(per['v5'].sum())} of 180 (v4: {int(per['v4'].sum())})" in section
    assert (f"`mug_on_plate` {int(per['v5']['mug_on_plate'])} of 20 again, `apple_on_plate` "
            f"{int(per['v5']['apple_on_plate'])} (v4: {int(per['v4']['apple_on_plate'])}), `tray_on_pad` "
            f"{int(per['v5']['tray_on_pad'])} "
            f"(v4: {int(per['v4']['tray_on_pad'])})") in section
    text = (DOCS / "miniature" / "v5" / "instruction_check.txt").read_text()
    r = [float(x) for x in re.findall(r"^lbm\.safetensors: .*R = d_I / d_E = ([\d.]+);", text, re.M)]
    assert len(r) == 2 and 0.2 < r[0] < 0.5 and r[1] <= 0.2  # partly used, barely used: the stated cut-offs
    assert f"R = {r[0]:.2f} on `mug_on_plate` against `apple_on_plate` (\"partly used\"; v4 0.27) and {r[1]:.2f}" in section


def _assert_single_task_rows_equal(version: str, reference: str) -> None:
    """`version` reused `reference`'s single-task checkpoints: evaluation is deterministic, so the
    campaign's 800 single-task rows per target are the same rows."""
    key = ["policy", "condition", "trial"]
    for task in V5_TABLES:
        a, b = (pd.read_parquet(DOCS / "miniature" / v / f"{task}_rollouts.parquet").sort_values(key)
                for v in (reference, version))
        a, b = (d[d["policy"].str.startswith("single_task")] for d in (a, b))
        assert len(a) == len(b) == 800
        for col in ("seed", "success", "task_completion"):
            assert (a[col].to_numpy() == b[col].to_numpy()).all(), (version, task, col)


def test_v6_reuses_v5s_single_task_rows_and_its_numbers_are_the_outputs() -> None:
    section = _v6_section()
    _assert_single_task_rows_equal("v6", "v5")
    for task in V5_TABLES:
        s5, s6 = _successes(f"v5/{task}_rollouts.parquet"), _successes(f"v6/{task}_rollouts.parquet")
        assert all(s6[f"finetuned_{p}"] <= s5[f"finetuned_{p}"] for p in FRACTIONS)  # "no better at any fraction"
    _assert_successes_quoted_on_the_trials_of("v6", "v5", section)
    assert "The single-task rows equal v5's** in seed, success and task completion" in section
    _assert_single_task_wins_as_quoted("v6", section)
    assert _pass_mark_rows("v6/summary.md") == {t: ("no", "no", "no") for t in V5_TABLES}
    dist = dict(re.findall(r"^(\S+): L2 (?:norm|distance from the init) ([\d.]+);",
                           (DOCS / "miniature" / "v6" / "weight_distance.txt").read_text(), re.M))
    assert (f"lie {dist['OUT_V6/mug_on_coaster/finetuned_100.safetensors']} and "
            f"{dist['OUT_V6/carrot_in_blue_bin/finetuned_100.safetensors']} from the LBM's") in section
    assert (f"against v5's {dist['OUT_V5/mug_on_coaster/finetuned_100.safetensors']} and "
            f"{dist['OUT_V5/carrot_in_blue_bin/finetuned_100.safetensors']}") in section


def test_weight_distance_is_the_l2_norm_of_the_difference() -> None:
    import importlib.util

    import torch

    spec = importlib.util.spec_from_file_location("wd", DOCS.parent / "scripts" / "miniature_weight_distance.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    a = {"w": torch.tensor([[1.0, 2.0]]), "b": torch.tensor([0.0])}
    b = {"w": torch.tensor([[4.0, 2.0]]), "b": torch.tensor([4.0])}
    assert mod.l2_distance(a, b) == pytest.approx(5.0)
    with pytest.raises(ValueError, match="architecture"):
        mod.l2_distance(a, {"w": a["w"]})


def test_v6_control_is_its_tables_and_reads_by_its_cut_offs() -> None:
    doc = _doc()
    n = {}
    for task in V5_TABLES:
        ctl = pd.read_parquet(DOCS / "miniature" / "v6" / f"control_single_task_lr1e-4_{task}.parquet").sort_values("trial")
        camp = pd.read_parquet(DOCS / "miniature" / "v5" / f"{task}_rollouts.parquet")
        camp = camp[(camp["policy"] == "single_task_100") & (camp["condition"] == "nominal")].sort_values("trial")
        assert len(ctl) == 100 and (ctl["seed"].to_numpy() == camp["seed"].to_numpy()).all()  # the campaign's trials
        n[task] = int(ctl["success"].sum())
    assert n["carrot_in_blue_bin"] <= 8 and n["mug_on_coaster"] <= 3  # the stated "1e-4 underfits" cut-offs
    assert (f"succeeded in {n['mug_on_coaster']} of 100 on `mug_on_coaster` and {n['carrot_in_blue_bin']} of 100 "
            "on `carrot_in_blue_bin`") in doc
    assert "By the cut-offs: **\"1e-4 underfits\"** on both targets" in doc
    v6 = _successes("v6/carrot_in_blue_bin_rollouts.parquet")["finetuned_100"]
    assert f"carrot {v6} against {n['carrot_in_blue_bin']})" in doc
    top = _section("**Where it stands", "## Design")
    assert f"underfit too ({n['mug_on_coaster']} and {n['carrot_in_blue_bin']} of 100)" in top


GLANCE_VERSIONS = ("v1", "v2", "v3", "v4", "v5", "v6", "v7")


def _glance_cells(version: str) -> tuple[str, ...]:
    """The at-a-glance row's numeric cells of a design, from its committed tables."""
    folder = DOCS / "miniature" / ("" if version == "v1" else version)
    lbm = folder / "lbm_pretraining_tasks.parquet"
    cells = [str(int(pd.read_parquet(lbm)["success"].sum())) if lbm.exists() else "not run"]
    for task in V4_TABLES:
        table = folder / f"{task}_rollouts.parquet"
        for kind in ("finetuned", "single_task"):
            if not table.exists():
                cells.append("not run")
                continue
            cells.append(_counts(_successes(str(table.relative_to(DOCS / "miniature"))), kind))
    return tuple(cells)


def test_designs_at_a_glance_are_the_tables() -> None:
    top = _section("**The designs at a glance**", "## Design")
    rows = {m.group(1): tuple(c.strip() for c in m.group(2).split("|")[:-1])
            for m in re.finditer(r"\| (v\d) \| [^|]+ \|((?: [^|]+ \|){5})", top)}
    assert set(rows) == set(GLANCE_VERSIONS), sorted(rows)
    for v in GLANCE_VERSIONS:
        assert rows[v] == _glance_cells(v), v


def test_v7_steps_control_is_its_table_and_reads_by_its_cut_offs() -> None:
    doc = _doc()
    ctl = pd.read_parquet(DOCS / "miniature" / "v7" / "control_single_task_steps_mug_on_plate.parquet")
    check = pd.read_parquet(DOCS / "miniature" / "v5" / "lbm_pretraining_tasks.parquet")
    check = check[check["task"] == "mug_on_plate"].sort_values("trial")
    for policy, g in ctl.groupby("policy"):  # the LBM check's 20 trials
        assert (g.sort_values("trial")["seed"].to_numpy() == check["seed"].to_numpy()).all(), policy
    n = {p: int(g["success"].sum()) for p, g in ctl.groupby("policy")}
    assert set(n) == {"single_task_3000", "single_task_9000"} and len(ctl) == 40
    assert n["single_task_9000"] - n["single_task_3000"] >= 5  # the stated "steps help a single task too"
    assert (f"at 3000 steps succeeded in {n['single_task_3000']} of 20, at 9000 steps in "
            f"{n['single_task_9000']} of 20") in doc
    assert "By the cut-offs: **\"steps help a single task too\"**" in doc


def test_v7_reuses_v5s_single_task_rows_and_its_numbers_are_the_outputs() -> None:
    section = _v7_section()
    _assert_single_task_rows_equal("v7", "v5")
    _assert_successes_quoted_on_the_trials_of("v7", "v5", section)
    assert "**The single-task rows equal v5's** in seed, success and task completion" in section
    _assert_single_task_wins_as_quoted("v7", section)
    assert _pass_mark_rows("v7/summary.md") == {t: ("no", "no", "no") for t in V5_TABLES}
    shift = _lai("v7/compare_by_fraction.txt", "carrot_in_blue_bin", "physical_shift")
    assert {f: w for f, (w, _) in shift.items() if w} == {1.0: "single_task_100"}
    assert f"only at carrot 100 % (pair {shift[1.0][1]})" in section


def test_v7_lbm_checks_read_by_the_cut_offs_and_the_instruction_check_are_the_outputs() -> None:
    section = _v7_section()
    folder = DOCS / "miniature" / "v7"
    ref = pd.read_parquet(DOCS / "miniature" / "v5" / "lbm_pretraining_tasks.parquet").sort_values(["task", "trial"])
    totals = {}
    for name in ("lbm_pretraining_tasks", "lbm_step27000_pretraining_tasks", "lbm_step54000_pretraining_tasks"):
        t = pd.read_parquet(folder / f"{name}.parquet").sort_values(["task", "trial"])
        assert (t["seed"].to_numpy() == ref["seed"].to_numpy()).all(), name  # the same 180 trials as v5's
        totals[name] = int(t["success"].sum())
    final = totals["lbm_pretraining_tasks"]
    assert final <= 45  # the stated "length is not the limit"
    mug = int(pd.read_parquet(folder / "lbm_pretraining_tasks.parquet").query("task == 'mug_on_plate'")["success"].sum())
    assert f"**The LBM on its own tasks: {final} of 180** (v5: {int(ref['success'].sum())}, the same trials), " \
           f"`mug_on_plate` {mug} of 20" in section
    assert "By the cut-offs: **\"length is not the limit\"**" in section
    assert (f"The snapshots give {totals['lbm_step27000_pretraining_tasks']} (27000 steps) and "
            f"{totals['lbm_step54000_pretraining_tasks']} (54000) of 180") in section
    last = (folder / "lbm_own_tasks.txt").read_text().splitlines()[-1]
    assert last.endswith(f"| {totals['lbm_step27000_pretraining_tasks']}/180 | "
                         f"{totals['lbm_step54000_pretraining_tasks']}/180 | {final}/180")
    summ = _instruction_summary(folder / "instruction_check.txt")
    v5 = _instruction_summary(DOCS / "miniature" / "v5" / "instruction_check.txt")
    (m7, s7), (m5, s5) = summ, v5
    assert 0.2 < m7["R"] < 0.5 and 0.2 < s7["R"] < 0.5  # both "partly used" by the check's cut-offs
    assert f"R {m7['R']:.2f} on `mug_on_plate` against `apple_on_plate`" in section
    assert f"and {s7['R']:.2f} on the shelf pair (\"partly used\"; v5 {s5['R']:.2f} \"barely\")" in section
    assert f"(d_N {m7['d_N']:.2f} cm against v5's {m5['d_N']:.2f})" in section
    assert f"(median err {m7['err']:.2f} against {m5['err']:.2f} cm)" in section
    assert f"(on the shelf pair d_N {s7['d_N']:.2f} and err {s7['err']:.2f}, against {s5['d_N']:.2f} and {s5['err']:.2f})" in section


def _instruction_summary(path: Path) -> list[dict[str, float]]:
    """The LBM's summary lines of an instruction-check output, in file order (one per pair)."""
    out = []
    for m in re.finditer(r"^lbm\.safetensors: d_I ([\d.]+), d_N ([\d.]+), err ([\d.]+); R = d_I / d_E = ([\d.]+);",
                         path.read_text(), re.M):
        out.append({"d_I": float(m.group(1)), "d_N": float(m.group(2)), "err": float(m.group(3)), "R": float(m.group(4))})
    assert len(out) == 2, path
    return out


def test_v7_post_hoc_paired_counts_are_the_tables() -> None:
    from scipy.stats import binomtest

    def arm(table: str, policy: str) -> pd.Series:
        d = pd.read_parquet(DOCS / "miniature" / table)
        return d[(d["policy"] == policy) & (d["condition"] == "nominal")].sort_values("trial")["success"].to_numpy()

    ctl = "v7/control_single_task_steps_mug_on_plate.parquet"
    short, long_ = arm(ctl, "single_task_3000"), arm(ctl, "single_task_9000")
    only_long, only_short = int((long_ & ~short).sum()), int((short & ~long_).sum())
    assert (f"paired, {only_long} trials succeed only at 9000 steps and {only_short} only at 3000, "
            "not significant by itself") in _doc()
    assert binomtest(only_long, only_long + only_short).pvalue > 0.05
    v5, v7 = (arm(f"{v}/carrot_in_blue_bin_rollouts.parquet", "finetuned_100") for v in ("v5", "v7"))
    p = binomtest(int((v7 & ~v5).sum()), int((v7 != v5).sum())).pvalue
    assert f"exact paired (sign) test gives p = {p:.3f} at 100 %" in _v7_section()


def test_v7_losses_welch_funnel_and_shift_are_the_outputs() -> None:
    section = _v7_section()
    lines = (DOCS / "miniature" / "v7" / "lbm_training.txt").read_text()
    got = {m.group(1): (int(m.group(2)), int(m.group(3)), m.group(4))
           for m in re.finditer(r"^wrote (OUT_V\d)/lbm\.safetensors \((\d+) steps, (\d+) s, \d+ samples/s, final loss ([\d.]+)\)$",
                                lines, re.M)}
    (steps, secs, loss7), loss5 = got["OUT_V7"], got["OUT_V5"][2]
    assert steps == 81000 and f"({secs} s for 81000 steps, {secs / steps:.3f} s a step" in section
    assert f"final training loss {loss7}, v5's {loss5};" in section
    mug, carrot = (_welch_winner("v7/compare_by_fraction.txt", t) for t in V5_TABLES)
    assert [f for f, (w, _) in sorted(mug.items()) if w.startswith("single_task")] == [0.25, 0.5, 1.0]
    assert all(w.startswith("single_task") for w, _ in carrot.values()) and mug[0.1][0] == ""
    assert "single-task better at 25, 50 and 100 % of mug and every fraction of carrot" in section
    shift = {t: _successes(f"v7/{t}_rollouts.parquet", "physical_shift") for t in V5_TABLES}
    assert all(shift["mug_on_coaster"][f"finetuned_{p}"] == 0 for p in FRACTIONS)
    car = [shift["carrot_in_blue_bin"][f"finetuned_{p}"] for p in FRACTIONS]
    assert f"0 of 100 at every mug fraction, {min(car)} to {max(car)} on carrot" in section
    summary = (DOCS / "miniature" / "v7" / "summary.md").read_text()
    for task, policy in (("mug_on_coaster", "finetuned_100"), ("mug_on_coaster", "single_task_100"),
                         ("carrot_in_blue_bin", "finetuned_100")):
        block = summary[summary.index(f"{task}, nominal:"):]
        m = re.search(rf"^\| {policy} \| 100 \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|", block, re.M)
        assert m is not None and " / ".join(m.groups()) in section, (task, policy)


def test_v7_own_task_table_is_what_its_command_gives() -> None:
    import importlib.util

    text = (DOCS / "miniature" / "v7" / "lbm_own_tasks.txt").read_text()
    command = text.splitlines()[0].removeprefix("# ")
    specs = command.split()[3:]  # python SCRIPT OUT_STEM SPEC...
    spec = importlib.util.spec_from_file_location("own", DOCS.parent / "scripts" / "miniature_lbm_own_tasks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    tables = []
    for s in specs:
        name, steps, path = mod.parse_spec(s)
        tables.append((name, steps, pd.read_parquet(DOCS.parent / path), path))
    assert mod.table_text(mod.own_task_points(tables), command) == text
