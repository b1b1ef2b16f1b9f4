"""Reproduce the paper's published CLD letters from its Dryad rollouts (report: docs/dryad.md).

Method (the project's specification): success -> Lai (1988) sequential test, strict two-sided,
calibrated under the default pair-level null (null="independent", docs/lai.md), Bonferroni over the k(k-1)/2 pairs of a group (per-pair alpha = 0.05/m), n_max = the number of
pairs, pairs aligned by trial index; task completion -> Welch's t-test with Bonferroni; CLD with
"a" for the best mean.  Aggregates are recomputed from the per-task rows by
`lbmstats.compare.compare` (pooling by (task, trial), pairs ordered round-robin over tasks).

The counts asserted below are the numbers measured on the five files (lower bounds), next to the
targets of the specification; every mismatch is printed with its diagnosis.  Run this file as a
script (`python tests/test_reproduce_paper.py`) to print the full group table of docs/dryad.md.
"""

from __future__ import annotations

import csv
import math
import os
import sys
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lbmstats.compare import compare
from lbmstats.io.dryad import published_letters, read_dryad
from lbmstats.lai import LaiTest
from lbmstats.results import AGGREGATE_TASK

pytestmark = [pytest.mark.dryad]
# the tests that read the module's `table` (the whole reproduction) share one pytest-xdist worker,
# so it is computed once
ON_TABLE_WORKER = pytest.mark.xdist_group("reproduce_paper_table")

FILES = ("Fig2.csv", "Fig4_C.csv", "Fig4_DE.csv", "Fig4_F.csv", "Fig6.csv")
ALPHA = 0.05

# Measured with the specified method (see docs/dryad.md); asserted as lower bounds.
MEASURED = {
    "success_groups": 44, "success_exact": 42,
    "tc_groups": 15, "tc_exact": 15,
    "aggregate_panels": 7, "aggregate_exact": 7,
    # Fig. 2 success aggregates (5) with other orders of the pooled pairs
    "aggregate_blocks_exact": 4, "aggregate_published_arrays_exact": 5,
}
TARGET = {"success": 0.95, "tc": 1.0, "aggregate_misses": 1}

# Sensitivity of the per-task success count (Fig2 + Fig4_C, 44 groups) to the Lai settings:
# name -> (reproduce() options, exact groups measured, which way every mismatch goes).
# "liberal": ours separates a pair the paper does not; "conservative": the reverse.
SENSITIVITY = {
    "per-direction": ({"mode": "per-direction"}, 39, "liberal"),
    "no Bonferroni": ({"per_pair_alpha": ALPHA}, 37, "liberal"),
    "discordant null (the old default)": ({"null": "discordant"}, 38, "conservative"),
    "discordant null, no Bonferroni": ({"null": "discordant", "per_pair_alpha": ALPHA}, 43, "liberal"),
}
# Post hoc: every pair the paper separates is decided by strict Lai (default null) at a per-pair
# level <= 0.01925, every pair it does not separate needs >= 0.02223 (docs/dryad.md); 0.02 per
# pair (global 0.06 for three policies) lies in between and reproduces every group.
FITTED_PER_PAIR_ALPHA = 0.02


def dryad_dir() -> Path | None:
    env = os.environ.get("LBMSTATS_DRYAD_DIR")
    d = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "lbm-dryad"
    return d if all((d / f).is_file() for f in FILES) else None


# ------------------------------------------------------------------ the reproduction

def _outer(df: pd.DataFrame) -> list[str]:
    return ["domain", "condition"] + (["data_fraction"] if "data_fraction" in df.columns else [])


def _shares(letters: dict[str, str], a: str, b: str) -> bool:
    return bool(set(letters[a]) & set(letters[b]))


def _fmt(letters: dict[str, str], order: list[str]) -> str:
    return " / ".join(letters.get(p, "-") for p in order)


def _lai_diagnosis(df: pd.DataFrame, group: dict, a: str, b: str, m: int) -> str:
    """Why a per-task success pair is (not) separated: discordant wins and distance to the boundary."""
    sel = np.ones(len(df), dtype=bool)
    for k, v in group.items():
        sel &= (df[k] == v).to_numpy()
    sub = df[sel]
    xa = sub[sub.policy == a].set_index("trial")["success"]
    xb = sub[sub.policy == b].set_index("trial")["success"]
    common = xa.index.intersection(xb.index).sort_values()
    xa, xb = xa.loc[common].to_numpy(), xb.loc[common].to_numpy()
    n = len(common)
    disc = xa != xb
    wins = np.cumsum(xa & ~xb)[disc]
    d = np.arange(1, disc.sum() + 1)
    bonf = LaiTest(n_max=n, alpha=ALPHA / m)
    k = np.asarray(bonf.boundary)[d - 1]
    lead = np.maximum(wins, d - wins)
    short = int(np.min(np.where(k > 0, k - lead, 10**9))) if d.size else None

    def decided(**kw) -> str:
        r = LaiTest(n_max=n, **kw).run(xa, xb)
        return r.decision + (f" (pair {r.stopped_at})" if r.decision != "undecided" else "")

    wa = int((xa & ~xb).sum())
    return (f"{a} vs {b}: {wa}:{int(disc.sum()) - wa} discordant of {n} pairs; at alpha/{m} the lead "
            f"stays {short} win(s) short of the boundary; per-direction at alpha/{m}: "
            f"{decided(alpha=ALPHA / m, mode='per-direction')}; at alpha=0.05 per pair: "
            f"{decided(alpha=ALPHA)}; null='discordant' at alpha/{m}: "
            f"{decided(alpha=ALPHA / m, null='discordant')}")


