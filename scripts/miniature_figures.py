"""Figures and the data-efficiency summary of the miniature experiment (scripts/lbm_miniature.sh).

Usage: python scripts/miniature_figures.py OUT_DIR

Reads OUT_DIR/rollouts.parquet (policies named finetuned_<pct> / single_task_<pct>, with the
data_fraction column) and writes, under OUT_DIR/figures/:
  success_vs_fraction.{png,svg}    posterior mean success with 95 % equal-tailed credible intervals
                                   (uniform Beta(1, 1) prior), per target and condition
  completion_vs_fraction.{png,svg} posterior mean task completion, 95 % credible intervals
                                   (Dirichlet, lbmstats' default prior)
  summary.json / summary.md        the numbers behind both, the data-efficiency ratio, the
                                   milestone funnel (where rollouts stop) and, when step 6's
                                   OUT_DIR/compare_by_fraction.json and compare_all.json exist,
                                   the issue's pass mark read off them (see pass_mark), and,
                                   when OUT_DIR/lbm_pretraining_tasks.parquet exists, the LBM's
                                   success on each of its pretraining tasks
Data-efficiency: for each target and condition, the smallest fraction f at which the finetuned
policy's posterior mean success reaches single-task's at 100 % (None if none does, and undefined
when single-task at 100 % had no success at all); the ratio is
100 % / f (how many times less target data the finetuned policy needed). It is a point-estimate
summary; which differences are significant is what `lbmstats compare` says.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import altair as alt
import pandas as pd

from lbmstats.atomic import atomic_write_bytes
from lbmstats.posteriors import BetaPosterior, DirichletMeanPosterior
from lbmstats.schema import read_rollouts

SEED = 0  # posterior draws of the task-completion intervals


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    rows = []
    ok = df[df["status"] == "ok"]
    for (task, cond, policy), g in ok.groupby(["task", "condition", "policy"], sort=True):
        kind, _, pct = str(policy).rpartition("_")
        beta = BetaPosterior(int(g["success"].sum()), len(g))
        lo, hi = beta.interval(0.95)
        n_m = int(g["n_milestones"].iloc[0])
        tc = DirichletMeanPosterior(g["task_completion"].to_numpy(), support=[k / n_m for k in range(n_m + 1)],
                                    seed=SEED)
        tlo, thi = tc.interval(0.95)
        rows.append({"task": task, "condition": cond, "policy": policy, "kind": kind,
                     "data_fraction": float(g["data_fraction"].iloc[0]), "percent": int(pct), "n": len(g),
                     "successes": int(g["success"].sum()), "success_mean": beta.mean, "success_low": lo,
                     "success_high": hi, "tc_mean": tc.mean, "tc_low": tlo, "tc_high": thi})
    return pd.DataFrame(rows)


def pretraining_check(df: pd.DataFrame) -> list[dict[str, object]]:
    """What pretraining gave: per policy, condition and pretraining task, the LBM's successes over its
    ok rollouts, with the uniform-prior Beta posterior mean and 95 % equal-tailed credible interval.
    Reported, not judged."""
    rows: list[dict[str, object]] = []
    ok = df[df["status"] == "ok"]
    for (policy, cond, task), g in ok.groupby(["policy", "condition", "task"], sort=True):
        beta = BetaPosterior(int(g["success"].sum()), len(g))
        lo, hi = beta.interval(0.95)
        rows.append({"policy": str(policy), "condition": str(cond), "task": str(task), "n": len(g),
                     "successes": int(g["success"].sum()), "success_mean": beta.mean,
                     "success_low": lo, "success_high": hi})
    return rows


def funnel(df: pd.DataFrame) -> list[dict[str, object]]:
    """Where the policies fail: per task, condition and policy, the fraction of ok rollouts that
    reached each milestone (in the task's order), and their success rate. Empty without a
    ``milestones`` column. A descriptive count, no test."""
    if "milestones" not in df.columns:
        return []
    ok = df[(df["status"] == "ok") & df["milestones"].notna()]
    out = []
    for (task, cond, policy), g in ok.groupby(["task", "condition", "policy"], sort=True):
        reached = [list(m) for m in g["milestones"]]
        width = max((len(m) for m in reached), default=0)
        names = (str(g["milestone_names"].iloc[0]).split(",") if "milestone_names" in g.columns
                 and isinstance(g["milestone_names"].iloc[0], str) else [f"m{i + 1}" for i in range(width)])
        rates = {name: sum(bool(m[i]) for m in reached if i < len(m)) / len(g) for i, name in enumerate(names)}
        out.append({"task": task, "condition": cond, "policy": policy, "n": len(g), "reached": rates,
                    "success": float(g["success"].mean())})
    return out


def efficiency(s: pd.DataFrame) -> list[dict[str, object]]:
    out = []
    for (task, cond), g in s.groupby(["task", "condition"], sort=True):
        full = g[(g["kind"] == "single_task") & (g["percent"] == 100)]
        ft = g[g["kind"] == "finetuned"].sort_values("percent")
        if full.empty or ft.empty:
            continue
        bar = float(full["success_mean"].iloc[0])
        # undefined when single-task at 100 % never succeeded: every policy "matches" a floor
        defined = int(full["successes"].iloc[0]) > 0
        reached = ft[ft["success_mean"] >= bar] if defined else ft.iloc[:0]
        pct = int(reached["percent"].iloc[0]) if len(reached) else None
        out.append({"task": task, "condition": cond, "single_task_100_success": bar,
                    "smallest_finetuned_percent_matching": pct,
                    "data_efficiency_ratio": (100 / pct) if pct else None,
                    "note": None if defined else "undefined: single-task at 100 % had no success"})
    return out


def _decision(results: list[dict], metric: str, task: str, cond: str, better: str, worse: str) -> str | None:
    """`lbmstats compare` JSON's decision for `better` against `worse` in one group, oriented:
    "better" (better significantly better), "worse", "undecided"; None when the pair is absent."""
    for r in results:
        g = r["group"]
        if r["metric"] != metric or g.get("task") != task or g.get("condition") != cond:
            continue
        for p in r["pairs"]:
            if {p["a"], p["b"]} != {better, worse}:
                continue
            if p["decision"] == "undecided":
                return "undecided"
            winner = p["a"] if p["decision"] == "a>b" else p["b"]
            return "better" if winner == better else "worse"
    return None


SMALLEST = (10, 25)      # "the smallest data fractions" (issue 13), both must show finetuned better
AT_MOST_HALF = (10, 25, 50)


def pass_mark(by_fraction: dict, across: dict, tasks: list[str], conditions: list[str]) -> list[dict[str, object]]:
    """Issue 13's pass mark per target and condition, read off two `lbmstats compare` JSON outputs.

    A: finetuned is significantly better than single-task in success (Lai's paired test, Bonferroni;
    the letters of `compare --by domain,condition,data_fraction`) at each of the SMALLEST fractions.
    B: finetuned at 50 % is not significantly worse than single-task at 100 % in success (the
    8-policy family of `compare --by domain,condition`, Bonferroni over its 28 pairs); the smallest
    fraction <= 50 % for which that holds is reported too. "Not significantly worse" is not
    equivalence: a test with little power passes B easily, so the per-policy intervals are beside it.
    Task completion (Welch) is listed for the same pairs, not judged. A target passes when A and B hold.
    """
    rows = []
    for task in tasks:
        for cond in conditions:
            row: dict[str, object] = {"task": task, "condition": cond}
            for metric in ("success", "task_completion"):
                for pct in SMALLEST:
                    row[f"{metric}_ft_vs_st_{pct}"] = _decision(
                        by_fraction["results"], metric, task, cond, f"finetuned_{pct}", f"single_task_{pct}")
                for pct in AT_MOST_HALF:
                    row[f"{metric}_ft{pct}_vs_st100"] = _decision(
                        across["results"], metric, task, cond, f"finetuned_{pct}", "single_task_100")
            a = all(row[f"success_ft_vs_st_{pct}"] == "better" for pct in SMALLEST)
            b = row["success_ft50_vs_st100"] in ("better", "undecided")
            ok = [pct for pct in AT_MOST_HALF if row[f"success_ft{pct}_vs_st100"] in ("better", "undecided")]
            row.update({"A": a, "B": b, "smallest_not_worse_percent": ok[0] if ok else None, "passes": a and b})
            rows.append(row)
    return rows


def chart(s: pd.DataFrame, mean: str, low: str, high: str, title: str) -> alt.FacetChart:
    base = alt.Chart(s).encode(
        x=alt.X("percent:Q", title="target demonstrations used (%)", scale=alt.Scale(type="log"),
                axis=alt.Axis(values=sorted(s["percent"].unique().tolist()))),
        color=alt.Color("kind:N", title="policy", scale=alt.Scale(domain=["finetuned", "single_task"])),
    )
    line = base.mark_line(point=True).encode(y=alt.Y(f"{mean}:Q", title=title, scale=alt.Scale(domain=[0, 1])))
    bars = base.mark_errorbar().encode(y=alt.Y(f"{low}:Q", title=title), y2=f"{high}:Q")
    return (bars + line).properties(width=220, height=180).facet(
        column=alt.Column("task:N", title=None), row=alt.Row("condition:N", title=None))


def main(out_dir: str) -> None:
    out = Path(out_dir)
    df = read_rollouts(out / "rollouts.parquet")
    s = summarise(df)
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    for name, cols, title in (("success_vs_fraction", ("success_mean", "success_low", "success_high"),
                               "success rate"),
                              ("completion_vs_fraction", ("tc_mean", "tc_low", "tc_high"),
                               "task completion")):
        what = "Beta(1, 1) posterior" if name.startswith("success") else "Dirichlet posterior, prior perks"
        c = chart(s, *cols, title).properties(
            title=f"{title} against data fraction ({what}: mean and 95% credible interval; seed {SEED})")
        for ext in ("png", "svg"):
            c.save(str(figs / f"{name}.{ext}"))
    eff = efficiency(s)
    marks = None
    if (out / "compare_by_fraction.json").exists() and (out / "compare_all.json").exists():
        marks = pass_mark(json.loads((out / "compare_by_fraction.json").read_text()),
                          json.loads((out / "compare_all.json").read_text()),
                          sorted(s["task"].unique()), sorted(s["condition"].unique()))
        across = json.loads((out / "compare_all.json").read_text())["results"]
        for e in eff:  # a ratio from posterior means: say whether the test behind it decided anything
            pct = e["smallest_finetuned_percent_matching"]
            e["lai_finetuned_vs_single_task_100"] = (
                _decision(across, "success", str(e["task"]), str(e["condition"]), f"finetuned_{pct}",
                          "single_task_100") if pct else None)
    stages = funnel(df)
    lbm_table = out / "lbm_pretraining_tasks.parquet"
    lbm = pretraining_check(read_rollouts(lbm_table)) if lbm_table.exists() else None
    atomic_write_bytes(figs / "summary.json", json.dumps({"per_policy": s.to_dict("records"),
                                                           "data_efficiency": eff, "pass_mark": marks,
                                                           "milestone_funnel": stages,
                                                           "lbm_on_pretraining_tasks": lbm}, indent=1).encode())
    lines = ["| task | condition | policy | successes / n | success (95% CI) | task completion (95% CI) |",
             "|---|---|---|---|---|---|"]
    for r in s.sort_values(["task", "condition", "kind", "percent"]).itertuples():
        lines.append(f"| {r.task} | {r.condition} | {r.policy} | {r.successes}/{r.n} | {r.success_mean:.3f} "
                     f"[{r.success_low:.3f}, {r.success_high:.3f}] | {r.tc_mean:.3f} [{r.tc_low:.3f}, {r.tc_high:.3f}] |")
    lines += ["", "Data-efficiency ratio (posterior means; the last column is Lai's paired test of the two "
              "policies it compares, in the 8-policy family: 'undecided' means the ratio has no "
              "significant difference behind it)", "",
              "| task | condition | single-task 100 % success | smallest finetuned % matching it | ratio "
              "| finetuned there vs single-task 100 % |", "|---|---|---|---|---|---|"]
    for e in eff:
        ratio = (f"{e['data_efficiency_ratio']:.1f}x" if e["data_efficiency_ratio"]
                 else (e["note"] or "not reached"))
        lines.append(f"| {e['task']} | {e['condition']} | {e['single_task_100_success']:.3f} | "
                     f"{e['smallest_finetuned_percent_matching'] or '-'} | {ratio} | "
                     f"{e.get('lai_finetuned_vs_single_task_100') or '-'} |")
    if marks is not None:
        lines += ["", "Pass mark (issue 13; success, Lai's paired test with Bonferroni; see pass_mark in "
                  "scripts/miniature_figures.py): A = finetuned better than single-task at 10 % and 25 %; "
                  "B = finetuned at 50 % not worse than single-task at 100 %. Cells: finetuned's side of "
                  "the success decision (task completion, Welch, in brackets).", "",
                  "| task | condition | ft vs st at 10 % | at 25 % | ft 10 % vs st 100 % | ft 25 % vs st 100 % "
                  "| ft 50 % vs st 100 % | A | B | passes |", "|---|---|---|---|---|---|---|---|---|---|"]
        for m in marks:
            def cell(key: str, m: dict[str, object] = m) -> str:
                return f"{m['success_' + key]} ({m['task_completion_' + key]})"
            lines.append(f"| {m['task']} | {m['condition']} | {cell('ft_vs_st_10')} | {cell('ft_vs_st_25')} | "
                         f"{cell('ft10_vs_st100')} | {cell('ft25_vs_st100')} | {cell('ft50_vs_st100')} | "
                         f"{'yes' if m['A'] else 'no'} | {'yes' if m['B'] else 'no'} | "
                         f"{'**yes**' if m['passes'] else 'no'} |")
        for cond in sorted({str(m["condition"]) for m in marks}):
            k = sum(bool(m["passes"]) for m in marks if m["condition"] == cond)
            lines.append(f"\n{cond}: the pass mark holds on {k} of "
                         f"{sum(m['condition'] == cond for m in marks)} targets (issue 13 asks for at least 2).")
    if stages:
        lines += ["", "Where the rollouts stop (fraction of ok rollouts reaching each milestone, in order; "
                  "descriptive, no test)", ""]
        for (task, cond), rows in pd.DataFrame(stages).groupby(["task", "condition"], sort=True):
            names = list(rows.iloc[0]["reached"])
            lines += [f"{task}, {cond}:", "", "| policy | n | " + " | ".join(names) + " | success |",
                      "|---|---|" + "---|" * len(names) + "---|"]
            for r in rows.itertuples():
                lines.append(f"| {r.policy} | {r.n} | " + " | ".join(f"{r.reached.get(m, 0.0):.2f}" for m in names)
                             + f" | {r.success:.2f} |")
            lines.append("")
    if lbm:
        lines += ["", "The LBM on its pretraining tasks (nominal; what pretraining gave the finetunes; "
                  "Beta(1, 1) posterior, 95 % credible interval; reported, not judged)", "",
                  "| policy | condition | task | successes / n | success (95% CI) |", "|---|---|---|---|---|"]
        lines += [f"| {r['policy']} | {r['condition']} | {r['task']} | {r['successes']}/{r['n']} | "
                  f"{r['success_mean']:.3f} [{r['success_low']:.3f}, {r['success_high']:.3f}] |" for r in lbm]
    atomic_write_bytes(figs / "summary.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python scripts/miniature_figures.py OUT_DIR")
    main(sys.argv[1])
