"""Procedural bimanual tabletop station built with MuJoCo's MjSpec from primitive geoms.

Base frame = MuJoCo world frame: origin on the table top midway between the two arm bases,
x towards the far side of the table, y to the left (seen from behind the robots), z up.
The table top is the plane z = 0 (table spans x in [0.1, 1.0], y in [-0.7, 0.7]).

Each arm has the Franka FR3 kinematic chain (modified DH parameters of the FR3 datasheet) and
its joint limits, with a parallel two-finger gripper (0 - 8 cm opening). Arm links are visual
only (no collisions); hand and fingers collide with the table and objects.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .menagerie import Fr3Meshes, add_fr3_meshes, load_fr3_meshes
from .objects import PHYS_CONAFFINITY, PHYS_CONTYPE
from .rotations import mat_to_quat

ARMS = ("left", "right")
ARM_BASE_POS = {"left": np.array([0.0, 0.33, 0.0]), "right": np.array([0.0, -0.33, 0.0])}
# FR3 joint limits (rad), from the FR3 product datasheet.
FR3_LIMITS = np.array([
    [-2.7437, 2.7437], [-1.7837, 1.7837], [-2.9007, 2.9007], [-3.0421, -0.1518],
    [-2.8065, 2.8065], [0.5445, 4.5169], [-3.0159, 3.0159],
])
# Modified DH (Craig): (a_{i-1}, d_i, alpha_{i-1}) for joints 1..7, then the flange.
FR3_MDH = [(0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2), (0.0825, 0.0, np.pi / 2),
           (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2), (0.088, 0.0, np.pi / 2)]
FLANGE_D = 0.107
TCP_OFFSET = 0.1034  # flange -> point between the fingertips
HOME_Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, np.pi / 4])
GRIPPER_MAX = 0.08  # full opening (m)
FINGER_HALF = (0.008, 0.012, 0.024)  # finger pad box half extents (x, y, z) in the hand frame
CONTROL_HZ = 10
PHYSICS_DT = 0.002  # 500 Hz
CAMERAS = ("scene_left", "scene_right", "wrist_left", "wrist_right")


@dataclass
class CameraLook:
    """Scene camera extrinsics/intrinsics: eye, look-at target and vertical field of view (deg)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy: float = 45.0


@dataclass
class StationLook:
    """Everything appearance-related a condition may change (no effect on physics)."""

    table_rgb1: tuple[float, float, float] = (0.62, 0.50, 0.38)
    table_rgb2: tuple[float, float, float] = (0.58, 0.46, 0.35)
    table_texture: str = "checker"
    sky_rgb1: tuple[float, float, float] = (0.85, 0.88, 0.92)
    sky_rgb2: tuple[float, float, float] = (0.35, 0.38, 0.45)
    backdrop_rgb1: tuple[float, float, float] = (0.8, 0.8, 0.8)
    backdrop_rgb2: tuple[float, float, float] = (0.8, 0.8, 0.8)
    lights: list[dict] = field(default_factory=lambda: [
        dict(pos=(0.5, 0.0, 2.0), dir=(0.0, 0.0, -1.0), diffuse=(0.7, 0.7, 0.7)),
        dict(pos=(1.5, 1.0, 1.5), dir=(-0.6, -0.4, -0.7), diffuse=(0.3, 0.3, 0.3)),
    ])
    ambient: tuple[float, float, float] = (0.25, 0.25, 0.25)
    scene_cams: dict[str, CameraLook] = field(default_factory=lambda: {
        "scene_left": CameraLook((1.3, 0.65, 0.95), (0.3, 0.0, 0.12)),
        "scene_right": CameraLook((1.3, -0.65, 0.95), (0.3, 0.0, 0.12)),
    })
    wrist_fovy: float = 70.0


