"""Open-loop fit of checkpoints on one task's demonstrations: a diagnostic of the miniature experiment.

Usage: python scripts/miniature_denoising_loss.py TRAIN_DEMOS HELDOUT_DEMOS CKPT [CKPT ...]

For each checkpoint, the training objective (the noise-prediction error, min-SNR weighted as in
`lbmstats_policy.train`) on up to 2048 windows of each demonstration file, each checkpoint
normalising with its own normaliser as at evaluation. The windows, noise and diffusion timesteps
are drawn once from seed 0 and are the same for every checkpoint, so the numbers compare. It
measures how well a policy predicts the expert's next actions on the expert's own states
(open loop); a rollout's success (closed loop) is what the campaign measures. Descriptive, no test.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lbmstats_policy.checkpoint import Checkpoint, load_checkpoint  # noqa: E402
from lbmstats_policy.data import cut_windows, normalized_source  # noqa: E402
from lbmstats_policy.model import DiTNoisePredictor  # noqa: E402
from lbmstats_policy.schedule import NoiseSchedule  # noqa: E402
from lbmstats_sim.demos import read_episodes  # noqa: E402

WINDOWS, REPEATS, MIN_SNR_GAMMA = 2048, 4, 5.0


def denoising_loss(ck: Checkpoint, demos: str, seed: int = 0) -> tuple[float, int]:
    """Mean min-SNR-weighted noise-prediction error of `ck` on windows of `demos`, and the windows there are.

    Parameters
    ----------
    ck : Checkpoint
        A state-only checkpoint (no cameras) with one station normaliser or one per source.
    demos : str
        Demonstrations of one task.
    seed : int
        Seeds the choice of windows, the noise and the timesteps.

    Returns
    -------
    tuple of float and int
        The loss (REPEATS noise draws averaged) and the number of windows in the file.
    """
    cfg = ck.config
    if cfg.cameras:
        raise ValueError("only state-only checkpoints are supported")
    model = DiTNoisePredictor(cfg)
    model.load_state_dict(ck.model_state, strict=True)
    model.eval()
    norm = next(iter(ck.normalizers.values()))
    eps = read_episodes(demos)
    w = cut_windows(eps[0].task, eps, horizon=cfg.horizon, n_obs_steps=cfg.n_obs_steps,
                    use_objects=cfg.objects_dim > 0)
    src = normalized_source(w, ck.normalizers.get(eps[0].task, norm))
    gen = torch.Generator().manual_seed(seed)
    idx = torch.randperm(len(src), generator=gen)[:WINDOWS].numpy()
    x0 = torch.as_tensor(src.action[idx], dtype=torch.float32)
    obs = {"state": torch.as_tensor(src.state[idx], dtype=torch.float32)}
    if cfg.use_language:
        lang = [ck.lang_cache[src.instructions[j]] for j in src.lang_idx[idx]]
        obs["lang"] = torch.as_tensor(np.stack(lang), dtype=torch.float32)
    sched = NoiseSchedule(cfg.num_train_steps)
    ab = sched.alphas_cumprod.float()
    weight = torch.clamp(ab / (1 - ab), max=MIN_SNR_GAMMA) / (ab / (1 - ab))
    losses = []
    with torch.no_grad():
        for _ in range(REPEATS):
            noise = torch.randn(x0.shape, generator=gen)
            k = torch.randint(0, cfg.num_train_steps, (x0.shape[0],), generator=gen)
            per = (model(sched.add_noise(x0, noise, k), k, obs) - noise).pow(2).mean(dim=(1, 2))
            losses.append(float((per * weight[k]).mean()))
    return float(np.mean(losses)), len(src)


def main(train_demos: str, heldout_demos: str, ckpts: list[str]) -> None:
    torch.set_num_threads(1)
    print("checkpoint | training demos | held-out demos (denoising loss; windows)")
    for path in ckpts:
        ck = load_checkpoint(path)
        (lt, nt), (lh, nh) = denoising_loss(ck, train_demos), denoising_loss(ck, heldout_demos)
        print(f"{path} | {lt:.5f} ({nt}) | {lh:.5f} ({nh})")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__.split("\n\n")[1])
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
