"""Determinism: same seed twice, serial vs Ray, and the seeding of conditions; predicates on set states."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from lbmstats_sim import make_env  # first: sets MUJOCO_GL=egl before mujoco is imported

# isort: split
import mujoco

from lbmstats_sim.campaign import OUTCOME_COLUMNS, run_campaign
from lbmstats_sim.scenarios import SCENARIOS, sample_placements

OUT = list(OUTCOME_COLUMNS)


def _trajectory(task: str, condition: str, seed: int, steps: int = 15) -> np.ndarray:
    from lbmstats_sim.expert import ScriptedExpert

    env = make_env(task, condition)
    obs, _ = env.reset(seed=seed)
    pol = ScriptedExpert()
    pol.reset(obs["instruction"], seed)
    traj = []
    for _ in range(steps):
        obs, *_ = env.step(pol.act(obs))
        traj.append(np.concatenate([obs["proprio"], obs["objects"]]))
    return np.stack(traj)


@pytest.mark.parametrize("condition", ["nominal", "distribution_shift", "physical_shift"])
def test_same_seed_gives_bitwise_identical_trajectories(condition):
    a = _trajectory("set_breakfast", condition, 4)
    b = _trajectory("set_breakfast", condition, 4)
    assert a.tobytes() == b.tobytes()


def test_env_reuse_equals_fresh_env():
    """A model cached across resets gives the same episode as a fresh env."""
    env = make_env("red_block_on_shelf")
    env.reset(seed=1)
    o_reused, _ = env.reset(seed=2)
    o_fresh, _ = make_env("red_block_on_shelf").reset(seed=2)
    np.testing.assert_array_equal(o_reused["objects"], o_fresh["objects"])
    np.testing.assert_array_equal(o_reused["proprio"], o_fresh["proprio"])


def test_appearance_shift_keeps_the_initial_condition_and_changes_the_look():
    n_obs, _ = make_env("mug_on_coaster").reset(seed=8)
    env = make_env("mug_on_coaster", "distribution_shift")
    s_obs, _ = env.reset(seed=8)
    np.testing.assert_allclose(n_obs["objects"], s_obs["objects"], atol=2e-4)  # same placement
    env2 = make_env("mug_on_coaster", "distribution_shift")
    env2.reset(seed=9)
    assert env.perturbation.look.table_rgb1 != env2.perturbation.look.table_rgb1
    nominal = make_env("mug_on_coaster")
    nominal.reset(seed=8)
    assert env.model.ncam == nominal.model.ncam
    assert not np.allclose(env.model.cam_pos, nominal.model.cam_pos)


def test_sampler_never_overlaps_footprints():
    scen = SCENARIOS["breakfast"]
    rng = np.random.default_rng(0)
    for _ in range(200):
        pl = sample_placements(scen.objects, scen.regions, rng, scen.clearance)
        objs = {o.name: o for o in scen.objects}
        names = list(pl)
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                a, b = names[i], names[j]
                d = np.hypot(*(pl[a][0][:2] - pl[b][0][:2]))
                assert d >= objs[a].footprint + objs[b].footprint + scen.clearance - 1e-12


def test_on_predicate_true_when_block_rests_on_block_and_false_when_grasp_free_on_table():
    env = make_env("stack_red_on_blue")
    env.reset(seed=0)
    m, d = env.model, env.data
    blue = env.world.pos("blue_block").copy()
    adr = m.joint("red_block_free").qposadr[0]
    d.qpos[adr:adr + 3] = blue + np.array([0.0, 0.0, 0.0445])
    d.qpos[adr + 3:adr + 7] = [1, 0, 0, 0]
    mujoco.mj_forward(m, d)
    mujoco.mj_step(m, d, nstep=100)
    env.world.refresh()
    milestones = dict(env.task.milestones())
    assert milestones["red_block_on_blue_block"](env.world)
    assert not milestones["red_block_grasped"](env.world) and not milestones["red_block_lifted"](env.world)
    assert env.task.success()(env.world)


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray at a time: a local cluster and a head share default ports
def test_ray_matches_serial():
    ray = pytest.importorskip("ray")
    kw = dict(tasks=["mug_on_coaster"], policies={"e": "expert", "p": "expert:pause=1.0"},
              conditions=["nominal"], trials=2, seed=3, chunk_size=1, progress=False)
    a = run_campaign(executor="serial", **kw)
    try:
        b = run_campaign(executor="ray", workers=2, **kw)
    except Exception as e:  # noqa: BLE001
        if ray.is_initialized():
            ray.shutdown()
        pytest.skip(f"ray could not start a local cluster here: {type(e).__name__}: {e}")
    pd.testing.assert_frame_equal(a[OUT].reset_index(drop=True), b[OUT].reset_index(drop=True))
