"""Resumable training: an interrupted run continued from its state file ends with the same weights
as an uninterrupted one; a state file of another run is refused; old task versions are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lbmstats_policy.checkpoint import load_checkpoint, save_checkpoint
from lbmstats_policy.config import PolicyConfig
from lbmstats_policy.synthetic import reach_dataset
from lbmstats_policy.train import TrainConfig, train


class _Stop(Exception):
    pass


def _cfg() -> PolicyConfig:
    return PolicyConfig(d_model=32, n_layers=2, n_heads=4, use_language=False, num_train_steps=20)


def _tcfg(**kw) -> TrainConfig:
    return TrainConfig(steps=30, batch_size=8, warmup_steps=5, seed=3, threads=1, low_motion_filter=False, **kw)


def test_interrupted_run_resumes_to_the_same_weights(tmp_path) -> None:
    eps = reach_dataset(n=6, seed=1)
    whole = train(eps, _cfg(), _tcfg())
    state = tmp_path / "m.safetensors.train-state"

    def stop_at_17(step: int, loss: float) -> None:
        if step == 17:
            raise _Stop

    with pytest.raises(_Stop):
        train(eps, _cfg(), _tcfg(), progress=stop_at_17, state_path=state, state_every=5)
    assert state.exists()  # written at step 15
    resumed = train(eps, _cfg(), _tcfg(), state_path=state, state_every=5)
    assert len(resumed.losses) == 30 and resumed.resumed_from == 15
    np.testing.assert_allclose(resumed.losses, whole.losses, rtol=0, atol=0)
    for k, v in whole.checkpoint.model_state.items():
        torch.testing.assert_close(resumed.checkpoint.model_state[k], v, rtol=0, atol=0)
    for k, v in whole.raw_state.items():
        torch.testing.assert_close(resumed.raw_state[k], v, rtol=0, atol=0)


def test_state_of_another_run_is_refused(tmp_path) -> None:
    eps = reach_dataset(n=6, seed=1)
    state = tmp_path / "s"

    def stop(step: int, loss: float) -> None:
        if step == 12:
            raise _Stop

    with pytest.raises(_Stop):
        train(eps, _cfg(), _tcfg(), progress=stop, state_path=state, state_every=5)
    with pytest.raises(ValueError, match="training state of a different run"):
        train(eps, _cfg(), _tcfg(lr=5e-4), state_path=state, state_every=5)
    with pytest.raises(ValueError, match="training state of a different run"):
        train(reach_dataset(n=5, seed=1), _cfg(), _tcfg(), state_path=state, state_every=5)
    state.write_bytes(b"not a state")
    with pytest.raises(ValueError, match="not a training-state file"):
        train(eps, _cfg(), _tcfg(), state_path=state, state_every=5)


def test_checkpoint_of_an_older_task_version_is_refused_in_one_line(tmp_path) -> None:
    from lbmstats_sim.tasks import TASK_VERSION

    res = train(reach_dataset(n=4, seed=1), _cfg(), TrainConfig(steps=2, batch_size=4, threads=1, warmup_steps=1,
                                                                 low_motion_filter=False))
    assert res.checkpoint.info["task_version"] == TASK_VERSION
    p = save_checkpoint(res.checkpoint, tmp_path / "ok.safetensors")
    assert load_checkpoint(p).info["task_version"] == TASK_VERSION
    res.checkpoint.info["task_version"] = TASK_VERSION - 1
    old = save_checkpoint(res.checkpoint, tmp_path / "old.safetensors")
    with pytest.raises(ValueError) as exc:
        load_checkpoint(old)
    msg = str(exc.value)
    assert "\n" not in msg and "old.safetensors" in msg and f"task version {TASK_VERSION - 1}" in msg
    assert "retrain" in msg


def test_campaign_identity_of_a_checkpoint_is_its_content(tmp_path) -> None:
    """The factory's repr (which the campaign's chunk keys hash) changes with the file's bytes, so
    a resumed evaluation never reuses rollouts of an older checkpoint written to the same path."""
    from lbmstats_policy.receding_horizon import CheckpointPolicyFactory

    res = train(reach_dataset(n=4, seed=1), _cfg(), TrainConfig(steps=2, batch_size=4, threads=1, warmup_steps=1,
                                                                 low_motion_filter=False))
    p = save_checkpoint(res.checkpoint, tmp_path / "m.safetensors")
    first = repr(CheckpointPolicyFactory(str(p)))
    assert first == repr(CheckpointPolicyFactory(str(p)))
    res.checkpoint.info["steps"] = 3
    save_checkpoint(res.checkpoint, p)
    assert repr(CheckpointPolicyFactory(str(p))) != first
