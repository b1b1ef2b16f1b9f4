"""Figures and the data-efficiency summary of the miniature experiment (scripts/lbm_miniature.sh).

Usage: python scripts/miniature_figures.py OUT_DIR

Reads OUT_DIR/rollouts.parquet (policies named finetuned_<pct> / single_task_<pct>, with the
data_fraction column) and writes, under OUT_DIR/figures/:
  success_vs_fraction.{png,svg}    posterior mean success with 95 % equal-tailed credible intervals
                                   (uniform Beta(1, 1) prior), per target and condition
  completion_vs_fraction.{png,svg} posterior mean task completion, 95 % credible intervals
                                   (Dirichlet, lbmstats' default prior)
  summary.json / summary.md        the numbers behind both, and the data-efficiency ratio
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
    atomic_write_bytes(figs / "summary.json", json.dumps({"per_policy": s.to_dict("records"),
                                                           "data_efficiency": eff}, indent=1).encode())
    lines = ["| task | condition | policy | successes / n | success (95% CI) | task completion (95% CI) |",
             "|---|---|---|---|---|---|"]
    for r in s.sort_values(["task", "condition", "kind", "percent"]).itertuples():
        lines.append(f"| {r.task} | {r.condition} | {r.policy} | {r.successes}/{r.n} | {r.success_mean:.3f} "
                     f"[{r.success_low:.3f}, {r.success_high:.3f}] | {r.tc_mean:.3f} [{r.tc_low:.3f}, {r.tc_high:.3f}] |")
    lines += ["", "| task | condition | single-task 100 % success | smallest finetuned % matching it | ratio |",
              "|---|---|---|---|---|"]
    for e in eff:
        ratio = (f"{e['data_efficiency_ratio']:.1f}x" if e["data_efficiency_ratio"]
                 else (e["note"] or "not reached"))
        lines.append(f"| {e['task']} | {e['condition']} | {e['single_task_100_success']:.3f} | "
                     f"{e['smallest_finetuned_percent_matching'] or '-'} | {ratio} |")
    atomic_write_bytes(figs / "summary.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python scripts/miniature_figures.py OUT_DIR")
    main(sys.argv[1])