def reproduce(directory: Path, files=FILES, per_pair_alpha: float | None = None,
              diagnose: bool = True, **options) -> pd.DataFrame:
    """One row per published group: published vs our letters.

    per_pair_alpha=None is the specified method (global 0.05, Bonferroni within each group); a
    number runs every pair at that level instead (each group's global alpha = m * per_pair_alpha).
    options go to `compare` (test, mode, null) for the sensitivity runs; the diagnosis of a
    mismatch always describes the specified test (strict Lai, default null, alpha/m).
    """
    rows = []
    for name in files:
        path = directory / name
        df, ref = read_dryad(path), published_letters(path)
        outer = _outer(df)
        metric = str(ref["metric"].iloc[0])
        if per_pair_alpha is None:
            results = compare(df, metric=metric, alpha=ALPHA, by=outer, **options).results
        else:  # group by group, so that each group's Bonferroni divisor m is undone exactly
            results = []
            for _, sub in df.groupby(outer, sort=False):
                k = int(sub.groupby("task")["policy"].nunique().max())
                m = max(k * (k - 1) // 2, 1)
                results += compare(sub.reset_index(drop=True), metric=metric, alpha=per_pair_alpha * m,
                                   by=outer, **options).results
        for g in results:
            sel = np.ones(len(ref), dtype=bool)
            for k in outer:
                sel &= (ref[k] == g.group[k]).to_numpy()
            if g.group["task"] == AGGREGATE_TASK:
                sel &= (ref["is_aggregate"] & ~ref["pooled_only"]).to_numpy()
            else:
                sel &= (ref["task"] == g.group["task"]).to_numpy()
            pub_rows = ref[sel]
            if pub_rows.empty:  # e.g. success letters of a task-completion figure: none published
                continue
            order = pub_rows["method"].tolist()
            pub = dict(zip(pub_rows["method"], pub_rows["letters"]))
            ours = g.letters
            k = len(order)
            m = k * (k - 1) // 2
            relation = set(pub) == set(ours) and all(
                _shares(pub, a, b) == _shares(ours, a, b) for a, b in combinations(order, 2))
            notes = []
            if pub != ours and set(pub) == set(ours):
                for a, b in combinations(order, 2):
                    if _shares(pub, a, b) == _shares(ours, a, b):
                        continue
                    side = "published separates, ours does not" if _shares(ours, a, b) else \
                        "ours separates, published does not"
                    why = ""
                    if diagnose and metric == "success" and g.group["task"] != AGGREGATE_TASK:
                        why = "; " + _lai_diagnosis(df, g.group, a, b, m)
                    notes.append(f"{side}: {a} vs {b}{why}")
            rows.append({
                "file": name, "panel": pub_rows["panel"].iloc[0], "task": pub_rows["task"].iloc[0],
                "data_fraction": (float(g.group["data_fraction"]) if "data_fraction" in g.group
                                  else math.nan),
                "metric": metric, "aggregate": g.group["task"] == AGGREGATE_TASK,
                "pooled_only": bool(pub_rows["pooled_only"].iloc[0]), "k": k,
                "policies": " / ".join(order), "published": _fmt(pub, order), "ours": _fmt(ours, order),
                "exact": pub == ours, "same_relation": relation, "notes": " | ".join(notes),
            })
    return pd.DataFrame(rows)


# ------------------------------------------------------------------ tests

@pytest.fixture(scope="module")
def directory() -> Path:
    d = dryad_dir()
    if d is None:
        pytest.skip("../shared/lbm-dryad not present: need " + ", ".join(FILES)
                    + " (or set LBMSTATS_DRYAD_DIR)")
    return d


@pytest.fixture(scope="module")
def lai_cache(request):
    """Calibrations go to a cache of their own under pytest's cache folder, so the tests do not
    pollute the user's.  It persists between runs: the six Fig. 2 aggregate pairs (n_max about
    3200) take about 10 s to calibrate cold on the shared box, about 1 s warm.  The result cannot
    depend on it: a cached boundary is used only if its key matches and its type-I error,
    recomputed on load, satisfies the constraint (docs/lai.md, Caching)."""
    mp = pytest.MonkeyPatch()
    cache = getattr(request.config, "cache", None)  # None under -p no:cacheprovider
    folder = (cache.mkdir("lbmstats-lai-cache") if cache is not None
              else request.getfixturevalue("tmp_path_factory").mktemp("lbmstats-lai-cache"))
    mp.setenv("LBMSTATS_CACHE_DIR", str(folder))
    yield
    mp.undo()


@pytest.fixture(scope="module")
def table(directory: Path, lai_cache) -> pd.DataFrame:
    return reproduce(directory)


def _report(rows: pd.DataFrame, title: str) -> None:
    bad = rows[~rows["exact"]]
    print(f"\n{title}: {int(rows['exact'].sum())}/{len(rows)} exact, {len(bad)} mismatches")
    for r in bad.itertuples():
        print(f"  {r.panel} / {r.task}: published {r.published}, ours {r.ours} ({r.policies})")
        for note in filter(None, r.notes.split(" | ")):
            print(f"    {note}")


@ON_TABLE_WORKER
def test_every_published_group_is_matched(table: pd.DataFrame):
    per_task = table[~table["aggregate"]]
    assert (per_task["metric"] == "success").sum() == MEASURED["success_groups"]
    assert (per_task["metric"] == "task_completion").sum() == MEASURED["tc_groups"]
    assert table["aggregate"].sum() == MEASURED["aggregate_panels"]
    # pooled-only data-scaling groups count as per-task groups (their pooled array is the data)
    assert per_task["pooled_only"].sum() == 8


@ON_TABLE_WORKER
def test_success_letters_per_task(table: pd.DataFrame):
    rows = table[~table["aggregate"] & (table["metric"] == "success")]
    _report(rows, "success, per task (Lai strict, default null, Bonferroni)")
    assert rows["exact"].sum() >= MEASURED["success_exact"]
    # Letter naming never explains a mismatch: exact letters <=> same sharing relation here.
    assert (rows["exact"] == rows["same_relation"]).all()
    # Every mismatch is one-sided and borderline: the paper separated a pair that strict Lai at
    # alpha/m leaves undecided one discordant win short of the boundary, and the more liberal
    # per-direction calibration at the same alpha/m decides it; the more conservative discordant
    # null does not.
    for r in rows[~rows["exact"]].itertuples():
        notes = r.notes.split(" | ")
        assert notes and all(n.startswith("published separates, ours does not") for n in notes), r
        assert all("the lead stays 1 win(s) short" in n for n in notes), r
        assert all("per-direction at alpha/3: undecided" not in n for n in notes), r
        assert all("null='discordant' at alpha/3: undecided" in n for n in notes), r


@ON_TABLE_WORKER
def test_success_letters_meet_the_95_percent_target(table: pd.DataFrame):
    rows = table[~table["aggregate"] & (table["metric"] == "success")]
    assert rows["exact"].sum() >= MEASURED["success_exact"]
    assert rows["exact"].mean() >= TARGET["success"]


@ON_TABLE_WORKER
def test_task_completion_letters_per_task(table: pd.DataFrame):
    rows = table[~table["aggregate"] & (table["metric"] == "task_completion")]
    _report(rows, "task completion, per task (Welch, Bonferroni)")
    assert rows["exact"].sum() >= MEASURED["tc_exact"]
    assert rows["exact"].mean() >= TARGET["tc"]


@ON_TABLE_WORKER
def test_aggregates_recomputed_from_tasks(table: pd.DataFrame):
    rows = table[table["aggregate"]]
    _report(rows, "aggregates recomputed from per-task rows (round-robin pairs)")
    assert rows["exact"].sum() >= MEASURED["aggregate_exact"]
    assert (~rows["exact"]).sum() <= TARGET["aggregate_misses"]


def _success_rows(directory: Path, **options) -> pd.DataFrame:
    return reproduce(directory, files=("Fig2.csv", "Fig4_C.csv"), diagnose=False, **options)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SENSITIVITY))
