"""Pins the policy's math: rotations, normaliser, cosine schedule + DDIM, DiT init, EMA, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lbmstats.action_observation import (
    DegenerateRotationError,
    matrix_to_rot6d,
    orthonormalize_rot6d,
    rot6d_to_matrix,
)
from lbmstats_policy.checkpoint import Checkpoint, SourceNormalizers, load_checkpoint, save_checkpoint
from lbmstats_policy.config import PolicyConfig
from lbmstats_policy.ema import EMA
from lbmstats_policy.model import DiTNoisePredictor
from lbmstats_policy.normalizer import CLIP, Normalizer
from lbmstats_policy.rotations import axis_angle_to_matrix, rot6d_to_matrix_torch
from lbmstats_policy.schedule import NoiseSchedule, cosine_alphas_cumprod


# ---------------------------------------------------------------- rotations
def test_rot6d_roundtrip_non_symmetric_rotation() -> None:
    r = axis_angle_to_matrix([1.0, 2.0, 3.0], 0.7)
    assert np.abs(r - r.T).max() > 0.1  # genuinely non-symmetric: rows != columns
    r6 = matrix_to_rot6d(r)
    np.testing.assert_allclose(r6, np.concatenate([r[0], r[1]]), atol=0)  # first two ROWS
    np.testing.assert_allclose(rot6d_to_matrix(r6), r, atol=1e-12)
    # the column convention would decode to a different rotation (guards the row/column choice)
    cols = np.concatenate([r[:, 0], r[:, 1]])
    assert np.abs(rot6d_to_matrix(cols) - r).max() > 0.1
    np.testing.assert_allclose(rot6d_to_matrix_torch(torch.as_tensor(r6)).numpy(), r, atol=1e-12)


def test_rot6d_decoding_of_noisy_vectors_is_a_proper_rotation() -> None:
    rng = np.random.default_rng(0)
    r6 = rng.normal(size=(100, 6))
    m = rot6d_to_matrix(r6)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)
    # the first row keeps the direction of the first 3 numbers (Gram-Schmidt order)
    np.testing.assert_allclose(m[:, 0], r6[:, :3] / np.linalg.norm(r6[:, :3], axis=1, keepdims=True), atol=1e-12)
    # degenerate inputs (parallel rows, zero rows) still decode to proper rotations in the policy's
    # projection (complete=True), and are refused by default (the sim's action check)
    for bad in ([1.5, 1.5, 1.5, 1.5, 1.5, 1.5], [1.5, -1.5, 1.5, -1.5, 1.5, -1.5], [0, 0, 0, 0, 0, 0]):
        mb = rot6d_to_matrix(np.array(bad, dtype=float), complete=True)
        np.testing.assert_allclose(mb @ mb.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(mb) == pytest.approx(1.0)
        with pytest.raises(DegenerateRotationError):
            rot6d_to_matrix(np.array(bad, dtype=float))
    # projection is idempotent
    p = orthonormalize_rot6d(r6)
    np.testing.assert_allclose(orthonormalize_rot6d(p), p, atol=1e-12)


def test_rot6d_degenerate_rule_is_documented_and_shared_by_the_torch_decoder() -> None:
    # the completions the module docstring states
    np.testing.assert_allclose(rot6d_to_matrix(np.zeros(6), complete=True), np.eye(3), atol=0)
    m = rot6d_to_matrix(np.array([0.0, 0, 2, 0, 0, -1]), complete=True)  # x = e_z, axis least aligned: e_x
    np.testing.assert_allclose(m, [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)
    m = rot6d_to_matrix(np.array([0.0, 0, 0, 0, 1, 0]), complete=True)  # zero first row -> e_x, b kept
    np.testing.assert_allclose(m, np.eye(3), atol=1e-12)
    for bad in ([np.nan, 0, 0, 0, 1, 0], [1, 0, 0, 0, np.inf, 0]):
        for complete in (False, True):
            with pytest.raises(DegenerateRotationError, match="NaN or inf"):
                rot6d_to_matrix(np.array(bad), complete=complete)
        with pytest.raises(DegenerateRotationError, match="NaN or inf"):
            rot6d_to_matrix_torch(torch.tensor(bad, dtype=torch.float64))
        with pytest.raises(DegenerateRotationError):
            orthonormalize_rot6d(np.array(bad))
    # a batch mixing valid and degenerate rows: torch == numpy(complete=True), row for row
    rng = np.random.default_rng(1)
    r6 = rng.normal(size=(50, 6))
    r6[0] = 0.0
    r6[1, 3:] = 3 * r6[1, :3]  # parallel
    r6[2, :3] = 0.0
    r6[3] = [1, 1, 0, 2, 2, 0]  # parallel, tie in |x| -> lowest index
    r6[4, 3:] = 0.0
    np.testing.assert_allclose(rot6d_to_matrix_torch(torch.as_tensor(r6)).numpy(),
                               rot6d_to_matrix(r6, complete=True), atol=1e-12)
    # the default refuses the whole batch when any row is degenerate (the sim never guesses)
    with pytest.raises(DegenerateRotationError, match="zero"):
        rot6d_to_matrix(r6)
    # float32 input keeps its dtype through the projection
    assert orthonormalize_rot6d(r6.astype(np.float32)).dtype == np.float32


# ---------------------------------------------------------------- normaliser
def _data(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(500, 3, 4)) * np.array([1.0, 10.0, 0.1, 1.0]) + np.arange(3)[:, None]
    x[:, :, 3] = 7.0  # constant feature
    return x


def test_normalizer_maps_percentiles_per_timestep_and_dimension() -> None:
    x = _data()
    norm = Normalizer.fit(x)
    np.testing.assert_allclose(norm.lo[:, :3], np.percentile(x, 2, axis=0)[:, :3])
    np.testing.assert_allclose(norm.hi[:, :3], np.percentile(x, 98, axis=0)[:, :3])
    y = norm.normalize(x)
    # ~2% of each (t, d) falls below -1 and ~2% above +1 (percentile definition, n=500)
    below = (y[:, :, :3] < -1 + 1e-6).mean(axis=0)
    assert np.all(np.abs(below - 0.02) <= 0.004)
    assert y.min() >= -CLIP and y.max() <= CLIP
    np.testing.assert_array_equal(y[:, :, 3], 0.0)  # constant feature -> 0, no division by zero


def test_normalizer_roundtrip_and_clip() -> None:
    x = _data()
    norm = Normalizer.fit(x)
    inside = np.clip(x, norm.lo, norm.hi)  # within [p2, p98] -> exactly invertible
    np.testing.assert_allclose(norm.unnormalize(norm.normalize(inside)), inside, rtol=1e-5, atol=1e-5)
    far = norm.hi + 10 * (norm.hi - norm.lo)
    np.testing.assert_allclose(norm.normalize(far[None]), CLIP)
    xt = torch.as_tensor(inside, dtype=torch.float64)
    np.testing.assert_allclose(norm.normalize_torch(xt).numpy(), norm.normalize(inside), atol=1e-6)
    np.testing.assert_allclose(norm.unnormalize_torch(norm.normalize_torch(xt)).numpy(), inside, atol=1e-9)


def test_normalizer_leaves_rotation_dims_untouched() -> None:
    x = _data() * 5
    mask = np.array([False, True, False, False])
    norm = Normalizer.fit(x, passthrough=mask)
    y = norm.normalize(x)
    np.testing.assert_allclose(y[:, :, 1], x[:, :, 1].astype(np.float32))  # not rescaled, not clipped
    assert np.abs(y[:, :, 1]).max() > CLIP
    np.testing.assert_allclose(norm.unnormalize(y)[:, :, 1], y[:, :, 1])


# ---------------------------------------------------------------- schedule + DDIM
def test_min_snr_weights_cap_the_snr_at_gamma() -> None:
    """min(SNR_t, γ) / SNR_t, SNR_t = ᾱ_t / (1 - ᾱ_t), against the formula in float64 from the raw ᾱ."""
    sched = NoiseSchedule(100)
    ab = cosine_alphas_cumprod(100)
    snr = ab / (1 - ab)
    w = sched.min_snr_weights(5.0).numpy()
    assert w.dtype == np.float32 and w.shape == (100,)
    np.testing.assert_allclose(w, np.minimum(snr, 5.0) / snr, rtol=1e-4)  # float32 1 - ᾱ near ᾱ ≈ 1
    assert w[-1] == 1.0 and w[0] < 0.01  # pure noise: weight 1; the least noisy step: SNR ≫ γ
    with pytest.raises(ValueError, match="positive"):
        sched.min_snr_weights(0.0)


def test_cosine_schedule_shape() -> None:
    ab = cosine_alphas_cumprod(100)
    assert np.all(np.diff(ab) < 0)
    assert 0.999 < ab[0] < 1.0 and ab[-1] < 1e-3
    # closed form of the cosine schedule at an interior step (no beta clipping there)
    s = 0.008
    f = lambda u: np.cos((u / 100 + s) / (1 + s) * np.pi / 2) ** 2  # noqa: E731
    np.testing.assert_allclose(ab[49], f(50) / f(0), rtol=1e-10)


@pytest.mark.parametrize("n_inf", [1, 3, 10, 100])
def test_ddim_with_oracle_noise_predictor_returns_x0(n_inf: int) -> None:
    sched = NoiseSchedule(100)
    g = torch.Generator().manual_seed(0)
    x0 = (torch.rand(4, 16, 20, generator=g) * 2.8 - 1.4).double()  # inside ±1.5
    ab = sched.alphas_cumprod

    def oracle(xt: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a = ab[t].view(-1, 1, 1)
        return (xt - a.sqrt() * x0) / (1 - a).sqrt()

    x_init = torch.randn(4, 16, 20, generator=g, dtype=torch.float64)
    out = sched.ddim_sample(oracle, x0.shape, n_inf, x_init=x_init)
    torch.testing.assert_close(out, x0, atol=1e-9, rtol=0)


def test_ddim_clips_x0_to_1p5_not_1() -> None:
    sched = NoiseSchedule(50)
    x0 = torch.full((1, 2, 3), 3.0, dtype=torch.float64)
    x0[0, 0] = 1.3
    ab = sched.alphas_cumprod

    def oracle(xt: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a = ab[t].view(-1, 1, 1)
        return (xt - a.sqrt() * x0) / (1 - a).sqrt()

    out = sched.ddim_sample(oracle, x0.shape, 5, x_init=torch.zeros_like(x0))
    torch.testing.assert_close(out[0, 0], torch.full((3,), 1.3, dtype=torch.float64))  # kept (> 1)
    torch.testing.assert_close(out[0, 1], torch.full((3,), 1.5, dtype=torch.float64))  # clipped


def test_add_noise_matches_forward_process() -> None:
    sched = NoiseSchedule(100)
    x0 = torch.ones(3, 2)
    eps = torch.full((3, 2), 2.0)
    t = torch.tensor([0, 50, 99])
    xt = sched.add_noise(x0, eps, t)
    a = sched.alphas_cumprod[t].float()[:, None]
    torch.testing.assert_close(xt, (a.sqrt() + 2 * (1 - a).sqrt()).expand(3, 2))


# ---------------------------------------------------------------- DiT
def _tiny_cfg(**kw) -> PolicyConfig:
    base = dict(d_model=32, n_layers=2, n_heads=4, objects_dim=9, lang_proj_dim=8)
    base.update(kw)
    return PolicyConfig(**base)


def _obs(cfg: PolicyConfig, b: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    obs = {
        "state": torch.randn(b, cfg.n_obs_steps, cfg.state_dim, generator=g),
        "lang": torch.randn(b, cfg.lang_dim, generator=g),
    }
    if cfg.cameras:
        h, w = cfg.image_size
        obs["images"] = torch.rand(b, cfg.n_obs_steps, len(cfg.cameras), 3, h, w, generator=g)
    return obs


@pytest.mark.parametrize("cams", [(), ("scene_left", "wrist_right")])
def test_dit_outputs_zero_at_init_and_learns(cams: tuple[str, ...]) -> None:
    torch.manual_seed(0)
    cfg = _tiny_cfg(cameras=cams, image_size=(24, 24))
    net = DiTNoisePredictor(cfg)
    x = torch.randn(5, cfg.horizon, cfg.action_dim)
    t = torch.tensor([0, 1, 10, 50, 99])
    obs = _obs(cfg, 5)
    out = net.dit(x, t, obs)
    assert out.shape == x.shape
    assert torch.count_nonzero(out) == 0  # adaLN-Zero: exactly zero
    # so ε̂ = 0 under the "eps" head, and x̂_0 = 0 (the normalised data centre) under the "x0" head
    eps_net = DiTNoisePredictor(_tiny_cfg(cameras=cams, image_size=(24, 24), parametrization="eps"))
    assert torch.count_nonzero(eps_net(x, t, obs)) == 0
    ab = net.alphas_cumprod[t].view(-1, 1, 1)
    torch.testing.assert_close(net(x, t, obs), x / (1 - ab).sqrt())
    # each block is the identity at init
    h = torch.randn(5, cfg.horizon, cfg.d_model)
    c = torch.randn(5, cfg.d_model)
    torch.testing.assert_close(net.blocks[0](h, c), h, atol=0, rtol=0)
    # and it is trainable: a few AdamW steps on a fixed target reduce the loss a lot
    target = torch.randn_like(x)
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3)
    first = None
    for _ in range(40):
        loss = torch.nn.functional.mse_loss(net(x, t, obs), target)
        first = loss.item() if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.5 * first
    assert torch.count_nonzero(net.dit(x, t, obs)) > 0


def test_x0_head_gives_x0_exactly_through_ddim() -> None:
    """With the x0 parametrisation, a DiT whose output is the true x_0 makes DDIM return x_0."""
    torch.manual_seed(0)
    cfg = _tiny_cfg()
    net = DiTNoisePredictor(cfg)
    x0 = torch.rand(3, cfg.horizon, cfg.action_dim) * 2.8 - 1.4
    net.core = lambda x, t, c: x0  # type: ignore[method-assign]  # oracle DiT output
    sched = NoiseSchedule(cfg.num_train_steps)
    cond = torch.zeros(3, cfg.d_model)
    out = sched.ddim_sample(lambda x, t: net.forward_with_cond(x, t, cond), x0.shape, 10,
                            generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(out, x0, atol=1e-5, rtol=0)


def test_dit_depends_on_observation_and_step() -> None:
    torch.manual_seed(1)
    cfg = _tiny_cfg()
    net = DiTNoisePredictor(cfg)
    for p in net.parameters():  # leave the zero init so the conditioning paths are live
        torch.nn.init.normal_(p, std=0.1)
    x = torch.randn(2, cfg.horizon, cfg.action_dim)
    obs = _obs(cfg, 2)
    base = net.dit(x, torch.tensor([3, 3]), obs)
    assert (net.dit(x, torch.tensor([40, 40]), obs) - base).abs().max() > 1e-4
    obs2 = dict(obs, lang=obs["lang"] + 1.0)
    assert (net.dit(x, torch.tensor([3, 3]), obs2) - base).abs().max() > 1e-4
    obs3 = dict(obs, state=obs["state"] + 1.0)
    assert (net.dit(x, torch.tensor([3, 3]), obs3) - base).abs().max() > 1e-4



@pytest.mark.parametrize("mode", ["concat", "add"])
def test_dit_depends_on_the_instruction_in_either_conditioning(mode: str) -> None:
    torch.manual_seed(2)
    cfg = _tiny_cfg(lang_conditioning=mode)
    net = DiTNoisePredictor(cfg)
    assert (net.obs_encoder.lang is not None) == (mode == "concat")
    assert (net.obs_encoder.lang_emb is not None) == (mode == "add")
    obs = _obs(cfg, 2)
    other = dict(obs, lang=torch.roll(obs["lang"], 1, dims=-1))
    # the instruction moves the conditioning vector from the start (only the adaLN layers start at zero)
    gap = (net.condition(other) - net.condition(obs)).norm(dim=-1)
    assert (gap > 1e-3).all()


def test_an_unknown_lang_conditioning_is_refused() -> None:
    with pytest.raises(ValueError, match="lang_conditioning"):
        PolicyConfig(lang_conditioning="film")

# ---------------------------------------------------------------- EMA
def test_ema_update_rule() -> None:
    lin = torch.nn.Linear(2, 2)
    ema = EMA(lin, max_decay=0.9)
    before = ema.model.weight.clone()
    with torch.no_grad():
        lin.weight.add_(1.0)
    d = ema.decay()
    assert d == pytest.approx(0.1)  # warm-up: (1+0)/(10+0)
    ema.update(lin)
    torch.testing.assert_close(ema.model.weight, d * before + (1 - d) * lin.weight)
    for _ in range(1000):
        ema.update(lin)
    assert ema.decay() == 0.9
    torch.testing.assert_close(ema.model.weight, lin.weight, atol=1e-6, rtol=0)


# ---------------------------------------------------------------- checkpoint
def _ckpt() -> Checkpoint:
    cfg = _tiny_cfg()
    torch.manual_seed(2)
    net = DiTNoisePredictor(cfg)
    rng = np.random.default_rng(3)
    norms = {
        src: SourceNormalizers(
            action=Normalizer.fit(rng.normal(size=(50, cfg.horizon, cfg.action_dim)) * (i + 1)),
            state=Normalizer.fit(rng.normal(size=(50, cfg.n_obs_steps, cfg.state_dim)) + i),
        )
        for i, src in enumerate(["task_b", "task.a"])
    }
    return Checkpoint(
        config=cfg,
        model_state=net.state_dict(),
        normalizers=norms,
        instr_source={"do b": "task_b", "do a": "task.a"},
        lang_cache={"do b": rng.normal(size=384).astype(np.float32), "do a": np.ones(384, np.float32)},
        info={"steps": 7},
    )


def test_checkpoint_roundtrip(tmp_path) -> None:
    ck = _ckpt()
    p = save_checkpoint(ck, tmp_path / "m.safetensors")
    back = load_checkpoint(p)
    assert back.config == ck.config and back.info == ck.info and back.instr_source == ck.instr_source
    assert back.model_state.keys() == ck.model_state.keys()
    for k, v in ck.model_state.items():
        torch.testing.assert_close(back.model_state[k], v, atol=0, rtol=0)
    for s, n in ck.normalizers.items():
        np.testing.assert_array_equal(back.normalizers[s].action.lo, n.action.lo)
        np.testing.assert_array_equal(back.normalizers[s].state.hi, n.state.hi)
    for s, v in ck.lang_cache.items():
        np.testing.assert_array_equal(back.lang_cache[s], v)
    DiTNoisePredictor(back.config).load_state_dict(back.model_state, strict=True)
    assert [f.name for f in tmp_path.iterdir()] == ["m.safetensors"]  # no temp file left behind


def test_checkpoint_rejects_foreign_and_newer_files(tmp_path) -> None:
    from safetensors.torch import save_file

    bad = tmp_path / "x.safetensors"
    save_file({"a": torch.zeros(1)}, str(bad), metadata={"format": "other"})
    with pytest.raises(ValueError, match="not an lbmstats_policy checkpoint"):
        load_checkpoint(bad)
    save_file({"a": torch.zeros(1)}, str(bad), metadata={"format": "lbmstats_policy", "version": "99"})
    with pytest.raises(ValueError, match="version 99 is not supported"):
        load_checkpoint(bad)
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\x80\x04pickle-ish")
    with pytest.raises(ValueError, match="not a safetensors checkpoint"):
        load_checkpoint(junk)
    with pytest.raises(ValueError, match="not found"):
        load_checkpoint(tmp_path / "nope.safetensors")


def test_loss_curve_of_a_long_run_is_binned_into_a_png(tmp_path) -> None:
    """More steps than altair embeds by default (5000 rows): the curve is binned, not an error."""
    from lbmstats_policy.plot import loss_curve_png

    losses = np.exp(-np.linspace(0, 5, 12000)) + 0.01
    png = loss_curve_png(losses, tmp_path / "long.loss.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_clip_image_encoder_from_a_local_directory(tmp_path) -> None:
    """image_encoder="clip": a (tiny, random) CLIP vision tower saved locally loads offline, the DiT
    still outputs zero at init, gradients reach the tower (trained end to end), and a checkpoint
    round trip restores its weights.  Real ViT-B/16 weights are the same code path, only larger."""
    transformers = pytest.importorskip("transformers")
    vc = transformers.CLIPVisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                                       num_attention_heads=2, image_size=32, patch_size=16)
    transformers.CLIPVisionModel(vc).save_pretrained(tmp_path / "clip")
    cfg = _tiny_cfg(cameras=("scene_left",), image_size=(24, 24), image_encoder="clip",
                    clip_path=str(tmp_path / "clip"))
    torch.manual_seed(0)
    net = DiTNoisePredictor(cfg)
    x, t, obs = torch.randn(3, cfg.horizon, cfg.action_dim), torch.tensor([1, 20, 90]), _obs(cfg, 3)
    assert torch.count_nonzero(net.dit(x, t, obs)) == 0
    for p in net.parameters():  # leave the zero init so that gradients flow back to the images
        torch.nn.init.normal_(p, std=0.05)
    net.dit(x, t, obs).pow(2).mean().backward()
    grads = [p.grad for p in net.obs_encoder.image.clip.parameters() if p.grad is not None]
    assert grads and max(float(g.abs().max()) for g in grads) > 0
    ck = Checkpoint(config=cfg, model_state=net.state_dict(), normalizers={}, instr_source={}, lang_cache={},
                    info={})
    back = load_checkpoint(save_checkpoint(ck, tmp_path / "clip_policy.safetensors"))
    net2 = DiTNoisePredictor(back.config)
    net2.load_state_dict(back.model_state, strict=True)
    with torch.no_grad():
        torch.testing.assert_close(net2.dit(x, t, obs), net.dit(x, t, obs))
