"""The LBM's success on its own pretraining tasks against pretraining steps: a miniature-experiment figure.

Usage: python scripts/miniature_lbm_own_tasks.py OUT_STEM NAME:STEPS:TABLE [NAME:STEPS:TABLE ...]

Each TABLE is an LBM check (`lbmstats-policy eval LBM --tasks PRETRAIN_TASKS --conditions nominal
...`, one policy); NAME says which training it is (e.g. "v5" or "v7 snapshot"), STEPS its
pretraining steps. Every table must hold the same tasks on the same trials (the same trial seeds),
so that the points differ by the policy alone. Writes OUT_STEM.png and OUT_STEM.svg (success over
all tasks and per task against steps, log-scaled, with 95 % equal-tailed credible intervals of the
uniform-prior Beta posterior) and OUT_STEM.txt (the numbers, headed by the command), all three or
none. Descriptive: the points are single trainings; points of different designs differ in more than
their steps (the NAME says which).
"""

from __future__ import annotations

import sys
from pathlib import Path

import altair as alt
import pandas as pd

from lbmstats.atomic import atomic_write_many
from lbmstats.plots import chart_bytes
from lbmstats.posteriors import BetaPosterior
from lbmstats.schema import read_rollouts

ALL = "all tasks"
ASSUMPTIONS = "uniform Beta(1, 1) prior, 95 % equal-tailed credible intervals, one training per point"


def parse_spec(spec: str) -> tuple[str, int, Path]:
    """NAME:STEPS:TABLE -> (NAME, STEPS, TABLE); ValueError naming the spec when it is malformed."""
    parts = spec.split(":", 2)
    if len(parts) != 3 or not parts[0] or not parts[1].isdigit() or int(parts[1]) <= 0 or not parts[2]:
        raise ValueError(f"{spec!r}: expected NAME:STEPS:TABLE with STEPS a positive integer")
    return parts[0], int(parts[1]), Path(parts[2])


def _trials(df: pd.DataFrame, path: Path) -> pd.DataFrame:
    if df["policy"].nunique() != 1 or set(df["condition"]) != {"nominal"}:
        raise ValueError(f"{path}: an LBM check holds one policy's nominal rollouts "
                         f"(found policies {sorted(df['policy'].unique())}, conditions {sorted(df['condition'].unique())})")
    if df.duplicated(["task", "trial"]).any():
        raise ValueError(f"{path}: a (task, trial) appears twice")
    return df.sort_values(["task", "trial"])[["task", "trial", "seed"]].reset_index(drop=True)


def own_task_points(tables: list[tuple[str, int, pd.DataFrame, Path]]) -> pd.DataFrame:
    """One row per (NAME, STEPS) and task, plus ALL: successes, n, posterior mean and 95 % interval.

    Raises ValueError when a table's tasks or trial seeds differ from the first table's."""
    rows = []
    ref = None
    seen: set[tuple[str, int]] = set()
    for name, steps, df, path in tables:
        if (name, steps) in seen:
            raise ValueError(f"{path}: {name}:{steps} is given twice (each point needs its own NAME or STEPS)")
        seen.add((name, steps))
        trials = _trials(df, path)
        if ref is None:
            ref = (trials, path)
        elif not trials.equals(ref[0]):
            raise ValueError(f"{path}: not the same tasks and trial seeds as {ref[1]} (the points must share trials)")
        ok = df[df["status"] == "ok"]
        groups = [(task, g) for task, g in ok.groupby("task", sort=True)] + [(ALL, ok)]
        for task, g in groups:
            beta = BetaPosterior(int(g["success"].sum()), len(g))
            lo, hi = beta.interval(0.95)
            rows.append({"name": name, "steps": steps, "task": task, "successes": int(g["success"].sum()),
                         "n": len(g), "success_mean": beta.mean, "success_low": lo, "success_high": hi})
    return pd.DataFrame(rows)


def chart(points: pd.DataFrame) -> alt.FacetChart:
    steps = sorted(int(v) for v in points["steps"].unique())
    base = alt.Chart(points).encode(
        x=alt.X("steps:Q", scale=alt.Scale(type="log", domain=[steps[0] / 1.5, steps[-1] * 1.5]),
                axis=alt.Axis(values=steps, format="~s", labelAngle=-45, labelOverlap=False), title="pretraining steps"),
        color=alt.Color("name:N", title="training"))
    dots = base.mark_point(filled=True, size=60).encode(
        y=alt.Y("success_mean:Q", title="success (posterior mean, 95 % CI)", scale=alt.Scale(domain=[0, 1])),
        tooltip=["name", "steps", "task", "successes", "n"])
    bars = base.mark_rule().encode(y="success_low:Q", y2="success_high:Q")
    line = base.mark_line(opacity=0.5).encode(y="success_mean:Q", detail="name:N")  # one training's snapshots
    order = [ALL] + sorted(t for t in points["task"].unique() if t != ALL)
    return (line + bars + dots).properties(width=190, height=140).facet(
        facet=alt.Facet("task:N", sort=order, title=None), columns=5).properties(
        title=alt.TitleParams("The LBM on its own pretraining tasks (nominal, the same trials for every point)",
                              subtitle=ASSUMPTIONS))


def table_text(points: pd.DataFrame, command: str) -> str:
    wide = points.pivot_table(index="task", columns=["name", "steps"], values="successes", aggfunc="first")
    n = points.pivot_table(index="task", columns=["name", "steps"], values="n", aggfunc="first")
    cols = sorted(wide.columns, key=lambda c: (c[1], c[0]))
    order = sorted(t for t in wide.index if t != ALL) + [ALL]
    lines = [f"# {command}", "successes / ok rollouts, nominal; columns: NAME @ STEPS", "task | " + " | ".join(f"{a} @ {b}" for a, b in cols)]
    for task in order:
        lines.append(f"{task} | " + " | ".join(f"{int(wide.loc[task, c])}/{int(n.loc[task, c])}" for c in cols))
    return "\n".join(lines) + "\n"


def main(out_stem: str, specs: list[str]) -> None:
    parsed = [parse_spec(s) for s in specs]
    tables = []
    for name, steps, path in parsed:
        if not path.exists():
            raise ValueError(f"{path}: no such file")
        tables.append((name, steps, read_rollouts(path), path))
    points = own_task_points(tables)
    c = chart(points)
    text = table_text(points, "python scripts/miniature_lbm_own_tasks.py " + " ".join([out_stem, *specs]))
    files = {f"{out_stem}.png": chart_bytes(c, ".png"), f"{out_stem}.svg": chart_bytes(c, ".svg"),
             f"{out_stem}.txt": text.encode()}
    atomic_write_many({p: (lambda f, b=b: f.write(b)) for p, b in files.items()})
    print(text, end="")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        sys.exit(2)
    try:
        main(sys.argv[1], sys.argv[2:])
    except (ValueError, OSError) as exc:  # one line, as the project's CLIs do
        print(f"miniature_lbm_own_tasks: error: {exc}", file=sys.stderr)
        sys.exit(2)
