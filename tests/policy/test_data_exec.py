"""Windows, low-motion filter, per-source normalisation, balanced sampling, receding-horizon chunk indexing, training."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from lbmstats.action_observation import matrix_to_rot6d, rot6d_to_matrix
from lbmstats_policy.checkpoint import SourceNormalizers, load_checkpoint, save_checkpoint
from lbmstats_policy.config import PolicyConfig
from lbmstats_policy.data import BalancedSampler, build_source, episode_state, first_motion_index
from lbmstats_policy.normalizer import Normalizer
from lbmstats_policy.receding_horizon import CheckpointPolicyFactory, DiffusionPolicy
from lbmstats_policy.rotations import axis_angle_to_matrix
from lbmstats_policy.synthetic import INSTRUCTIONS, proprio_of, reach_dataset, reach_episode
from lbmstats_policy.text import TextEncoder
from lbmstats_policy.train import TrainConfig, train


def _fake_text(seed: int = 0) -> TextEncoder:
    """Pre-filled embedding cache (the MiniLM itself is exercised in the slow tests)."""
    rng = np.random.default_rng(seed)
    return TextEncoder({s: rng.normal(size=384).astype(np.float32) for s in INSTRUCTIONS.values()})


# ---------------------------------------------------------------- low-motion filter
def test_first_motion_index_translation_and_rotation() -> None:
    left = np.array([0.4, 0.1, 0.2])
    right = np.array([0.4, -0.3, 0.2])
    # left gripper moves 1.1 cm/step in x: first beyond 5 cm at step 5 (4.4 cm at step 4)
    p = np.stack([proprio_of(left + [0.011 * t, 0, 0], right) for t in range(10)])
    assert first_motion_index(p) == 5
    # right gripper rotates 4 deg/step about an oblique axis: 15 deg first reached at step 4
    p = np.stack([proprio_of(left, right) for _ in range(10)])
    for t in range(10):
        p[t, 12:18] = matrix_to_rot6d(axis_angle_to_matrix([1, 2, 3], np.radians(4.0 * t)))
    assert first_motion_index(p) == 4
    assert first_motion_index(np.stack([proprio_of(left, right)] * 6)) == 6  # never moves


def test_windows_padding_and_filter() -> None:
    ep = reach_episode("reach_0", seed=3, steps=40, idle=6)
    k = first_motion_index(ep.obs["proprio"])
    assert k == 6 + 3  # 6 idle steps, then 2 cm/step: 5 cm after 3 more (observation lags the action)
    # wide fixed normalisers (no clipping) so that windows can be read back exactly
    wide = lambda t, d: Normalizer(lo=np.full((t, d), -10.0), hi=np.full((t, d), 10.0),  # noqa: E731
                                   passthrough=np.zeros(d, bool))
    norms = SourceNormalizers(action=wide(16, 20), state=wide(2, 49))
    src = build_source("s", [ep], horizon=16, n_obs_steps=2, use_objects=True, low_motion_filter=True,
                       normalizers=norms)
    assert len(src) == 40 - k
    raw_state = src.normalizers.state.unnormalize(src.state)
    raw_act = src.normalizers.action.unnormalize(src.action)
    st = episode_state(ep, True)
    inside = lambda a, b: np.allclose(a, b, atol=1e-5)  # noqa: E731
    # the first sample is t = k: obs window (k-1, k), chunk a_k .. a_{k+15}
    assert inside(raw_state[0, :, :3], st[[k - 1, k], :3])
    assert inside(raw_act[0, :, :3], ep.actions[k : k + 16, :3])
    # the last sample: chunk padded with the last action (hold still)
    assert inside(raw_act[-1, :, :3], np.repeat(ep.actions[-1:, :3], 16, axis=0))
    nofilt = build_source("s", [ep], horizon=16, n_obs_steps=2, use_objects=True, low_motion_filter=False,
                          normalizers=norms)
    assert len(nofilt) == 40
    first = nofilt.normalizers.state.unnormalize(nofilt.state[:1])[0]
    assert inside(first[0], first[1])  # t = 0: the first observation is repeated


# ---------------------------------------------------------------- per-source normalisation
def test_batch_from_two_sources_uses_each_sources_own_normalizer() -> None:
    a = reach_dataset(("reach_0",), n=10, seed=1)
    b = reach_dataset(("reach_1",), n=10, seed=2)
    for e in b:  # source b lives on a very different scale (e.g. another station's calibration)
        e.obs["proprio"][:, :3] *= 100.0
        e.actions[:, :3] *= 100.0
    kw = dict(horizon=16, n_obs_steps=2, use_objects=True, low_motion_filter=False)
    sa, sb = build_source("a", a, **kw), build_source("b", b, **kw)
    batch = BalancedSampler([sa, sb], None, seed=0).sample(256)
    raw = {0: (a, sa), 1: (b, sb)}
    assert set(batch["source"]) == {0, 1}
    for i in range(len(batch["source"])):
        eps, src = raw[int(batch["source"][i])]
        other = sb if src is sa else sa
        x = src.normalizers.action.unnormalize(batch["action"][i][None])[0]
        # de-normalised with its own source, the sample is a real chunk of that source ...
        assert np.any(np.all(np.abs(src.normalizers.action.unnormalize(src.action) - x).reshape(len(src), -1)
                             < 1e-4, axis=1))
        # ... and with the other source's parameters it would not be
        y = other.normalizers.action.unnormalize(batch["action"][i][None])[0]
        assert np.abs(y[:, :3] - x[:, :3]).max() > 0.1
    # both sources fill the normalised range; a pooled normaliser would squash source a to ~-1
    for k in (0, 1):
        sel = batch["action"][batch["source"] == k][:, :, 0]
        assert sel.min() < -0.5 and sel.max() > 0.5
    pooled = build_source("ab", a + b, **kw)
    assert np.ptp(pooled.normalizers.action.normalize(sa.normalizers.action.unnormalize(sa.action))[:, :, 0]) < 0.2


def test_balanced_sampler_weights() -> None:
    kw = dict(horizon=16, n_obs_steps=2, use_objects=False, low_motion_filter=False)
    sa = build_source("a", reach_dataset(("reach_0",), n=2, seed=1), **kw)
    sb = build_source("b", reach_dataset(("reach_1",), n=8, seed=2), **kw)
    batch = BalancedSampler([sa, sb], {"a": 3.0, "b": 1.0}, seed=5).sample(4000)
    frac = np.mean(batch["source"] == 0)
    assert abs(frac - 0.75) < 4 * np.sqrt(0.75 * 0.25 / 4000)  # 4 binomial SDs
    with pytest.raises(ValueError, match="weights"):
        BalancedSampler([sa], {"a": -1.0}, seed=0)


# ---------------------------------------------------------------- receding-horizon control
def _tiny_cfg(**kw) -> PolicyConfig:
    base = dict(d_model=32, n_layers=2, n_heads=4, objects_dim=20, lang_proj_dim=8)
    base.update(kw)
    return PolicyConfig(**base)


def _trained(steps: int, tasks=("reach_0",), seed: int = 0, **kw):
    eps = reach_dataset(tasks, n=16, seed=seed)
    tcfg = TrainConfig(steps=steps, batch_size=32, lr=1e-3, warmup_steps=20, seed=seed, threads=1,
                       low_motion_filter=False)
    return eps, train(eps, _tiny_cfg(**kw), tcfg, text=_fake_text())


def test_receding_horizon_chunk_indexing_on_a_scripted_chunk() -> None:
    _, res = _trained(steps=1)
    pol = DiffusionPolicy(res.checkpoint, text=_fake_text())
    windows = []

    def scripted(window):
        windows.append([int(f["state"][28]) for f in window])  # step counter smuggled into proprio
        base = 100.0 * len(windows)
        return np.tile((base + np.arange(16, dtype=np.float32))[:, None], (1, 20))

    pol.predict_chunk = scripted  # type: ignore[method-assign]
    pol.reset(INSTRUCTIONS["reach_0"], seed=0)
    out = []
    for t in range(20):
        p = proprio_of(np.zeros(3), np.zeros(3), (0.0, float(t)))
        out.append(pol.act({"proprio": p, "objects": np.zeros(20, np.float32), "instruction": "x"})[0])
    # chunk step 0 runs at the planning step; 8 steps are executed, then a replan
    assert out == [100 + k for k in range(8)] + [200 + k for k in range(8)] + [300 + k for k in range(4)]
    assert windows == [[0, 0], [7, 8], [15, 16]]  # obs (t-1, t); at t = 0 the first obs is repeated
    pol.reset("again", seed=1)
    assert not pol.queue and not pol.history


def test_receding_horizon_real_chunk_valid_and_seeded() -> None:
    eps, res = _trained(steps=5)
    pol = DiffusionPolicy(res.checkpoint, text=_fake_text())
    obs = {"proprio": eps[0].obs["proprio"][0], "objects": eps[0].obs["objects"][0]}

    def run(seed: int) -> np.ndarray:
        pol.reset(INSTRUCTIONS["reach_0"], seed=seed)
        return np.stack([pol.act(obs) for _ in range(3)])

    a, b, c = run(7), run(7), run(8)
    assert a.shape == (3, 20) and a.dtype == np.float32 and np.isfinite(a).all()
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0
    m = rot6d_to_matrix(a[:, 3:9])
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="expects"):
        pol.act({"proprio": np.zeros(29, np.float32), "objects": np.zeros(10, np.float32)})


# ---------------------------------------------------------------- training
def test_training_reduces_loss_learns_denoiser_and_roundtrips(tmp_path) -> None:
    from lbmstats_policy.data import build_source
    from lbmstats_policy.model import DiTNoisePredictor
    from lbmstats_policy.schedule import NoiseSchedule

    eps, res = _trained(steps=300)
    losses = np.array(res.losses)
    assert losses[-30:].mean() < 0.5 * losses[:30].mean()
    # the trained denoiser explains most of the action variance at a mid noise level (k = 50,
    # ᾱ ≈ 0.48): fraction of variance unexplained < 0.3 (an untrained x0 head gives exactly 1)
    ck = res.checkpoint
    src = build_source("reach_0", eps, horizon=16, n_obs_steps=2, use_objects=True, low_motion_filter=False,
                       normalizers=ck.normalizers["reach_0"])
    net = DiTNoisePredictor(ck.config)
    net.load_state_dict(ck.model_state)
    g = torch.Generator().manual_seed(0)
    x0 = torch.as_tensor(src.action)
    lang = torch.as_tensor(ck.lang_cache[INSTRUCTIONS["reach_0"]]).expand(len(x0), -1)
    k = torch.full((len(x0),), 50)
    xt = NoiseSchedule(100).add_noise(x0, torch.randn(x0.shape, generator=g), k)
    with torch.no_grad():
        f = net.dit(xt, k, {"state": torch.as_tensor(src.state), "lang": lang})
    moving = x0.std(dim=0) > 0.1  # the left arm's xyz dims (the rest is constant)
    fvu = ((f - x0)[:, moving] ** 2).mean() / (x0[:, moving] - x0[:, moving].mean(0)).pow(2).mean()
    assert fvu < 0.3, float(fvu)
    # save -> pickled factory -> policy runs and gives valid actions
    path = save_checkpoint(ck, tmp_path / "p.safetensors")
    pol = pickle.loads(pickle.dumps(CheckpointPolicyFactory(str(path))))()
    pol.reset(INSTRUCTIONS["reach_0"], seed=0)
    a = pol.act({"proprio": eps[0].obs["proprio"][0], "objects": eps[0].obs["objects"][0]})
    assert a.shape == (20,) and np.isfinite(a).all()
    back = load_checkpoint(path)
    assert back.info["steps"] == 300 and back.instr_source == {INSTRUCTIONS["reach_0"]: "reach_0"}


def test_source_of_unknown_instruction_is_the_nearest_known_one() -> None:
    eps = reach_dataset(("reach_0", "reach_1"), n=4, seed=0)
    text = _fake_text()
    res = train(eps, _tiny_cfg(), TrainConfig(steps=1, batch_size=8, threads=1, low_motion_filter=False), text=text)
    ck = res.checkpoint
    assert sorted(ck.normalizers) == ["reach_0", "reach_1"]
    # a paraphrase whose embedding is close to reach_1's instruction
    para = "go to the blue one"
    text.cache[para] = text.cache[INSTRUCTIONS["reach_1"]] + 0.05
    pol = DiffusionPolicy(ck, text=text)
    pol.reset(para, seed=0)
    assert pol.source == "reach_1"
    pol.reset(INSTRUCTIONS["reach_0"], seed=0)
    assert pol.source == "reach_0"
    assert DiffusionPolicy(ck, text=text, source="reach_1").source == "reach_1"
    with pytest.raises(ValueError, match="not in the checkpoint"):
        DiffusionPolicy(ck, text=text, source="nope")


def test_factories_sharing_an_encoder_embed_each_instruction_once(tmp_path) -> None:
    """`eval` of several checkpoints: MiniLM runs once per new instruction, not once per checkpoint."""
    calls: list[list[str]] = []

    class FakeModel:
        def encode(self, texts, **kw):  # noqa: ANN001, ANN003
            calls.append(list(texts))
            return np.ones((len(texts), 384), np.float32)

    class CountingText(TextEncoder):
        def _load(self):  # noqa: ANN202
            return FakeModel()

    paths = []
    for seed in (0, 1):
        _, res = _trained(steps=1, seed=seed)
        paths.append(str(save_checkpoint(res.checkpoint, tmp_path / f"p{seed}.safetensors")))
    shared = CountingText({INSTRUCTIONS["reach_0"]: np.zeros(384, np.float32)})  # a stale shared entry
    new = ["a paraphrase no checkpoint has seen", INSTRUCTIONS["reach_0"]]
    facs = [CheckpointPolicyFactory(p).with_instructions(new, text=shared) for p in paths]
    assert calls == [["a paraphrase no checkpoint has seen"]]  # the known instruction came from the cache
    assert all(set(new) <= set(f.lang) for f in facs)
    for f, p in zip(facs, paths):  # each checkpoint keeps its own embedding of its own instruction
        np.testing.assert_array_equal(f.lang[INSTRUCTIONS["reach_0"]], load_checkpoint(p).lang_cache[INSTRUCTIONS["reach_0"]])


def test_station_normalizer_pools_sources_and_maps_one_number_to_one_value() -> None:
    from lbmstats_policy.data import cut_windows, fit_normalizers
    from lbmstats_policy.train import prepare_sources

    cfg = _tiny_cfg()
    by = {"reach_0": reach_dataset(("reach_0",), n=4, seed=1), "reach_1": reach_dataset(("reach_1",), n=4, seed=2)}
    tcfg = TrainConfig(low_motion_filter=False)
    per = prepare_sources(by, cfg, tcfg)
    sta = prepare_sources(by, cfg, tcfg, mode="station")
    assert sta[0].normalizers is sta[1].normalizers
    kw = dict(horizon=cfg.horizon, n_obs_steps=cfg.n_obs_steps, use_objects=True, low_motion_filter=False)
    pooled = fit_normalizers([cut_windows(n, e, **kw) for n, e in by.items()])
    np.testing.assert_array_equal(sta[0].normalizers.state.lo, pooled.state.lo)
    np.testing.assert_array_equal(sta[0].normalizers.action.hi, pooled.action.hi)
    assert not np.array_equal(per[0].normalizers.action.lo, per[1].normalizers.action.lo)
    # one raw position, two sources: one normalised value under the station normaliser
    x = np.full((1, cfg.horizon, 20), 0.45, np.float32)
    np.testing.assert_array_equal(sta[0].normalizers.action.normalize(x), sta[1].normalizers.action.normalize(x))
    assert np.abs(per[0].normalizers.action.normalize(x) - per[1].normalizers.action.normalize(x)).max() > 1e-3
    # rot6d dims and presence bits pass through (objects slot: xyz, rot6d, present)
    st_mask = sta[0].normalizers.state.passthrough
    assert st_mask[29 + 3:29 + 10].all() and not st_mask[29:29 + 3].any()


def test_a_finetune_is_told_when_the_inherited_normaliser_clips_its_data() -> None:
    """Station mode keeps the init's normaliser; data beyond its range are clipped at ±1.5, which
    the finetune cannot see through: prepare_sources warns, naming the dimensions and shares."""
    import warnings

    from lbmstats_policy.data import cut_windows, fit_normalizers
    from lbmstats_policy.train import clipped_dims, prepare_sources

    cfg = _tiny_cfg()
    tcfg = TrainConfig(low_motion_filter=False)
    kw = dict(horizon=cfg.horizon, n_obs_steps=cfg.n_obs_steps, use_objects=True, low_motion_filter=False)
    eps = reach_dataset(("reach_0",), n=4, seed=1)
    w = cut_windows("reach_0", eps, **kw)
    own = fit_normalizers([w])
    assert clipped_dims(w, own) == {"state": [], "action": []}  # its own normaliser clips 2 % at most
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        prepare_sources({"reach_0": eps}, cfg, tcfg, mode="station", station=own)  # no warning
    # an init whose range of state dimension 0 is a tenth of this data's, centred on its middle
    lo, hi = own.state.lo.copy(), own.state.hi.copy()
    mid, half = (lo[:, 0] + hi[:, 0]) / 2, (hi[:, 0] - lo[:, 0]) / 20
    lo[:, 0], hi[:, 0] = mid - half, mid + half
    narrow = SourceNormalizers(action=own.action, state=Normalizer(lo, hi, own.state.passthrough))
    got = clipped_dims(w, narrow)
    assert [d for d, _ in got["state"]] == [0] and got["action"] == []
    y = np.abs(2 * (w.state[..., 0] - lo[:, 0]) / (hi[:, 0] - lo[:, 0]) - 1)
    assert got["state"][0][1] == pytest.approx(float((y > 1.5).mean()))
    with pytest.warns(UserWarning, match=r"1 state dimension\(s\) lie outside the init's station normaliser"):
        prepare_sources({"reach_0": eps}, cfg, tcfg, mode="station", station=narrow)


def _slot_windows(name: str, slots: dict[int, np.ndarray], n: int, n_slots: int = 4):
    """Raw windows (n samples, 2 observation steps) of a proprio of zeros and `n_slots` object slots;
    slot i is present at the (sample, step)s where slots[i] (n, 2, 3) is not NaN, with that xyz, and
    zero-padded elsewhere. An (n, 3) array means the same position at both steps."""
    from lbmstats.action_observation import PROPRIO_DIM, SLOT_DIM, SLOT_PRESENT
    from lbmstats_policy.data import SourceWindows

    state = np.zeros((n, 2, PROPRIO_DIM + n_slots * SLOT_DIM), np.float32)
    for i, xyz in slots.items():
        xyz = np.broadcast_to(xyz[:, None, :], (n, 2, 3)) if xyz.ndim == 2 else xyz
        here = ~np.isnan(xyz[..., 0])  # (n, 2)
        base = PROPRIO_DIM + i * SLOT_DIM
        state[..., base:base + 3] = np.where(here[..., None], np.nan_to_num(xyz), 0.0)
        state[..., base + 3] = state[..., base + 7] = here  # a valid rot6d: columns (1, 0, 0), (0, 1, 0)
        state[..., base + SLOT_PRESENT] = here
    action = np.random.default_rng(0).normal(size=(n, 4, 20)).astype(np.float32)
    return SourceWindows(name=name, state=state, action=action, lang_idx=np.zeros(n, int), frame_idx=np.zeros(n, int),
                         frames=None, instructions=["x"], n_episodes=1)


def test_workspace_normalizer_fits_object_positions_on_present_objects_pooled_over_slots() -> None:
    """'workspace': every slot's x, y, z share one range per axis, the 2nd-98th percentiles of that
    coordinate over the present objects of all slots (np.percentile on the masked values); the
    zero padding of absent slots does not enter, as it does per slot under 'station'."""
    from lbmstats.action_observation import PROPRIO_DIM, SLOT_DIM
    from lbmstats_policy.data import fit_normalizers

    rng = np.random.default_rng(3)
    n = 400
    mug = rng.uniform([0.38, -0.2, 0.04], [0.57, 0.2, 0.16], size=(n, 3))
    mug[n // 2:] = np.nan  # the mug's scene is half of the data; the other half has the apple
    apple = rng.uniform([0.30, -0.4, 0.02], [0.62, 0.1, 0.10], size=(n, 3))
    apple[:n // 2] = np.nan
    # the two observation steps differ: at step 1 the mug has moved by 0.1 m in x and the apple is
    # absent from a further quarter of the samples, so a fit that mixed the steps would be caught
    mug2 = np.stack([mug, mug + [0.1, 0.0, 0.0]], axis=1)
    apple2 = np.stack([apple, apple], axis=1)
    apple2[n // 2:3 * n // 4, 1] = np.nan
    w = _slot_windows("pooled", {0: mug2, 2: apple2}, n)
    sta = fit_normalizers([w]).state
    ws = fit_normalizers([w], pooled_objects=True).state
    mug_x = PROPRIO_DIM + 0
    assert sta.lo[0, mug_x] == pytest.approx(0.0)  # per slot: the padding's zeros widen the mug's range
    for step in range(2):
        present = [mug2[:, step][~np.isnan(mug2[:, step, 0])], apple2[:, step][~np.isnan(apple2[:, step, 0])]]
        both = np.concatenate(present)  # every present object's xyz at this step
        for axis in range(3):
            lo, hi = np.percentile(both[:, axis], [2, 98])
            for slot in range(4):  # absent everywhere (slots 1, 3) included: the same place, the same number
                col = PROPRIO_DIM + slot * SLOT_DIM + axis
                assert ws.lo[step, col] == pytest.approx(lo) and ws.hi[step, col] == pytest.approx(hi)
    assert ws.hi[1, mug_x] > ws.hi[0, mug_x] + 0.02  # the steps were fitted apart
    # one raw position in two slots: one normalised value
    x = np.zeros((1, 2, w.state.shape[2]), np.float32)
    x[..., PROPRIO_DIM:PROPRIO_DIM + 3] = x[..., PROPRIO_DIM + 3 * SLOT_DIM:PROPRIO_DIM + 3 * SLOT_DIM + 3] = 0.5
    y = ws.normalize(x)
    np.testing.assert_array_equal(y[..., PROPRIO_DIM:PROPRIO_DIM + 3],
                                  y[..., PROPRIO_DIM + 3 * SLOT_DIM:PROPRIO_DIM + 3 * SLOT_DIM + 3])
    # proprio, rot6d, presence and actions are fitted as under 'station'
    keep = np.ones(w.state.shape[2], bool)
    for slot in range(4):
        keep[PROPRIO_DIM + slot * SLOT_DIM:PROPRIO_DIM + slot * SLOT_DIM + 3] = False
    np.testing.assert_array_equal(ws.lo[:, keep], sta.lo[:, keep])
    np.testing.assert_array_equal(fit_normalizers([w], pooled_objects=True).action.hi, fit_normalizers([w]).action.hi)


def test_workspace_mode_is_inherited_by_a_finetune_and_constant_padding_is_not_reported_clipped() -> None:
    from lbmstats_policy.checkpoint import Checkpoint
    from lbmstats_policy.data import fit_normalizers
    from lbmstats_policy.train import clipped_dims, normalizer_mode

    init = Checkpoint(config=_tiny_cfg(), model_state={}, normalizers={}, info={"normalizer": "workspace"})
    assert normalizer_mode(TrainConfig(), init) == "workspace"
    with pytest.raises(ValueError, match="uses the workspace normaliser"):
        normalizer_mode(TrainConfig(normalizer="station"), init)
    rng = np.random.default_rng(4)
    pre = _slot_windows("pre", {0: rng.uniform([0.4, -0.2, 0.0], [0.6, 0.2, 0.1], size=(200, 3))}, 200)
    # the finetune's scene has slot 1 only: slot 0 is absent (zeros, mapped beyond ±1.5 by the x range)
    target = _slot_windows("target", {1: rng.uniform([0.45, -0.1, 0.0], [0.55, 0.1, 0.1], size=(200, 3))}, 200)
    norms = fit_normalizers([pre], pooled_objects=True)
    assert norms.state.clipped(target.state).any()  # the padding is clipped ...
    assert clipped_dims(target, norms)["state"] == []  # ... but the object is absent: nothing to tell apart
    # a present object at one fixed place beyond the range is reported (constant, but present)
    from lbmstats.action_observation import PROPRIO_DIM, SLOT_DIM

    fixed = _slot_windows("fixed", {1: np.tile([0.9, 0.0, 0.05], (200, 1))}, 200)
    assert [d for d, _ in clipped_dims(fixed, norms)["state"]] == [PROPRIO_DIM + SLOT_DIM]
