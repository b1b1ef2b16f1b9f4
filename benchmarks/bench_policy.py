"""Policy speed on CPU: training samples/s and inference latency per replanning (one DDIM chunk).

Usage: .venv/bin/python benchmarks/bench_policy.py [--threads N] [--quick]
Configs: `small` (the default CPU config) and `paper` (a paper-size DiT, reference only), each
state-only and with two 64×64 cameras (conv encoder).  The 10 Hz controller replans every 8 steps,
so one chunk must come well under 100 ms (one control period) to leave the sim its time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import torch

from lbmstats_policy.checkpoint import Checkpoint
from lbmstats_policy.config import PRESETS, PolicyConfig
from lbmstats_policy.data import BalancedSampler, build_source
from lbmstats_policy.model import DiTNoisePredictor
from lbmstats_policy.receding_horizon import DiffusionPolicy
from lbmstats_policy.schedule import NoiseSchedule
from lbmstats_policy.synthetic import INSTRUCTIONS, reach_dataset
from lbmstats_policy.text import TextEncoder
from lbmstats_policy.train import to_torch_obs


def _with_images(eps, cams, size):
    rng = np.random.default_rng(0)
    for e in eps:
        for c in cams:
            e.obs[f"images/{c}"] = rng.integers(0, 255, size=(len(e.actions), *size, 3), dtype=np.uint8)
    return eps


def bench(preset: str, cams: tuple[str, ...], threads: int, train_steps: int, infer_reps: int) -> dict[str, float]:
    torch.set_num_threads(threads)
    size = (64, 64)
    cfg = PolicyConfig(objects_dim=20, cameras=cams, image_size=size, **PRESETS[preset])
    eps = _with_images(reach_dataset(("reach_0",), n=8, seed=0), cams, size)
    src = build_source("reach_0", eps, horizon=cfg.horizon, n_obs_steps=cfg.n_obs_steps, use_objects=True,
                       cameras=cams, low_motion_filter=False)
    rng = np.random.default_rng(0)
    text = TextEncoder({s: rng.normal(size=384).astype(np.float32) for s in INSTRUCTIONS.values()})
    lang = dict(text.cache)
    model = DiTNoisePredictor(cfg)
    n_params = sum(p.numel() for p in model.parameters())
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    sched = NoiseSchedule(cfg.num_train_steps)
    sampler = BalancedSampler([src], None, seed=0)
    bs = 64
    times = []
    for i in range(train_steps + 2):
        b = sampler.sample(bs)
        t0 = time.perf_counter()
        x0 = torch.as_tensor(b["action"])
        obs = to_torch_obs(b, lang, cfg)
        k = torch.randint(0, cfg.num_train_steps, (bs,))
        n = torch.randn_like(x0)
        loss = (model(sched.add_noise(x0, n, k), k, obs) - n).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i >= 2:  # skip warm-up steps
            times.append(time.perf_counter() - t0)
    ck = Checkpoint(config=cfg, model_state=model.state_dict(), normalizers={"reach_0": src.normalizers},
                    instr_source={INSTRUCTIONS["reach_0"]: "reach_0"}, lang_cache=lang)
    pol = DiffusionPolicy(ck, text=text, threads=threads)
    pol.reset(INSTRUCTIONS["reach_0"], seed=0)
    frame = {"proprio": eps[0].obs["proprio"][0], "objects": eps[0].obs["objects"][0]}
    for c in cams:
        frame[f"images/{c}"] = eps[0].obs[f"images/{c}"][0]
    pol.act(frame)
    lat, cpu = [], []
    for _ in range(infer_reps):
        t0, c0 = time.perf_counter(), time.process_time()
        pol.predict_chunk(list(pol.history))
        lat.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {
        "params_M": n_params / 1e6,
        "train_samples_per_s": bs / statistics.median(times),
        "chunk_ms_median": 1e3 * statistics.median(lat),
        "chunk_ms_p90": 1e3 * float(np.percentile(lat, 90)),
        "chunk_cpu_ms": 1e3 * statistics.median(cpu),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    steps, reps = (3, 5) if args.quick else (10, 20)
    print(f"torch {torch.__version__}, threads={args.threads}, batch 64, DDIM {PolicyConfig().num_inference_steps} "
          "steps per chunk (execute 8 of 16 -> one chunk per 0.8 s of control)")
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          "(wall times on a shared machine; CPU ms = process time, the unloaded single-core cost)")
    print(f"{'config':<22}{'params (M)':>11}{'train samples/s':>17}{'chunk ms (median)':>19}{'p90':>8}"
          f"{'chunk CPU ms':>14}")
    for preset in ("small", "paper"):
        for cams in ((), ("scene_left", "wrist_right")):
            r = bench(preset, cams, args.threads, steps if preset == "small" else max(2, steps // 3),
                      reps if preset == "small" else max(3, reps // 4))
            name = f"{preset}{'+2cam' if cams else ' state'}"
            print(f"{name:<22}{r['params_M']:>11.2f}{r['train_samples_per_s']:>17.0f}{r['chunk_ms_median']:>19.1f}"
                  f"{r['chunk_ms_p90']:>8.1f}{r['chunk_cpu_ms']:>14.1f}", flush=True)


if __name__ == "__main__":
    main()
