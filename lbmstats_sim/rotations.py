"""Rotation helpers of the sim (elementary rotations, quaternions, IK errors).

The rot6d encoding of actions and observations lives in `lbmstats.action_observation`.
"""
from __future__ import annotations

import numpy as np


def rot_z(yaw: float) -> np.ndarray:
    """Rotation about z.

    Parameters
    ----------
    yaw : float
        rad.

    Returns
    -------
    numpy.ndarray
        (3, 3) rotation matrix.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle: float) -> np.ndarray:
    """Rotation about x.

    Parameters
    ----------
    angle : float
        rad.

    Returns
    -------
    numpy.ndarray
        (3, 3) rotation matrix.
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation matrix (MuJoCo's mju_mat2Quat).

    Parameters
    ----------
    mat : numpy.ndarray
        (3, 3) rotation matrix.

    Returns
    -------
    numpy.ndarray
        (4,), (w, x, y, z).
    """
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(mat, dtype=np.float64).reshape(9))
    return q


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion (MuJoCo's mju_quat2Mat).

    Parameters
    ----------
    quat : numpy.ndarray
        (4,), (w, x, y, z).

    Returns
    -------
    numpy.ndarray
        (3, 3) rotation matrix.
    """
    import mujoco

    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(quat, dtype=np.float64))
    return m.reshape(3, 3)


def rotation_error(r_des: np.ndarray, r_cur: np.ndarray) -> np.ndarray:
    """World-frame rotation vector w with exp([w]) @ r_cur = r_des (angle <= pi).

    Parameters
    ----------
    r_des : numpy.ndarray
        Desired rotation (3, 3).
    r_cur : numpy.ndarray
        Current rotation (3, 3).

    Returns
    -------
    numpy.ndarray
        (3,), axis times angle (rad).
    """
    r_err = r_des @ r_cur.T
    # = np.clip((np.trace(r_err) - 1.0) / 2.0, -1.0, 1.0), with less overhead (called 3 times per arm
    # and control step by the IK); the same values bit for bit
    cos = min(max((r_err.trace() - 1.0) / 2.0, -1.0), 1.0)
    angle = np.arccos(cos)
    e = r_err.ravel().tolist()
    v = np.array([e[7] - e[5], e[2] - e[6], e[3] - e[1]])
    if angle < 1e-6:
        return 0.5 * v
    s = np.sin(angle)
    if s < 1e-6:
        # angle ~ pi: axis from the symmetric part
        axis = np.sqrt(np.clip((np.diag(r_err) + 1.0) / 2.0, 0.0, None))
        i = int(np.argmax(axis))
        col = (r_err[:, i] + r_err[i, :]) / 2.0
        col[i] = axis[i] ** 2
        axis = col / max(np.linalg.norm(col), 1e-12)
        return angle * axis
    return angle / (2.0 * s) * v


def yaw_of(mat: np.ndarray) -> float:
    """Yaw (rotation about world z) of the body x axis.

    Parameters
    ----------
    mat : numpy.ndarray
        Rotation matrix (3, 3) or its 9 entries.

    Returns
    -------
    float
        rad, in (-pi, pi].
    """
    m = np.asarray(mat).reshape(3, 3)
    return float(np.arctan2(m[1, 0], m[0, 0]))