def test_sensitivity_of_the_success_letters(directory: Path, lai_cache, name: str):
    """Other Lai settings on the same data: the measured count of each, and its mismatches all go
    one way (liberal settings over-separate, conservative ones under-separate).  The Fig. 2
    aggregates match under every setting."""
    options, measured, way = SENSITIVITY[name]
    rows = _success_rows(directory, **options)
    per_task = rows[~rows["aggregate"]]
    _report(per_task, f"success, per task, {name}")
    assert len(per_task) == MEASURED["success_groups"]
    assert per_task["exact"].sum() == measured
    side = "ours separates, published does not" if way == "liberal" else \
        "published separates, ours does not"
    for r in per_task[~per_task["exact"]].itertuples():
        assert all(n.startswith(side) for n in r.notes.split(" | ")), r
    assert rows[rows["aggregate"]]["exact"].all()


@pytest.mark.slow
def test_one_per_pair_level_reproduces_every_success_group(directory: Path, lai_cache):
    """Post hoc: strict Lai (default null) at 0.02 per pair, between the largest level any
    published separation needs and the smallest any published non-separation allows."""
    rows = _success_rows(directory, per_pair_alpha=FITTED_PER_PAIR_ALPHA)
    _report(rows, f"success, Lai strict at {FITTED_PER_PAIR_ALPHA} per pair")
    assert len(rows[~rows["aggregate"]]) == MEASURED["success_groups"]
    assert rows["exact"].all()


