"""Gymnasium backend: known-truth pairing and seeds, resume, vector-env final_info, success functions,
bad input (one line, exit 2 / infra_failure rows), compare letters end to end, executors, Ray by address.

The tiny env (sim_test_envs.CoinEnv) succeeds iff the policy's constant action s exceeds a hidden
u ~ U(0, 1) drawn from the trial seed, so every row's outcome is known exactly in advance.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from lbmstats.schema import read_rollouts
from lbmstats_sim import campaign
from lbmstats_sim.backends.gymnasium import GymnasiumBackend, conform_action, read_info
from lbmstats_sim.campaign import run_campaign
from lbmstats_sim.cli import main
from lbmstats_sim.rollout import trial_seed

COIN = "sim_test_envs:LbmTestCoin-v0"
P = {"s90": "sim_test_envs:skill90", "s50": "sim_test_envs:skill50", "s10": "sim_test_envs:skill10"}
SKILL = {"s90": 0.9, "s50": 0.5, "s10": 0.1}
OUT = list(GymnasiumBackend(milestone_keys=("touched",)).outcome_columns)  # all outcome columns
OUT0 = list(GymnasiumBackend().outcome_columns)  # without milestones


def hidden_u(seed: int) -> float:
    """The env's hidden difficulty, computed independently of the env (Gymnasium seeds PCG64 by SeedSequence)."""
    return float(np.random.default_rng(seed).uniform())


def _coin(**kw):
    return run_campaign([COIN], P, ["nominal"], trials=kw.pop("trials", 40), seed=kw.pop("seed", 3),
                        executor=kw.pop("executor", "serial"), progress=False,
                        backend=GymnasiumBackend(milestone_keys=("touched",)), **kw)


def test_outcomes_equal_the_known_truth_and_pairs_share_seeds():
    df = _coin()
    assert (df["status"] == "ok").all() and len(df) == 120
    seeds = df.pivot(index="trial", columns="policy", values="seed")
    assert (seeds.nunique(axis=1) == 1).all()  # same trial seed for every policy
    assert (seeds["s90"] == [trial_seed(3, t) for t in seeds.index]).all()
    u = df["seed"].map(hidden_u)
    s = df["policy"].map(SKILL)
    np.testing.assert_array_equal(df["success"].to_numpy(), (s > u).to_numpy())  # success iff s > u, per row
    np.testing.assert_array_equal(df["milestones"].map(lambda m: m[0]).to_numpy(), (s > u / 2).to_numpy())
    np.testing.assert_allclose(df["task_completion"], df["milestones"].map(np.mean))
    # termination: success ends the episode at step 1; otherwise the spec's limit of 3 steps
    assert (df.loc[df["success"], "terminated_by"] == "success").all()
    assert (df.loc[df["success"], "steps"] == 1).all()
    assert (df.loc[~df["success"], "terminated_by"] == "timeout").all()
    assert (df.loc[~df["success"], "steps"] == 3).all()
    np.testing.assert_allclose(df["duration_s"], df["steps"] / 10)  # render_fps = 10
    # pairs are nested: whenever the weaker policy succeeds on a trial, the stronger one does too
    w = df.pivot(index="trial", columns="policy", values="success")
    assert not (w["s10"] & ~w["s50"]).any() and not (w["s50"] & ~w["s90"]).any()
    assert (df["instruction"] == COIN).all() and (df["station"] == "gymnasium").all()


def test_same_seed_twice_is_identical_and_policy_randomness_follows_the_trial():
    be = GymnasiumBackend()
    kw = dict(trials=12, seed=8, executor="serial", progress=False, backend=be)
    a = run_campaign([COIN], {"j": "sim_test_envs:jitter40"}, chunk_size=5, **kw)
    b = run_campaign([COIN], {"j": "sim_test_envs:jitter40"}, chunk_size=2, **kw)  # other chunking
    pd.testing.assert_frame_equal(a[OUT0], b[OUT0])


