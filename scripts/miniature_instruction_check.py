"""Does the instruction reach the actions? An open-loop check of the miniature experiment.

Usage: python scripts/miniature_instruction_check.py TASK OTHER TRIALS CKPT [CKPT ...]

TASK and OTHER are two tasks of one scene (e.g. mug_on_plate and apple_on_plate): at a trial seed
they start from the same layout (placements depend on the seed and the scene only; checked here),
so at the first observation only the instruction tells them apart. For each of the first TRIALS
nominal trials of campaign seed 0 (the trials of `lbmstats-policy eval --seed 0`), at the reset
observation:

* the scripted expert's first `horizon` actions under each task (run closed loop from the reset);
* for each checkpoint, NOISE action chunks under each instruction, the k-th chunk of both from the
  same DDIM noise (the policy's generator seeded with k), so that a difference between the two is
  the instruction's alone.

Distances are between the TCP positions of both arms (6 of the 20 action dimensions, metres),
averaged over the chunk's steps: d_E (the expert's two tasks), d_I (a policy's two instructions,
mean over the paired noise), d_N (one instruction, two different noises: the sampler's own spread,
mean over the NOISE * (NOISE - 1) / 2 pairs of each instruction), and err (the policy's chunk under
TASK's instruction against the expert's TASK chunk). The reading (docs/miniature.md, "Does the
instruction reach the actions?") is R = median over trials of d_I / median of d_E. Also printed,
descriptive: in how many trials the chunk under OTHER's instruction ends nearer (either arm's
TCP, last chunk step) to OTHER's object than the chunk under TASK's instruction does.

The policy picks its normaliser by instruction; for a checkpoint with one normaliser per task,
d_I therefore includes the change of normaliser (the miniature's station and workspace
checkpoints have one for all tasks). The same noise seeds 0 .. NOISE-1 serve every trial. The
instructions are embedded once by MiniLM for all checkpoints (not read from each checkpoint's cache;
for the v4 LBM the two differ by at most 1.4e-7 per entry).
"""

from __future__ import annotations

import itertools
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lbmstats.action_observation import LEFT_POS, RIGHT_POS, object_slot  # noqa: E402
from lbmstats_policy.checkpoint import load_checkpoint  # noqa: E402
from lbmstats_policy.receding_horizon import DiffusionPolicy  # noqa: E402
from lbmstats_policy.text import TextEncoder  # noqa: E402
from lbmstats_sim.env import LbmSimEnv  # noqa: E402
from lbmstats_sim.expert import ScriptedExpert  # noqa: E402
from lbmstats_sim.rollout import trial_seed  # noqa: E402
from lbmstats_sim.tasks import TASKS  # noqa: E402

NOISE = 8
TCP_POS = np.r_[LEFT_POS, RIGHT_POS]  # left and right TCP xyz in the (20,) action


def tcp_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over chunk steps of the distance between two chunks' TCP positions (both arms, metres).

    Parameters
    ----------
    a, b : numpy.ndarray
        (horizon, 20) action chunks.

    Returns
    -------
    float
        The mean over steps of the 6-D Euclidean distance.
    """
    return float(np.linalg.norm(a[:, TCP_POS] - b[:, TCP_POS], axis=1).mean())


def nearest_arm_distance(chunk: np.ndarray, point: np.ndarray) -> float:
    """Distance (m) from the nearer arm's TCP at the chunk's last step to `point`."""
    end = chunk[-1]
    return float(min(np.linalg.norm(end[sl] - point) for sl in (LEFT_POS, RIGHT_POS)))


def expert_chunk(task: str, seed: int, horizon: int) -> tuple[np.ndarray, dict]:
    """The scripted expert's first `horizon` actions of `task` at trial seed `seed`, and the reset observation."""
    env = LbmSimEnv(task, "nominal")
    obs, _ = env.reset(seed=seed)
    first = obs
    expert = ScriptedExpert()
    expert.reset(env.instruction, seed)
    actions = []
    for _ in range(horizon):
        a = expert.act(obs)
        actions.append(a)
        obs, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
    return np.asarray(actions), first


