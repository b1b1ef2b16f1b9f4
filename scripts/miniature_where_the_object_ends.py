"""Where the target's object ends up: a diagnostic of the miniature experiment (docs/miniature.md).

Usage: python scripts/miniature_where_the_object_ends.py TASK OBJECT TRIALS CKPT [CKPT ...]

Replays each checkpoint on the first TRIALS trials of the campaign (campaign seed 0, nominal: the
same initial conditions as `lbmstats-policy eval --seed 0`) and, when each episode ends, prints per
checkpoint how often OBJECT rests nearest (in xy, centre to centre) to each other object of the
scene, and how often it is within 3 cm of one: e.g. whether finetuned policies carry the mug to the
plate (a pretraining task) instead of the coaster (the target). Descriptive counts, no test.
"""

from __future__ import annotations

import collections
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lbmstats_policy.cli import _task_instructions  # noqa: E402
from lbmstats_policy.receding_horizon import CheckpointPolicyFactory  # noqa: E402
from lbmstats_policy.text import TextEncoder  # noqa: E402
from lbmstats_sim.env import LbmSimEnv  # noqa: E402
from lbmstats_sim.rollout import make_policy, run_rollout, trial_seed  # noqa: E402


def main(task: str, obj: str, trials: int, ckpts: list[str]) -> None:
    text = TextEncoder()
    for path in ckpts:
        policy = make_policy(CheckpointPolicyFactory(path).with_instructions(_task_instructions([task]), text=text))
        env = LbmSimEnv(task, "nominal")
        nearest: collections.Counter[str] = collections.Counter()
        within: collections.Counter[str] = collections.Counter()
        successes = 0
        for t in range(trials):
            row, _ = run_rollout(env, policy, policy_name="p", trial=t, seed=trial_seed(0, t))
            successes += bool(row["success"])
            pos = {name: env.data.xpos[mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, name)][:2].copy()
                   for name in env.objects}
            dist = {name: float(np.linalg.norm(p - pos[obj])) for name, p in pos.items() if name != obj}
            best = min(dist, key=dist.get)
            nearest[best] += 1
            if dist[best] < 0.03:
                within[best] += 1
        print(f"{os.path.basename(path)}: {successes}/{trials} successes; {obj} nearest to "
              f"{dict(nearest.most_common())}; within 3 cm of {dict(within.most_common())}", flush=True)


if __name__ == "__main__":
    if len(sys.argv) < 5:
        sys.exit(__doc__.split("\n\n")[1])
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:])