def test_resume_skips_finished_chunks_and_recomputes_a_deleted_one(tmp_path, monkeypatch):
    out = tmp_path / "coin.parquet"
    df = _coin(out=out, chunk_size=15)
    back = read_rollouts(out)  # validated against lbmstats.schema
    assert len(back) == 120 and list(back.columns[:3]) == ["policy", "task", "success"]
    calls = []
    real = campaign.run_chunk
    monkeypatch.setattr(campaign, "run_chunk", lambda *a, **k: calls.append(a[0].key) or real(*a, **k))
    df2 = _coin(out=out, chunk_size=15)
    assert calls == []
    pd.testing.assert_frame_equal(df[OUT], df2[OUT])
    parts = sorted((tmp_path / "coin.parquet.chunks").glob("*.parquet"))
    assert len(parts) == 3 * 3  # 3 policies x ceil(40 / 15) chunks
    parts[4].unlink()  # a crash before this chunk was written
    df3 = _coin(out=out, chunk_size=15)
    assert len(calls) == 1
    pd.testing.assert_frame_equal(df[OUT], df3[OUT])


def test_vector_env_final_info_gives_the_same_outcomes_as_the_single_env():
    single = run_campaign([COIN], {"s90": "sim_test_envs:skill90"}, trials=25, seed=4, executor="serial",
                          progress=False, backend=GymnasiumBackend())
    vec = run_campaign(["sim_test_envs:make_coin_vec"], {"s90": "sim_test_envs:skill90_vec"}, trials=25, seed=4,
                       executor="serial", progress=False, backend=GymnasiumBackend(max_steps=3))
    assert (vec["status"] == "ok").all(), vec["error"].tolist()
    np.testing.assert_array_equal(single["success"], vec["success"])
    np.testing.assert_array_equal(single["steps"], vec["steps"])
    # the three info forms read the same value
    assert read_info({"is_success": True}, "is_success", False) == (True, True)
    assert read_info({"final_info": {"is_success": np.array([True]), "_is_success": np.array([True])}},
                     "is_success", True) == (True, True)
    assert read_info({"final_info": [{"is_success": True}]}, "is_success", True) == (True, True)
    assert read_info({"is_success": np.array([False]), "_is_success": np.array([False])}, "is_success", True)[0] is False


def test_user_named_success_function_and_final_mode():
    be = GymnasiumBackend(success="sim_test_envs:close_enough", success_at="final")
    df = run_campaign(["sim_test_envs:make_coin"], {"s50": "sim_test_envs:skill50"}, trials=30, seed=2,
                      executor="serial", progress=False, backend=GymnasiumBackend(
                          success="sim_test_envs:close_enough", success_at="final", max_steps=3))
    u = df["seed"].map(hidden_u)
    np.testing.assert_array_equal(df["success"], (np.maximum(0, u - 0.5) < 0.25).to_numpy())
    assert be.config_hash(COIN, "nominal", "x", None) != GymnasiumBackend().config_hash(COIN, "nominal", "x", None)


def test_policy_errors_and_actions_outside_the_space_are_infra_failure_rows():
    df = run_campaign([COIN], {"bad": "sim_test_envs:out_of_range", "boom": "sim_test_envs:raises",
                               "s50": "sim_test_envs:skill50"}, trials=4, seed=0, executor="serial",
                      progress=False, backend=GymnasiumBackend())
    bad, boom, ok = (df[df["policy"] == p] for p in ("bad", "boom", "s50"))
    assert (bad["status"] == "infra_failure").all() and (boom["status"] == "infra_failure").all()
    assert bad["error"].str.contains(r"action at step 1: action\[0\] = 5 outside \[0, 1\]").all()
    assert boom["error"].str.contains("policy exploded").all() and (ok["status"] == "ok").all()
    assert (bad["terminated_by"] == "error").all() and not bad["success"].any()
    import gymnasium as gym

    box = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert conform_action(box, np.array([0.5, -1.0], np.float64), 1).dtype == np.float32
    with pytest.raises(ValueError, match="shape"):
        conform_action(box, np.zeros(3), 2)
    with pytest.raises(ValueError, match="non-finite"):
        conform_action(box, np.array([np.nan, 0.0]), 2)
    with pytest.raises(ValueError, match="not in the action space"):
        conform_action(gym.spaces.Discrete(3), 7, 1)


