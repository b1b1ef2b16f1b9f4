"""The IK and the rotation error are the plain numpy formulation, bit for bit.

`ArmIK.solve` and `rotation_error` are written with less numpy overhead than their first
versions (the sim calls them several times per control step); every rollout depends on them,
so they must return exactly what the plain formulation below (the earlier code) returns.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lbmstats.action_observation import rot6d_to_matrix
from lbmstats_sim import ik as ik_mod
from lbmstats_sim.ik import ArmIK
from lbmstats_sim.rotations import rotation_error
from lbmstats_sim.station import HOME_Q, build_station


def _rotation_error_plain(r_des, r_cur):
    r_err = r_des @ r_cur.T
    cos = np.clip((np.trace(r_err) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    v = np.array([r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0], r_err[1, 0] - r_err[0, 1]])
    if angle < 1e-6:
        return 0.5 * v
    s = np.sin(angle)
    if s < 1e-6:
        axis = np.sqrt(np.clip((np.diag(r_err) + 1.0) / 2.0, 0.0, None))
        i = int(np.argmax(axis))
        col = (r_err[:, i] + r_err[i, :]) / 2.0
        col[i] = axis[i] ** 2
        axis = col / max(np.linalg.norm(col), 1e-12)
        return angle * axis
    return angle / (2.0 * s) * v


def _solve_plain(ik: ArmIK, scratch, q_cmd, p_des, r_des):
    q = q_cmd.copy()
    p0, r0 = ik.fk(scratch, q)
    dp = p_des - p0
    n = np.linalg.norm(dp)
    if n > ik_mod.MAX_STEP_POS:
        dp *= ik_mod.MAX_STEP_POS / n
    p_goal = p0 + dp
    w = _rotation_error_plain(r_des, r0)
    a = np.linalg.norm(w)
    if a > ik_mod.MAX_STEP_ROT:
        axis = w / a
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        ang = ik_mod.MAX_STEP_ROT
        r_goal = (np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * k @ k) @ r0
    else:
        r_goal = r_des
    for it in range(ik_mod.ITERATIONS):
        if it > 0:
            p0, r0 = ik.fk(scratch, q)
        else:
            scratch.qpos[ik.qadr] = q
            mujoco.mj_kinematics(ik.model, scratch)
        mujoco.mj_comPos(ik.model, scratch)
        mujoco.mj_jacSite(ik.model, scratch, ik._jp, ik._jr, ik.site)
        jac = np.vstack([ik._jp[:, ik.dadr], ik_mod.ROT_WEIGHT * ik._jr[:, ik.dadr]])
        err = np.concatenate([p_goal - p0, ik_mod.ROT_WEIGHT * _rotation_error_plain(r_goal, r0)])
        j_pinv = jac.T @ np.linalg.inv(jac @ jac.T + ik_mod.DAMPING ** 2 * np.eye(6))
        dq = j_pinv @ err + (np.eye(7) - j_pinv @ jac) @ (ik_mod.NULLSPACE_GAIN * (HOME_Q - q))
        q = np.clip(q + dq, ik.lo, ik.hi)
    return q


def _random_rotation(rng):
    return rot6d_to_matrix(rng.normal(size=6))


def test_rotation_error_equals_the_plain_formulation():
    rng = np.random.default_rng(0)
    cases = [(_random_rotation(rng), _random_rotation(rng)) for _ in range(2000)]
    r = _random_rotation(rng)
    cases += [(r, r)]  # angle 0
    flip = np.diag([1.0, -1.0, -1.0])
    cases += [(flip @ r, r), (np.eye(3), flip)]  # angle pi
    for a, b in cases:
        np.testing.assert_array_equal(rotation_error(a, b), _rotation_error_plain(a, b))


@pytest.mark.parametrize("side", ["left", "right"])
def test_ik_solve_equals_the_plain_formulation(side):
    model = build_station().compile()
    ik = ArmIK(model, side)
    s1, s2 = mujoco.MjData(model), mujoco.MjData(model)
    rng = np.random.default_rng(1)
    q = HOME_Q.copy()
    p_home, _ = ik.fk(mujoco.MjData(model), HOME_Q)
    for i in range(300):
        # near and far targets (rate limits on and off), random orientations; a trajectory of commands
        p_des = p_home + rng.normal(scale=0.02 if i % 2 else 0.3, size=3)
        r_des = _random_rotation(rng)
        got = ik.solve(s1, q, p_des, r_des)
        want = _solve_plain(ik, s2, q, p_des, r_des)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(s1.qpos, s2.qpos)
        q = got