def _published_aggregate_arrays(path: Path) -> pd.DataFrame:
    """The published Fig. 2 aggregate rows as a rollout table, trial = index in the array."""
    frames = []
    for r in csv.DictReader(path.open(newline="", encoding="utf-8-sig")):
        if not r["Task"].startswith("Aggregate"):
            continue
        ok = [x.strip() == "True" for x in r["Success/Failure"].strip().rstrip("'").strip("[]").split(",")]
        frames.append(pd.DataFrame({"panel": r["Panel"], "policy": r["Method"], "success": ok,
                                    "trial": np.arange(len(ok))}))
    pub = pd.concat(frames, ignore_index=True)
    info = read_dryad(path).groupby("panel")[["domain", "condition"]].first()
    pub = pub.join(info, on="panel")
    pub["task"] = "published aggregate"
    pub["status"] = "ok"
    return pub


@ON_TABLE_WORKER
def test_aggregate_letters_depend_on_the_pair_order(directory: Path, table: pd.DataFrame, lai_cache):
    """Pooling the tasks block by block (all of task 1, then task 2, ...) instead of round-robin
    changes what the sequential test sees first, and one Fig. 2 aggregate then no longer matches.
    The published aggregate arrays (an undocumented order), paired by index, match all five
    (3 of 5 under the old discordant null)."""
    df = read_dryad(directory / "Fig2.csv")
    ref = published_letters(directory / "Fig2.csv")
    blocks = df.copy()
    blocks["trial"] = blocks.groupby(["panel", "policy"]).cumcount()  # tasks in file order
    blocks["task"] = "pooled in blocks"
    results = compare(blocks, metric="success", alpha=ALPHA, aggregate=False).results
    agg = ref[ref["is_aggregate"]]
    exact = 0
    for g in results:
        r = agg[(agg["domain"] == g.group["domain"]) & (agg["condition"] == g.group["condition"])]
        exact += dict(zip(r["method"], r["letters"])) == g.letters
    published = 0
    arrays = compare(_published_aggregate_arrays(directory / "Fig2.csv"), metric="success", alpha=ALPHA,
                     aggregate=False).results
    for g in arrays:
        r = agg[(agg["domain"] == g.group["domain"]) & (agg["condition"] == g.group["condition"])]
        published += dict(zip(r["method"], r["letters"])) == g.letters
    round_robin = table[table["aggregate"] & (table["file"] == "Fig2.csv")]["exact"].sum()
    print(f"\nFig. 2 aggregates: round-robin {round_robin}/5 exact, task blocks {exact}/5 exact, "
          f"published arrays {published}/5 exact")
    assert len(results) == len(arrays) == 5
    assert round_robin == 5 and exact == MEASURED["aggregate_blocks_exact"]
    assert published == MEASURED["aggregate_published_arrays_exact"]


# ------------------------------------------------------------------ the docs table

def markdown(rows: pd.DataFrame) -> str:
    """The group table of docs/dryad.md."""
    out = ["| file | panel | task | fraction | metric | policies | published | ours | match |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows.itertuples():
        frac = "" if math.isnan(r.data_fraction) else f"{r.data_fraction:g}"
        task = r.task + (" (recomputed)" if r.aggregate else "")
        metric = "SR" if r.metric == "success" else "TC"
        out.append(f"| {r.file} | {r.panel} | {task} | {frac} | {metric} | {r.policies} | {r.published} | "
                   f"{r.ours} | {'yes' if r.exact else '**no**'} |")
    return "\n".join(out)


if __name__ == "__main__":
    d = dryad_dir()
    if d is None:
        sys.exit("../shared/lbm-dryad not present (set LBMSTATS_DRYAD_DIR)")
    rows = reproduce(d)
    print(markdown(rows))
    for r in rows[~rows["exact"]].itertuples():
        print(f"\n{r.panel} / {r.task}: {r.notes}")