@pytest.mark.parametrize("args, msg", [
    (["--env", "NoSuchEnv-v9"], "unknown env id 'NoSuchEnv-v9'"),
    (["--env", "CartPol-v1"], "did you mean CartPole-v1"),
    (["--env", "sim_test_envs:LbmTestNoKey-v0"], "gives no info['is_success'] after reset and one step "
                                                  "(info keys: distance, touched)"),
    (["--env", "sim_test_envs:make_coin"], "has no episode limit"),
    (["--env", COIN, "-c", "heavy"], "unknown condition 'heavy' for the gymnasium backend"),
    (["--env", COIN, "--success", "sim_test_envs:nope"], "cannot import 'nope'"),
    (["--env", COIN, "--success-at", "sometimes"], "success_at must be"),
    (["--env", COIN, "--env-kwargs", "[1"], "--env-kwargs is not JSON"),
    (["--env", "no_such_module_x:make"], "cannot import module 'no_such_module_x'"),
    (["--env", COIN, "--tasks", "mug_on_coaster"], "--tasks is for the station backend"),
    (["--env", COIN, "--ray-address", "127.0.0.1:1"], "--ray-address needs --executor ray"),
])
def test_cli_bad_input_is_one_line_and_exit_2(args, msg, tmp_path, capsys):
    out = tmp_path / "x.parquet"
    assert main(["run", "--backend", "gymnasium", "-p", "sim_test_envs:skill50", "-o", str(out), "-e", "serial",
                 *args]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not out.exists()


def test_station_backend_still_needs_tasks(capsys):
    assert main(["run", "-o", "x.parquet"]) == 2
    assert "--tasks is required" in capsys.readouterr().err


def test_env_without_the_key_in_an_episode_is_an_infra_failure_row():
    """The probe only looks at reset and one step; an episode whose infos never carry the key fails alone."""
    be = GymnasiumBackend(max_steps=2)
    env = be.make_env("sim_test_envs:make_coin", "nominal")
    env.with_key = False
    from sim_test_envs import Skill

    row, _ = be.run_episode(env, Skill(0.0), task="coin", condition="nominal", policy_name="p", trial=0, seed=1,
                            cfg_hash="h")
    assert row["status"] == "infra_failure" and "no info['is_success'] in any step" in row["error"]


def test_cli_campaign_and_compare_letters_end_to_end(tmp_path, capsys):
    """60 paired trials of s = 0.9, 0.5, 0.1: `lbmstats compare` separates all three (true gaps 0.4)."""
    from lbmstats.cli import main as lbmstats_main

    out = tmp_path / "coin.parquet"
    assert main(["run", "--backend", "gymnasium", "--env", COIN, "-p", ",".join(P.values()), "-n", "60",
                 "-s", "11", "-o", str(out), "-e", "serial", "--milestone-keys", "touched"]) == 0
    assert "wrote 180 rollouts" in capsys.readouterr().out
    df = read_rollouts(out)
    u = df["seed"].map(hidden_u)
    skill = df["policy"].map({v: SKILL[k] for k, v in P.items()})
    np.testing.assert_array_equal(df["success"], (skill > u).to_numpy())
    try:
        lbmstats_main(["compare", str(out), "--format", "json", "--metric", "success"])
    except SystemExit as e:
        assert e.code in (0, None)
    res = json.loads(capsys.readouterr().out)
    task = [r for r in res["results"] if r["group"]["task"] == COIN and r["metric"] == "success"][0]
    letters = {p["policy"]: p["letters"] for p in task["policies"]}
    a, b, c = (letters[P[k]] for k in ("s90", "s50", "s10"))
    assert not set(a) & set(b) and not set(b) & set(c) and not set(a) & set(c), letters


def test_gymnasium_mujoco_env_with_a_user_named_success_function():
    """Gymnasium's own InvertedPendulum-v5 (MuJoCo): PD balances all 200 steps, the noisy PD mostly not."""
    pytest.importorskip("imageio", reason="Gymnasium's MuJoCo envs need gymnasium[mujoco] (imageio)")
    ex = "lbmstats_sim.backends.examples:"
    be = GymnasiumBackend(success=ex + "pendulum_upright", success_at="final", max_steps=200)
    df = run_campaign(["InvertedPendulum-v5"], {"pd": ex + "pd", "noisy": ex + "pd_noisy"}, trials=6, seed=1,
                      executor="serial", progress=False, backend=be)
    assert (df["status"] == "ok").all(), df["error"].tolist()
    pd_rows, noisy = df[df["policy"] == "pd"], df[df["policy"] == "noisy"]
    assert pd_rows["success"].all() and (pd_rows["steps"] == 200).all()
    assert (pd_rows["terminated_by"] == "timeout").all()
    np.testing.assert_allclose(pd_rows["duration_s"], 200 * 0.04)  # InvertedPendulum dt = 0.04 s
    # a failed noisy episode ended because the env terminated (pole fell), before the limit
    fell = noisy[~noisy["success"]]
    assert len(fell) >= 1 and (fell["terminated_by"] == "failure").all() and (fell["steps"] < 200).all()


@pytest.mark.slow
def test_process_pool_matches_serial():
    kw = dict(trials=10, seed=5, chunk_size=3, progress=False, backend=GymnasiumBackend(milestone_keys=("touched",)))
    pols = {**P, "j": "sim_test_envs:jitter40", "bad": "sim_test_envs:out_of_range"}
    a = run_campaign([COIN], pols, executor="serial", **kw)
    b = run_campaign([COIN], pols, executor="process", workers=2, **kw)
    pd.testing.assert_frame_equal(a[OUT], b[OUT])


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray at a time: a local cluster and a head share default ports
def test_ray_cluster_by_address_on_loopback_with_resume(tmp_path, monkeypatch):
    """A running Ray cluster (`ray start --head` on 127.0.0.1, in its own process group, started and
    ended here) reached by address: same outcomes as serial, chunks cached by the driver, and a
    rerun against the cluster computes nothing."""
    import os
    import shutil
    import signal
    import socket
    import subprocess
    import tempfile
    import time

    pytest.importorskip("ray")
    ray_exe = shutil.which("ray") or str(__import__("pathlib").Path(__import__("sys").executable).with_name("ray"))
    import sim_test_envs

    here = os.path.dirname(sim_test_envs.__file__)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([here, os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    tmp = tempfile.mkdtemp(prefix="r", dir="/tmp")  # short: Ray's unix socket paths are length-limited
    head = subprocess.Popen([ray_exe, "start", "--head", "--block", "--node-ip-address=127.0.0.1", f"--port={port}",
                             "--num-cpus=2", "--include-dashboard=false", f"--temp-dir={tmp}", "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.time() + 90
        while time.time() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            if head.poll() is not None:
                pytest.skip(f"`ray start --head` exited with {head.returncode} here")
            time.sleep(1)
        else:
            pytest.skip("the Ray head did not open its port within 90 s")
        time.sleep(3)  # raylet registers after the GCS port opens
        kw = dict(trials=8, seed=6, chunk_size=4, progress=False, backend=GymnasiumBackend())
        pols = {"s50": "sim_test_envs:skill50", "j": "sim_test_envs:jitter40"}
        serial = run_campaign([COIN], pols, executor="serial", **kw)
        out = tmp_path / "ray.parquet"
        first = run_campaign([COIN], pols, executor="ray", ray_address=address, out=out, **kw)
        pd.testing.assert_frame_equal(serial[OUT0], first[OUT0])
        assert len(list((tmp_path / "ray.parquet.chunks").glob("*.parquet"))) == 4
        assert head.poll() is None  # the cluster given by address is left running
        calls = []
        real = campaign.run_chunk
        monkeypatch.setattr(campaign, "run_chunk", lambda *a, **k: calls.append(1) or real(*a, **k))
        again = run_campaign([COIN], pols, executor="ray", ray_address=address, out=out, **kw)
        assert calls == []
        pd.testing.assert_frame_equal(first[OUT0], again[OUT0])
    finally:
        import ray

        if ray.is_initialized():
            ray.shutdown()
        try:
            os.killpg(head.pid, signal.SIGTERM)  # our own process group only
            head.wait(timeout=30)
        except ProcessLookupError:
            pass  # the head had already exited (the skip above): nothing left to end
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
        time.sleep(2)
        for pid in _session_members(head.pid):  # Ray workers have their own groups, not their own session
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        shutil.rmtree(tmp, ignore_errors=True)


def _session_members(sid: int) -> list[int]:
    """Pids of the processes in session `sid` (the `ray start` we launched with start_new_session)."""
    import os

    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid:  # fields after "(comm)": state ppid pgrp session ...
                out.append(int(d))
    return out


class _BatchedSkill:
    """A fake LeRobot-style policy: select_action(batch) on a batch of one, reset() clears its queue."""

    def __init__(self, s: float):
        self.s, self.resets, self.seen = s, 0, []

    def reset(self) -> None:
        self.resets += 1

    def select_action(self, batch):
        self.seen.append(batch)
        state = batch["observation.state"]
        assert tuple(state.shape) == (1, 2)
        return state[:, :1] * 0 + self.s


@pytest.mark.parametrize("device", [None, "cpu"])
def test_select_action_adapter_runs_a_batched_policy(device):
    from lbmstats_sim.backends.adapters import SelectActionAdapter, lerobot_batch

    if device == "cpu":
        pytest.importorskip("torch")
    inner = _BatchedSkill(0.5)
    pol = SelectActionAdapter(inner, device=device)
    be = GymnasiumBackend()
    env = be.make_env(COIN, "nominal")
    rows = [be.run_episode(env, pol, task=COIN, condition="nominal", policy_name="a", trial=t, seed=trial_seed(0, t),
                           cfg_hash="h")[0] for t in range(20)]
    assert all(r["status"] == "ok" for r in rows), [r.get("error") for r in rows]
    assert [r["success"] for r in rows] == [0.5 > hidden_u(r["seed"]) for r in rows]  # same as Skill(0.5)
    assert inner.resets == 20 and inner.seen[0]["task"] == [COIN]
    b = lerobot_batch({"agent_pos": np.zeros(3), "pixels": {"top": np.zeros((4, 5, 3), np.uint8)}}, "do it")
    assert b["observation.state"].shape == (1, 3) and b["observation.images.top"].shape == (1, 3, 4, 5)
    with pytest.raises(TypeError, match="select_action"):
        SelectActionAdapter(object())


def test_an_env_that_cannot_be_built_in_the_worker_fails_its_chunks_not_the_campaign(tmp_path):
    """`check()` builds the env with nominal kwargs; a condition whose kwargs break the env fails only
    its own chunks (infra_failure rows, not cached, so a rerun retries them)."""
    be = GymnasiumBackend(conditions={"broken": {"no_such_kwarg": 1}})
    out = tmp_path / "b.parquet"
    df = run_campaign([COIN], {"s50": "sim_test_envs:skill50"}, ["nominal", "broken"], trials=3, seed=0,
                      executor="serial", progress=False, backend=be, out=out)
    nominal, broken = df[df["condition"] == "nominal"], df[df["condition"] == "broken"]
    assert (nominal["status"] == "ok").all() and (broken["status"] == "infra_failure").all()
    assert broken["error"].str.contains("no_such_kwarg").all()
    assert len(list((tmp_path / "b.parquet.chunks").glob("*.parquet"))) == 1  # only the nominal chunk
    with pytest.raises(ValueError, match="StationBackend options"):
        run_campaign([COIN], {"s50": "sim_test_envs:skill50"}, backend=be, cameras=("scene_left",), progress=False)
