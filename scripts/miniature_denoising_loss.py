"""Open-loop fit of checkpoints on one task's demonstrations: a diagnostic of the miniature experiment.

Usage: python scripts/miniature_denoising_loss.py TRAIN_DEMOS HELDOUT_DEMOS CKPT [CKPT ...]

For each checkpoint, on up to 2048 windows of each demonstration file (each checkpoint normalising
with its own normaliser, as at evaluation; windows, noise and diffusion timesteps drawn from seed 0,
the same for every checkpoint):
* the training objective, the noise-prediction error min-SNR weighted with the checkpoint's own γ
  (`info["min_snr_gamma"]`), as in `lbmstats_policy.train`.
  It is in the checkpoint's normalised action units, so it compares only checkpoints that share a
  normaliser (e.g. two LBMs fitted on the same data), not an LBM with a single-task policy;
* the error of the predicted clean action chunk x̂0 in metres: the end effectors' positions
  (both arms, all 16 chunk steps) un-normalised, RMS, at the 10 least noisy of the 100 diffusion
  timesteps (where sampling ends). This one compares across normalisers.
Both measure how well a policy predicts the expert's next actions on the expert's own states (open
loop); a rollout's success (closed loop) is what the campaign measures. Descriptive, no test.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lbmstats.action_observation import LEFT_POS, RIGHT_POS  # noqa: E402
from lbmstats_policy.checkpoint import Checkpoint, load_checkpoint  # noqa: E402
from lbmstats_policy.data import cut_windows, normalized_source  # noqa: E402
from lbmstats_policy.model import DiTNoisePredictor  # noqa: E402
from lbmstats_policy.schedule import NoiseSchedule  # noqa: E402
from lbmstats_policy.train import TrainConfig  # noqa: E402
from lbmstats_sim.demos import read_episodes  # noqa: E402

WINDOWS, REPEATS = 2048, 4
LOW_NOISE_STEPS = 10  # x̂0 error measured at diffusion timesteps 0..9


def denoising_loss(ck: Checkpoint, demos: str, seed: int = 0) -> tuple[float, float, int]:
    """Mean min-SNR-weighted noise-prediction error of `ck` on windows of `demos`, the RMS x̂0 error of the
    end-effector positions in metres at low noise, and the number of windows in the file.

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
    tuple of float, float and int
        The loss (REPEATS noise draws averaged), the x̂0 position error (m) and the windows.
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
    gamma = float(ck.info.get("min_snr_gamma", TrainConfig.min_snr_gamma))  # as the checkpoint was trained
    weight = sched.min_snr_weights(gamma) if gamma > 0 else torch.ones_like(ab)
    act_norm = ck.normalizers.get(eps[0].task, norm).action
    half_range = torch.as_tensor((act_norm.hi - act_norm.lo) / 2.0, dtype=torch.float32)  # raw units per normalised
    pos = np.r_[LEFT_POS, RIGHT_POS]
    losses, sq_err = [], []
    with torch.no_grad():
        for _ in range(REPEATS):
            noise = torch.randn(x0.shape, generator=gen)
            k = torch.randint(0, cfg.num_train_steps, (x0.shape[0],), generator=gen)
            per = (model(sched.add_noise(x0, noise, k), k, obs) - noise).pow(2).mean(dim=(1, 2))
            losses.append(float((per * weight[k]).mean()))
            k = torch.randint(0, LOW_NOISE_STEPS, (x0.shape[0],), generator=gen)
            x_t = sched.add_noise(x0, noise, k)
            a = ab[k].view(-1, 1, 1)
            x0_hat = (x_t - torch.sqrt(1 - a) * model(x_t, k, obs)) / torch.sqrt(a)
            err = (x0_hat - x0) * half_range  # affine map: a normalised error times the half range is metres
            sq_err.append(err[..., pos].pow(2).mean().item())
    return float(np.mean(losses)), float(np.sqrt(np.mean(sq_err))), len(src)


def main(train_demos: str, heldout_demos: str, ckpts: list[str]) -> None:
    torch.set_num_threads(1)
    print("checkpoint | training demos: loss, x̂0 position RMS (mm), windows | held-out demos: the same")
    for path in ckpts:
        ck = load_checkpoint(path)
        (lt, et, nt), (lh, eh, nh) = denoising_loss(ck, train_demos), denoising_loss(ck, heldout_demos)
        print(f"{path} | {lt:.5f}, {et * 1000:.1f} mm, {nt} | {lh:.5f}, {eh * 1000:.1f} mm, {nh}")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__.split("\n\n")[1])
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
