"""Which objects a policy moves, and how close it gets to one: a diagnostic of the miniature experiment.

Usage: python scripts/miniature_which_object_moves.py TASK OBJECT TRIALS CKPT [CKPT ...]

Replays each checkpoint on the first TRIALS trials of the campaign (campaign seed 0, nominal: the
same initial conditions as `lbmstats-policy eval --seed 0`) and prints, per checkpoint:
* for every object of the scene, in how many trials it ended more than 5 cm (3-D, centre to centre)
  from where it started, e.g. whether a multitask policy told to move the mug moves the apple (the
  object of a sibling task in the same scene) instead;
* per trial, the closest approach over the episode of either end effector to OBJECT's centre (from
  the observations: proprio end-effector positions, OBJECT's slot position), with its median and the
  number of trials within 2 cm: how precisely the policy reaches (docs/miniature.md, v4 design).
Descriptive, no test.
"""

from __future__ import annotations

import collections
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lbmstats.action_observation import (  # noqa: E402
    LEFT_POS,
    OBJECT_VOCABULARY,
    RIGHT_POS,
    SLOT_DIM,
    SLOT_POS,
    SLOT_PRESENT,
)
from lbmstats_policy.cli import _task_instructions  # noqa: E402
from lbmstats_policy.receding_horizon import CheckpointPolicyFactory  # noqa: E402
from lbmstats_policy.text import TextEncoder  # noqa: E402
from lbmstats_sim.env import LbmSimEnv  # noqa: E402
from lbmstats_sim.rollout import make_policy, run_rollout, trial_seed  # noqa: E402

MOVED_M = 0.05
NEAR_M = 0.02


def moved_objects(first: np.ndarray, last: np.ndarray) -> list[str]:
    """Objects present in the objects vector `first` whose position in `last` is over MOVED_M away.

    Parameters
    ----------
    first, last : numpy.ndarray
        The episode's first and last objects observations (N_SLOTS * SLOT_DIM,).

    Returns
    -------
    list of str
        Names (OBJECT_VOCABULARY) of the objects that moved.
    """
    out = []
    for i, name in enumerate(OBJECT_VOCABULARY):
        slot0, slot1 = first[i * SLOT_DIM:(i + 1) * SLOT_DIM], last[i * SLOT_DIM:(i + 1) * SLOT_DIM]
        if slot0[SLOT_PRESENT] > 0.5 and np.linalg.norm(slot1[SLOT_POS] - slot0[SLOT_POS]) > MOVED_M:
            out.append(name)
    return out


def closest_approach(proprio: np.ndarray, objects: np.ndarray, obj: str) -> float:
    """Smallest distance (m) over an episode from either end effector to `obj`'s centre.

    Parameters
    ----------
    proprio, objects : numpy.ndarray
        (T, 29) and (T, N_SLOTS * SLOT_DIM) observations of the episode.
    obj : str
        An object of OBJECT_VOCABULARY.

    Returns
    -------
    float
        The closest approach.
    """
    base = OBJECT_VOCABULARY.index(obj) * SLOT_DIM
    centre = objects[:, base + SLOT_POS.start:base + SLOT_POS.stop]
    return float(min(np.linalg.norm(proprio[:, arm] - centre, axis=1).min() for arm in (LEFT_POS, RIGHT_POS)))


def main(task: str, obj: str, trials: int, ckpts: list[str]) -> None:
    if obj not in OBJECT_VOCABULARY:
        sys.exit(f"unknown object {obj!r}; the vocabulary: {', '.join(OBJECT_VOCABULARY)}")
    text = TextEncoder()
    for path in ckpts:
        policy = make_policy(CheckpointPolicyFactory(path).with_instructions(_task_instructions([task]), text=text))
        env = LbmSimEnv(task, "nominal")
        moved: collections.Counter[str] = collections.Counter()
        successes = none = 0
        approach = []
        for t in range(trials):
            row, rec = run_rollout(env, policy, policy_name="p", trial=t, seed=trial_seed(0, t), record=True)
            successes += bool(row["success"])
            assert rec is not None
            objects = np.asarray(rec.obs["objects"])
            names = moved_objects(objects[0], objects[-1])
            approach.append(closest_approach(np.asarray(rec.obs["proprio"]), objects, obj))
            moved.update(names)
            none += not names
        print(f"{os.path.basename(path)}: {successes}/{trials} successes; trials in which each object moved over "
              f"{MOVED_M * 100:.0f} cm: {dict(moved.most_common())}; nothing moved in {none}", flush=True)
        cm = np.asarray(approach) * 100
        print(f"  closest approach of an end effector to the {obj} (cm), per trial: "
              f"{' '.join(f'{c:.1f}' for c in cm)}; median {np.median(cm):.1f}, within {NEAR_M * 100:.0f} cm in "
              f"{int((cm <= NEAR_M * 100).sum())} of {trials}", flush=True)


if __name__ == "__main__":
    if len(sys.argv) < 5:
        sys.exit(__doc__.split("\n\n")[1])
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:])