def lookat_quat(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Quaternion of a MuJoCo camera at `eye` looking at `target` (camera looks along -z, y up).

    Parameters
    ----------
    eye : numpy.ndarray
        Camera position (3,), m.
    target : numpy.ndarray
        The point looked at (3,), m.

    Returns
    -------
    numpy.ndarray
        (4,), (w, x, y, z).
    """
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = eye - target
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return mat_to_quat(np.stack([x, y, z], axis=1))


def _rx_quat(alpha: float) -> list[float]:
    return [float(np.cos(alpha / 2)), float(np.sin(alpha / 2)), 0.0, 0.0]


def _add_arm(spec: mujoco.MjSpec, side: str) -> None:
    """One FR3-like arm with gripper under the world body; names are prefixed with the side."""
    base = spec.worldbody.add_body(name=f"{side}_base", pos=list(ARM_BASE_POS[side]))
    vis = dict(contype=0, conaffinity=0, group=1, density=600.0)
    light, dark = [0.9, 0.9, 0.92, 1], [0.25, 0.25, 0.28, 1]
    base.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, fromto=[0, 0, 0, 0, 0, 0.14], size=[0.07, 0, 0],
                  rgba=dark, **vis)
    parent = base
    # visual capsule from each link origin to the next joint origin, expressed in the link frame
    child_offsets = []
    for a, d, alpha in FR3_MDH[1:]:
        child_offsets.append(np.array([a, -np.sin(alpha) * d, np.cos(alpha) * d]))
    child_offsets.append(np.array([0.0, 0.0, FLANGE_D]))
    for i, (a, d, alpha) in enumerate(FR3_MDH):
        pos = [a, -np.sin(alpha) * d, np.cos(alpha) * d]
        link = parent.add_body(name=f"{side}_link{i + 1}", pos=pos, quat=_rx_quat(alpha))
        link.gravcomp = 1.0
        link.add_joint(name=f"{side}_joint{i + 1}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       range=list(FR3_LIMITS[i]), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                       armature=0.1, damping=1.0)
        off = child_offsets[i]
        r = 0.06 if i < 4 else 0.045
        if np.linalg.norm(off) > 1e-6:
            link.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, *off], size=[r, 0, 0],
                          rgba=light if i % 2 == 0 else dark, **vis)
        else:
            link.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], rgba=light, **vis)
        parent = link
    c, s = np.cos(-np.pi / 8), np.sin(-np.pi / 8)  # hand is mounted rotated by -45 deg about z
    hand = parent.add_body(name=f"{side}_hand", pos=[0, 0, FLANGE_D], quat=[c, 0, 0, s])
    hand.gravcomp = 1.0
    phys = dict(contype=PHYS_CONTYPE, conaffinity=PHYS_CONAFFINITY, condim=4, friction=[1.0, 0.01, 0.001])
    hand.add_geom(name=f"{side}_palm", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, 0.04],
                  size=[0.025, 0.095, 0.025], rgba=dark, mass=0.6, **phys)
    hand.add_site(name=f"{side}_tcp", pos=[0, 0, TCP_OFFSET], size=[0.005, 0, 0], rgba=[1, 0, 0, 0.5],
                  group=3)
    fx, fy, fz = FINGER_HALF
    pad = dict(contype=PHYS_CONTYPE, conaffinity=PHYS_CONAFFINITY, condim=4, friction=[1.5, 0.02, 0.002],
               solref=[0.01, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2.0])
    for k, sign in (("a", 1.0), ("b", -1.0)):
        f = hand.add_body(name=f"{side}_finger_{k}", pos=[0, 0, TCP_OFFSET])
        f.gravcomp = 1.0
        f.add_joint(name=f"{side}_finger_{k}_joint", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, sign, 0],
                    range=[0.0, GRIPPER_MAX / 2], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                    armature=0.05, damping=5.0)
        # pad inner face sits at y = sign * (joint + 0): closed fingers touch at the midline
        f.add_geom(name=f"{side}_pad_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, sign * fy, 0],
                   size=[fx, fy, fz], rgba=[0.15, 0.15, 0.15, 1], mass=0.05, **pad)
        f.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, sign * fy, -fz - 0.02], size=[fx, fy, 0.02],
                   rgba=dark, mass=0.02, contype=0, conaffinity=0, group=1)
    wrist = hand.add_camera(name=f"wrist_{side}", pos=[0.06, 0, 0.03], quat=[0, 1, 0, 0])
    wrist.fovy = 70.0
    # actuators: joint position servos (gains scaled per joint group) and one servo per finger
    for i in range(7):
        kp, kv, fr = (2500.0, 150.0, 87.0) if i < 4 else (1200.0, 60.0, 12.0 * 2.5)
        act = spec.add_actuator(name=f"{side}_act{i + 1}", target=f"{side}_joint{i + 1}",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=kv)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-fr, fr]
    for k in ("a", "b"):
        act = spec.add_actuator(name=f"{side}_finger_{k}_act", target=f"{side}_finger_{k}_joint",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=1500.0, kv=30.0)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-25.0, 25.0]
        act.ctrlrange = [0.0, GRIPPER_MAX / 2]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE


def build_station(look: StationLook | None = None,
                  menagerie: str | os.PathLike | Fr3Meshes | None = None) -> mujoco.MjSpec:
    """MjSpec of the empty station (arms, table, cameras, lights); scenarios add their objects.

    Parameters
    ----------
    look : StationLook or None
        Lights, colours, textures and cameras (a condition's visual perturbation); default nominal.
    menagerie : str or os.PathLike or Fr3Meshes or None
        A mujoco_menagerie checkout (or loaded meshes) whose FR3 link meshes are added as
        visual-only geoms; physics is the same with or without them.

    Returns
    -------
    mujoco.MjSpec
        The station spec.
    """
    look = look or StationLook()
    spec = mujoco.MjSpec()
    spec.modelname = "lbmstats_station"
    spec.compiler.degree = False  # all angles in this package are radians
    spec.option.timestep = PHYSICS_DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 5.0
    spec.visual.quality.shadowsize = 0  # shadows off: cheaper offscreen rendering
    spec.visual.headlight.ambient = list(look.ambient)
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=list(look.sky_rgb1),
                     rgb2=list(look.sky_rgb2), width=64, height=64)
    builtin = {"checker": mujoco.mjtBuiltin.mjBUILTIN_CHECKER, "flat": mujoco.mjtBuiltin.mjBUILTIN_FLAT,
               "gradient": mujoco.mjtBuiltin.mjBUILTIN_GRADIENT}[look.table_texture]
    spec.add_texture(name="table_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=builtin,
                     rgb1=list(look.table_rgb1), rgb2=list(look.table_rgb2), width=64, height=64)
    mat = spec.add_material(name="table_mat")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table_tex"
    mat.texrepeat = [6, 6]
    spec.add_texture(name="backdrop_tex", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=list(look.backdrop_rgb1),
                     rgb2=list(look.backdrop_rgb2), width=64, height=64)
    bmat = spec.add_material(name="backdrop_mat")
    bmat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "backdrop_tex"
    bmat.texrepeat = [8, 4]
    wb = spec.worldbody
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0.5, 0, -0.75], size=[3, 3, 0.1],
                rgba=[0.4, 0.4, 0.42, 1], contype=PHYS_CONTYPE, conaffinity=PHYS_CONAFFINITY)
    wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.55, 0, -0.02], size=[0.45, 0.7, 0.02],
                material="table_mat", contype=PHYS_CONTYPE, conaffinity=PHYS_CONAFFINITY, condim=4,
                friction=[1.0, 0.01, 0.001])
    wb.add_geom(name="backdrop", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[-0.6, 0, 0.3], size=[0.01, 1.5, 1.05],
                material="backdrop_mat", contype=0, conaffinity=0)
    for i, lt in enumerate(look.lights):
        light = wb.add_light(name=f"light{i}", pos=list(lt["pos"]), dir=list(lt["dir"]))
        light.diffuse = list(lt["diffuse"])
        light.castshadow = False
        light.specular = [0.1, 0.1, 0.1]
    for name, cam in look.scene_cams.items():
        c = wb.add_camera(name=name, pos=list(cam.eye), quat=list(lookat_quat(cam.eye, cam.target)))
        c.fovy = float(cam.fovy)
    for side in ARMS:
        _add_arm(spec, side)
    for side in ARMS:
        for cam in spec.cameras:
            if cam.name == f"wrist_{side}":
                cam.fovy = float(look.wrist_fovy)
    if menagerie is not None:
        add_fr3_meshes(spec, load_fr3_meshes(menagerie), ARMS)
    return spec