def main(task: str, other: str, trials: int, ckpts: list[str]) -> None:
    unknown = [t for t in (task, other) if t not in TASKS]
    if unknown:
        raise ValueError(f"unknown task {unknown[0]!r}")
    t_task, t_other = TASKS[task], TASKS[other]
    if t_task.scenario.name != t_other.scenario.name:
        raise ValueError(f"{task} and {other} are of different scenes; the check needs one layout for both")
    if len(set(ckpts)) != len(ckpts):
        raise ValueError("a checkpoint is given twice")
    obj_other = t_other.steps[0].obj
    text = TextEncoder()
    policies = {}
    for path in ckpts:  # keyed by path: two runs' lbm.safetensors are two policies
        policies[path] = DiffusionPolicy(load_checkpoint(path), text=text)
    horizon = next(iter(policies.values())).cfg.horizon
    rows: dict[str, list[tuple[float, float, float, bool]]] = {name: [] for name in policies}
    d_expert = []
    for t in range(trials):
        seed = trial_seed(0, t)
        e_task, obs = expert_chunk(task, seed, horizon)
        e_other, obs_other = expert_chunk(other, seed, horizon)
        if not (np.array_equal(obs["objects"], obs_other["objects"]) and np.array_equal(obs["proprio"], obs_other["proprio"])):
            raise ValueError(f"trial {t}: {task} and {other} do not start from the same state")
        n = min(len(e_task), len(e_other))
        d_expert.append(tcp_distance(e_task[:n], e_other[:n]))
        goal_other = object_slot(obs["objects"], obj_other)[0]
        for name, pol in policies.items():
            chunks = {}
            for instr in (t_task.instruction, t_other.instruction):
                out = []
                for k in range(NOISE):
                    pol.reset(instr, k)
                    frame = pol._frame(obs)
                    out.append(pol.predict_chunk([frame] * pol.cfg.n_obs_steps))
                chunks[instr] = out
            a, b = chunks[t_task.instruction], chunks[t_other.instruction]
            d_i = float(np.mean([tcp_distance(x, y) for x, y in zip(a, b)]))
            d_n = float(np.mean([tcp_distance(x, y) for c in (a, b) for x, y in itertools.combinations(c, 2)]))
            err = float(np.mean([tcp_distance(x[:n], e_task[:n]) for x in a]))
            nearer = np.mean([nearest_arm_distance(y, goal_other) for y in b]) < np.mean(
                [nearest_arm_distance(x, goal_other) for x in a])
            rows[name].append((d_i, d_n, err, bool(nearer)))
        print(f"trial {t}: expert d_E {d_expert[-1] * 100:.1f} cm; " + "; ".join(
            f"{os.path.basename(name)} d_I {r[-1][0] * 100:.1f} d_N {r[-1][1] * 100:.1f}" for name, r in rows.items()),
            flush=True)
    med_e = float(np.median(d_expert))
    print(f"\n{task} vs {other}, {trials} trials, {NOISE} paired noises; distances in cm (medians over trials)")
    print(f"expert: d_E {med_e * 100:.2f}")
    for name, r in rows.items():
        arr = np.asarray([x[:3] for x in r])
        d_i, d_n, err = np.median(arr, axis=0)
        nearer = sum(x[3] for x in r)
        print(f"{os.path.basename(name)}: d_I {d_i * 100:.2f}, d_N {d_n * 100:.2f}, err {err * 100:.2f}; R = d_I / d_E = "
              f"{d_i / med_e:.2f}; {other}'s instruction ends nearer the {obj_other} in {nearer} of {trials}")


if __name__ == "__main__":
    if len(sys.argv) < 5 or not sys.argv[3].isdigit():
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        sys.exit(2)
    try:
        main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:])
    except (ValueError, OSError) as exc:  # one line, as the project's CLIs do
        print(f"miniature_instruction_check: error: {exc}", file=sys.stderr)
        sys.exit(2)
