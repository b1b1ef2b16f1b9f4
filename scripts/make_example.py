"""Make lbmstats/examples/example_rollouts.parquet (synthetic, seeded; see lbmstats/examples)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from lbmstats.atomic import atomic_write
from lbmstats.schema import to_arrow, validate_rollouts

SEED = 2025
TRIALS = 100
# task: (milestones, {policy: success probability in nominal, shift})
TASKS = {
    "PutMugOnCoaster": (4, {"single_task": (0.55, 0.30), "lbm": (0.40, 0.25), "lbm_finetuned": (0.80, 0.60)}),
    "StackPlates": (5, {"single_task": (0.35, 0.20), "lbm": (0.30, 0.25), "lbm_finetuned": (0.55, 0.45)}),
    "PutFruitInBowl": (4, {"single_task": (0.70, 0.45), "lbm": (0.65, 0.50), "lbm_finetuned": (0.72, 0.62)}),
    "ClearShelfToBin": (6, {"single_task": (0.20, 0.10), "lbm": (0.05, 0.05), "lbm_finetuned": (0.45, 0.30)}),
}
CONDITIONS = ("nominal", "distribution_shift")


def make(seed: int = SEED) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for ci, condition in enumerate(CONDITIONS):
        for task, (m, probs) in TASKS.items():
            difficulty = rng.normal(0.0, 0.8, TRIALS)  # per initial condition, shared by policies
            for policy, p in probs.items():
                logit = np.log(p[ci] / (1 - p[ci]))
                p_trial = 1 / (1 + np.exp(-(logit + difficulty)))
                for trial in range(TRIALS):
                    success = bool(rng.random() < p_trial[trial])
                    if success:
                        reached = m
                    else:  # milestones reached in order; a failure stops short of the last one
                        reached = int(rng.binomial(m - 1, min(0.95, p_trial[trial] + 0.3)))
                    milestones = [i < reached for i in range(m)]
                    rows.append({"policy": policy, "task": task, "success": success, "trial": trial,
                                 "condition": condition, "domain": "sim", "task_completion": reached / m,
                                 "n_milestones": m, "milestones": milestones, "status": "ok",
                                 "duration_s": float(np.round(rng.uniform(20, 60), 2))})
    return validate_rollouts(pd.DataFrame(rows))


def main(out: str = "lbmstats/examples/example_rollouts.parquet") -> None:
    df = make()
    table = to_arrow(df)
    meta = {b"lbmstats.example": json.dumps({"seed": SEED, "trials": TRIALS, "tasks": TASKS}).encode()}
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
    atomic_write(Path(out), lambda f: pq.write_table(table, f))
    print(f"wrote {out}: {len(df)} rows")


if __name__ == "__main__":
    main(*sys.argv[1:])
