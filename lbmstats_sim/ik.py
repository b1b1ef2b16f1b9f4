"""Damped least-squares differential IK on MuJoCo Jacobians, one arm at a time.

The IK integrates a *commanded* joint configuration (not the measured one): every control step
the commanded TCP pose moves towards the target by at most MAX_STEP_POS / MAX_STEP_ROT, and a
few DLS iterations track that intermediate pose. A null-space term pulls the redundant DoF to the
home posture. The result is sent to the joint position servos.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .rotations import rotation_error
from .station import FR3_LIMITS, HOME_Q

MAX_STEP_POS = 0.08  # m per 0.1 s control step (0.8 m/s)
MAX_STEP_ROT = 0.6  # rad per control step
DAMPING = 0.05
NULLSPACE_GAIN = 0.1
ROT_WEIGHT = 0.5
ITERATIONS = 2
_EYE6, _EYE7 = np.eye(6), np.eye(7)


class ArmIK:
    """Differential IK for one arm of a compiled station model."""

    def __init__(self, model: mujoco.MjModel, side: str):
        self.model = model
        self.site = model.site(f"{side}_tcp").id
        joints = [model.joint(f"{side}_joint{i + 1}") for i in range(7)]
        self.qadr = np.array([j.qposadr[0] for j in joints])
        self.dadr = np.array([j.dofadr[0] for j in joints])
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))
        lo, hi = FR3_LIMITS[:, 0], FR3_LIMITS[:, 1]
        margin = 0.02
        self.lo, self.hi = lo + margin, hi - margin

    def fk(self, scratch: mujoco.MjData, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics of the TCP site.

        Parameters
        ----------
        scratch : mujoco.MjData
            Scratch data (overwritten).
        q : numpy.ndarray
            The arm's 7 joint angles (rad).

        Returns
        -------
        position : numpy.ndarray
            (3,), m.
        rotation : numpy.ndarray
            (3, 3).
        """
        scratch.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, scratch)
        return scratch.site_xpos[self.site].copy(), scratch.site_xmat[self.site].reshape(3, 3).copy()

    def solve(self, scratch: mujoco.MjData, q_cmd: np.ndarray, p_des: np.ndarray, r_des: np.ndarray) -> np.ndarray:
        """New commanded joints moving the TCP towards (p_des, r_des), rate-limited, within joint limits.

        Damped least squares with a null-space pull towards HOME_Q; the step is clipped to
        MAX_STEP_POS (m) and MAX_STEP_ROT (rad) per control step.

        Parameters
        ----------
        scratch : mujoco.MjData
            Scratch data (overwritten).
        q_cmd : numpy.ndarray
            The current commanded joints (7,).
        p_des : numpy.ndarray
            Desired TCP position (3,), m.
        r_des : numpy.ndarray
            Desired TCP rotation (3, 3).

        Returns
        -------
        numpy.ndarray
            The new commanded joints (7,).
        """
        # The arithmetic is that of the plain numpy formulation (np.linalg.norm, np.vstack, np.clip),
        # written with less per-call overhead (the sim calls this twice per control step); the results
        # are the same bit for bit (tests/sim/test_ik.py pins them).
        q = q_cmd.copy()
        p0, r0 = self.fk(scratch, q)
        dp = p_des - p0
        n = math.sqrt(dp.dot(dp))  # = np.linalg.norm(dp)
        if n > MAX_STEP_POS:
            dp *= MAX_STEP_POS / n
        p_goal = p0 + dp
        w = rotation_error(r_des, r0)
        a = math.sqrt(w.dot(w))
        if a > MAX_STEP_ROT:
            # intermediate orientation: rotate r0 by the clipped rotation vector
            axis = w / a
            k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            ang = MAX_STEP_ROT
            r_goal = (np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * k @ k) @ r0
        else:
            r_goal = r_des
        jac = np.empty((6, 7))
        err = np.empty(6)
        for it in range(ITERATIONS):
            if it > 0:
                p0, r0 = self.fk(scratch, q)
            # (at it == 0 the scratch data already holds the kinematics of q, from fk above)
            mujoco.mj_comPos(self.model, scratch)
            mujoco.mj_jacSite(self.model, scratch, self._jp, self._jr, self.site)
            jac[:3] = self._jp[:, self.dadr]
            np.multiply(ROT_WEIGHT, self._jr[:, self.dadr], out=jac[3:])
            np.subtract(p_goal, p0, out=err[:3])
            np.multiply(ROT_WEIGHT, rotation_error(r_goal, r0), out=err[3:])
            # damped pseudo-inverse J^T (J J^T + lambda^2 I)^-1, also used for the null-space projector
            j_pinv = jac.T @ np.linalg.inv(jac @ jac.T + DAMPING ** 2 * _EYE6)
            dq = j_pinv @ err + (_EYE7 - j_pinv @ jac) @ (NULLSPACE_GAIN * (HOME_Q - q))
            q = np.minimum(np.maximum(q + dq, self.lo), self.hi)  # = np.clip(q + dq, lo, hi)
        return q
