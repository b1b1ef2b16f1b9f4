"""How large is the instruction's term where it enters the policy? A diagnostic of the miniature experiment.

Usage: python scripts/miniature_instruction_scale.py DEMOS TASK OTHER CKPT [CKPT ...]

DEMOS holds TASK's demonstrations; their reset observations (step 0 of each episode, both
observation steps the same, as the policy sees a reset) are the layouts. Per checkpoint, printed:

* ``concat`` checkpoints (the instruction joins the state in the observation MLP): the norm of the
  instruction's contribution to the MLP's first layer when TASK's instruction is swapped for
  OTHER's, ||W_lang (p_TASK - p_OTHER)||, against the mean norm of the state's contribution's
  deviation over the layouts, mean ||W_state (s - mean s)|| (docs/miniature.md, the instruction
  check's result);
* for every checkpoint, the same comparison at the conditioning vector (the observation encoding
  that reaches every block): mean over layouts of ||cond(s, TASK) - cond(s, OTHER)|| against mean
  ||cond(s, TASK) - mean over layouts||.
Descriptive, no test.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lbmstats_policy.checkpoint import load_checkpoint  # noqa: E402
from lbmstats_policy.model import DiTNoisePredictor  # noqa: E402
from lbmstats_policy.text import TextEncoder  # noqa: E402
from lbmstats_sim.demos import read_episodes  # noqa: E402
from lbmstats_sim.tasks import TASKS  # noqa: E402


def reset_states(demos: str, task: str, with_objects: bool) -> np.ndarray:
    """(n_episodes, state_dim) raw states (proprio, then objects when the policy sees them) at step 0."""
    eps = [e for e in read_episodes(demos) if e.task == task]
    if not eps:
        raise ValueError(f"{demos}: no episodes of {task}")
    keys = ("proprio", "objects") if with_objects else ("proprio",)
    return np.stack([np.concatenate([e.obs[k][0] for k in keys]) for e in eps]).astype(np.float32)


def first_layer_terms(net: DiTNoisePredictor, state: torch.Tensor, lang: torch.Tensor) -> tuple[float, float]:
    """The instruction swap's and the layouts' terms in a ``concat`` observation MLP's first layer.

    Parameters
    ----------
    net : DiTNoisePredictor
        A network with ``lang_conditioning="concat"``.
    state : torch.Tensor
        (n, n_obs, S) normalised state windows, one per layout.
    lang : torch.Tensor
        (2, lang_dim): TASK's and OTHER's instruction embeddings.

    Returns
    -------
    tuple of float
        ||W_lang (p_0 - p_1)|| and mean over layouts of ||W_state (s - mean s)||.
    """
    enc = net.obs_encoder
    w = enc.mlp[0].weight
    n_state = state[0].numel()
    proj = enc.lang(lang)
    d_lang = (w[:, n_state:] @ (proj[0] - proj[1])).norm().item()
    h = state.reshape(len(state), -1) @ w[:, :n_state].T
    return d_lang, (h - h.mean(0)).norm(dim=1).mean().item()


@torch.no_grad()
def main(demos: str, task: str, other: str, ckpts: list[str]) -> None:
    unknown = [t for t in (task, other) if t not in TASKS]
    if unknown:
        raise ValueError(f"unknown task {unknown[0]!r}")
    instructions = [TASKS[task].instruction, TASKS[other].instruction]
    for path in ckpts:
        ck = load_checkpoint(path)
        cfg = ck.config
        if cfg.cameras or len(ck.normalizers) != 1:
            raise ValueError(f"{path}: the scale check reads state-only checkpoints with one normaliser "
                             f"(station or workspace)")
        raw = reset_states(demos, task, cfg.objects_dim > 0)
        net = DiTNoisePredictor(cfg)
        net.load_state_dict(ck.model_state, strict=True)
        net.eval()
        lang = torch.as_tensor(TextEncoder(ck.lang_cache).embed(instructions))
        norm = next(iter(ck.normalizers.values()))
        window = norm.state.normalize(np.stack([raw] * cfg.n_obs_steps, axis=1))  # (n, n_obs, S)
        state = torch.as_tensor(window)
        name = os.path.basename(path)
        if not cfg.use_language:
            print(f"{name}: no language input")
            continue
        if cfg.lang_conditioning == "concat":
            d_lang, d_state = first_layer_terms(net, state, lang)
            print(f"{name}: first layer: instruction swap {d_lang:.2f}, layouts' spread {d_state:.2f}")
        conds = [net.condition({"state": state, "lang": lang[i].expand(len(raw), -1)}) for i in range(2)]
        d_lang = (conds[0] - conds[1]).norm(dim=1).mean().item()
        d_state = (conds[0] - conds[0].mean(0)).norm(dim=1).mean().item()
        print(f"{name}: conditioning vector ({cfg.lang_conditioning}): instruction swap {d_lang:.2f}, "
              f"layouts' spread {d_state:.2f} ({len(raw)} reset layouts of {task})", flush=True)


if __name__ == "__main__":
    if len(sys.argv) < 5:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        sys.exit(2)
    try:
        main(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:])
    except (ValueError, OSError) as exc:  # one line, as the project's CLIs do
        print(f"miniature_instruction_scale: error: {exc}", file=sys.stderr)
        sys.exit(2)
