"""Primitive-geom objects of the scenarios (no mesh files needed).

Every object body has its origin at the centre of its footprint on the table plane's normal axis:
for solid objects the geometric centre, for open containers (`bin`) and flat supports the centre of
the bottom/body. `rest_z` is the height of the origin when the object rests on the table (z = 0).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

# geom collision groups: bit 0 = everything physical (table, objects, fingers); arm links use none.
PHYS_CONTYPE = 1
PHYS_CONAFFINITY = 1
TRAY_HX = 0.07  # nominal tray half depth; TRAY_HANDLE is given for it and scales with the tray
TRAY_HANDLE = (0.03, 0.012)  # handle half extents (x, y) of a nominal tray
CHEST_LID_HALF_THICKNESS = 0.004
CHEST_KNOB = (0.015, 0.01, 0.02)  # knob half extents (x, y, z); its centre 1.5 cm in from the -y edge
CHEST_LID_MAX = 1.4  # rad
CHEST_LID_MASS = 0.15  # kg
CHEST_LID_STIFFNESS = 0.1  # N m / rad, towards shut


@dataclass(frozen=True)
class ObjectSpec:
    """One scenario object.

    shape: cylinder (size=(radius, half_height)), sphere (radius,), box (hx, hy, hz),
    capsule lying along the body x axis (radius, half_length), bin (hx, hy, wall_height, wall),
    shelf (hx, hy, height) - a fixed platform,
    tray (hx, hy, plate half thickness, handle half height) - a flat plate (origin at its centre)
    with an upright handle (TRAY_HANDLE half extents in x and y) on the plate at each end of its y
    axis; it is wider than the gripper opens across both axes, so it is lifted by two grippers, one
    on each handle,
    chest (hx, hy, wall_height, wall) - a bin with a lid (body `<name>_lid`) hinged along its +y top
    edge (joint `<name>_lid_hinge`, 0 = shut, opening upwards to CHEST_LID_MAX rad) with a knob at the
    -y edge; a spring and the lid's weight shut it whenever nothing holds it. Must be `fixed`.
    """

    name: str
    shape: str
    size: tuple[float, ...]
    mass: float
    rgba: tuple[float, float, float, float]
    friction: float = 1.4
    fixed: bool = False

    @property
    def rest_z(self) -> float:
        """Height of the body origin when resting on the table top (z = 0)."""
        s = self.size
        if self.shape == "cylinder":
            return s[1]
        if self.shape in ("sphere", "capsule"):
            return s[0]
        if self.shape == "box":
            return s[2]
        if self.shape == "tray":
            return s[2]
        if self.shape in ("bin", "chest", "shelf"):
            return 0.0
        raise ValueError(f"unknown shape {self.shape!r}")

    @property
    def half_height(self) -> float:
        """Half of the vertical extent (solid objects); full height for bins and shelves; the plate's
        half thickness for trays (the plate is what rests on a support)."""
        s = self.size
        if self.shape in ("bin", "chest", "shelf"):
            return s[2]
        return self.rest_z

    @property
    def top_z(self) -> float:
        """Height of the top surface above the body origin (support surface for 'on')."""
        s = self.size
        if self.shape in ("bin", "chest"):
            return s[3]  # inner floor
        if self.shape == "shelf":
            return s[2]
        return self.half_height

    @property
    def footprint(self) -> float:
        """Radius of a circle that contains the object's footprint (for non-overlap sampling)."""
        s = self.size
        if self.shape in ("cylinder", "sphere"):
            return s[0]
        if self.shape == "capsule":
            return s[1] + s[0]
        if self.shape in ("box", "bin", "chest", "shelf", "tray"):
            return float(np.hypot(s[0], s[1]))
        raise ValueError(f"unknown shape {self.shape!r}")

    @property
    def support_halfextent(self) -> tuple[float, float]:
        """Half extents (x, y) of the region onto which another object can be placed."""
        s = self.size
        if self.shape in ("cylinder", "sphere"):
            return (s[0], s[0])
        if self.shape in ("bin", "chest"):
            return (s[0] - s[3], s[1] - s[3])
        return (s[0], s[1])

    def grasp_width(self) -> float:
        """Object width between the fingers for a top-down grasp across the body y axis.

        Returns
        -------
        float
            The width in m.

        Raises
        ------
        ValueError
            The object's shape is not graspable.
        """
        s = self.size
        if self.shape in ("cylinder", "sphere", "capsule"):
            return 2 * s[0]
        if self.shape == "box":
            return 2 * s[1]
        if self.shape == "tray":
            return 2 * TRAY_HANDLE[1] * self.size[0] / TRAY_HX  # one handle, across the tray's y axis
        raise ValueError(f"{self.name} ({self.shape}) is not graspable")

    def handle_offset(self) -> tuple[float, float]:
        """Tray only: (y, z) of the +y handle's centre in the body frame (the -y handle mirrors it)."""
        hx, hy, t, hh = self.size
        k = hx / TRAY_HX  # handle extents scale with the tray (object_size shift)
        return hy - TRAY_HANDLE[1] * k, t + hh

    def scaled(self, factor: float, mass_factor: float = 1.0, friction_factor: float = 1.0) -> ObjectSpec:
        """Copy with all lengths scaled (physical distribution shift).

        Parameters
        ----------
        factor : float
            Length factor.
        mass_factor : float
            Mass factor.
        friction_factor : float
            Sliding-friction factor.

        Returns
        -------
        ObjectSpec
            The scaled copy.
        """
        return dataclasses.replace(
            self,
            size=tuple(float(v * factor) for v in self.size),
            mass=float(self.mass * mass_factor),
            friction=float(self.friction * friction_factor),
        )


def _add_bin_geoms(body: mujoco.MjsBody, obj: ObjectSpec, common: dict, geoms: list) -> None:
    hx, hy, h, w = obj.size[:4]
    geoms.append(body.add_geom(name=f"{obj.name}_floor", type=mujoco.mjtGeom.mjGEOM_BOX,
                               pos=[0, 0, w / 2], size=[hx, hy, w / 2], **common))
    for i, (px, py, sx, sy) in enumerate([(hx - w / 2, 0, w / 2, hy), (-hx + w / 2, 0, w / 2, hy),
                                         (0, hy - w / 2, hx, w / 2), (0, -hy + w / 2, hx, w / 2)]):
        geoms.append(body.add_geom(name=f"{obj.name}_wall{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                   pos=[px, py, h / 2], size=[sx, sy, h / 2], **common))


def chest_knob_offset(obj: ObjectSpec) -> np.ndarray:
    """Centre of a chest's knob in its lid's frame (origin on the hinge axis, lid shut = chest frame).

    Parameters
    ----------
    obj : ObjectSpec
        A chest.

    Returns
    -------
    numpy.ndarray
        (3,), m.
    """
    hy = obj.size[1]
    return np.array([0.0, -2 * hy + 0.015, 2 * CHEST_LID_HALF_THICKNESS + CHEST_KNOB[2]])


def chest_knob_world(obj: ObjectSpec, pos: np.ndarray, rot: np.ndarray, angle: float) -> np.ndarray:
    """World position of a chest's knob centre with the lid open by `angle`.

    Parameters
    ----------
    obj : ObjectSpec
        A chest.
    pos : numpy.ndarray
        The chest's position (3,), m.
    rot : numpy.ndarray
        The chest's rotation (3, 3).
    angle : float
        Lid opening, rad.

    Returns
    -------
    numpy.ndarray
        (3,), m.
    """
    c, s = np.cos(angle), np.sin(angle)
    k = chest_knob_offset(obj)
    in_lid = np.array([k[0], c * k[1] + s * k[2], -s * k[1] + c * k[2]])  # rotation about -x by angle
    return pos + rot @ (np.array([0.0, obj.size[1], obj.size[2]]) + in_lid)


def add_object(parent: mujoco.MjsBody, obj: ObjectSpec, pos: np.ndarray, yaw: float,
               material: str | None = None) -> mujoco.MjsBody:
    """Add the object's body (free joint unless fixed) and collision geoms under `parent`.

    Parameters
    ----------
    parent : mujoco.MjsBody
        The body to attach to (the world body).
    obj : ObjectSpec
        The object.
    pos : numpy.ndarray
        Initial position (3,), m.
    yaw : float
        Initial yaw about z, rad.
    material : str or None
        A material of the spec, or None for the object's colour.

    Returns
    -------
    mujoco.MjsBody
        The new body.

    Raises
    ------
    ValueError
        A chest that is not fixed, or an unknown shape.
    """
    quat = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    body = parent.add_body(name=obj.name, pos=list(pos), quat=quat)
    if not obj.fixed:
        body.add_freejoint(name=f"{obj.name}_free")
    # priority 1: contacts with fingers and table use the object's friction (MuJoCo otherwise takes
    # the max of both geoms, and a friction shift of the object would have no effect)
    common = dict(rgba=list(obj.rgba), friction=[obj.friction, 0.01, 0.001], condim=4, priority=1,
                  contype=PHYS_CONTYPE, conaffinity=PHYS_CONAFFINITY)
    if material is not None:
        common["material"] = material
    s = obj.size
    geoms = []
    if obj.shape == "cylinder":
        geoms.append(body.add_geom(name=f"{obj.name}_g", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                   size=[s[0], s[1], 0], **common))
    elif obj.shape == "sphere":
        common["condim"] = 6  # rolling friction keeps a sphere from spinning out of the grasp
        geoms.append(body.add_geom(name=f"{obj.name}_g", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                   size=[s[0], 0, 0], **common))
    elif obj.shape == "box":
        geoms.append(body.add_geom(name=f"{obj.name}_g", type=mujoco.mjtGeom.mjGEOM_BOX,
                                   size=list(s), **common))
    elif obj.shape == "capsule":
        geoms.append(body.add_geom(name=f"{obj.name}_g", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                                   fromto=[-s[1], 0, 0, s[1], 0, 0], size=[s[0], 0, 0], **common))
    elif obj.shape == "bin":
        _add_bin_geoms(body, obj, common, geoms)
    elif obj.shape == "tray":
        hx, hy, t, hh = s
        geoms.append(body.add_geom(name=f"{obj.name}_plate", type=mujoco.mjtGeom.mjGEOM_BOX,
                                   size=[hx, hy, t], **common))
        hy_handle, z_handle = obj.handle_offset()
        k = hx / TRAY_HX
        for i, sign in enumerate((1.0, -1.0)):
            geoms.append(body.add_geom(name=f"{obj.name}_handle{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                       pos=[0, sign * hy_handle, z_handle],
                                       size=[TRAY_HANDLE[0] * k, TRAY_HANDLE[1] * k, hh], **common))
    elif obj.shape == "chest":
        if not obj.fixed:
            raise ValueError(f"{obj.name}: a chest must be fixed")
        _add_bin_geoms(body, obj, common, geoms)
        hx, hy, h, _w = s
        lid = body.add_body(name=f"{obj.name}_lid", pos=[0, hy, h])
        lid.add_joint(name=f"{obj.name}_lid_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[-1, 0, 0],
                      range=[0.0, CHEST_LID_MAX], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                      stiffness=CHEST_LID_STIFFNESS, springref=0.0, damping=0.05, armature=0.002)
        t = CHEST_LID_HALF_THICKNESS
        lid.add_geom(name=f"{obj.name}_lid_g", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, -hy, t],
                     size=[hx, hy, t], mass=CHEST_LID_MASS * 0.85, **common)
        lid.add_geom(name=f"{obj.name}_knob", type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(chest_knob_offset(obj)),
                     size=list(CHEST_KNOB), mass=CHEST_LID_MASS * 0.15, **common)
    elif obj.shape == "shelf":
        hx, hy, h = s
        geoms.append(body.add_geom(name=f"{obj.name}_g", type=mujoco.mjtGeom.mjGEOM_BOX,
                                   pos=[0, 0, h / 2], size=[hx, hy, h / 2], **common))
    else:
        raise ValueError(f"unknown shape {obj.shape!r}")
    if not obj.fixed:
        # explicit mass; inertia follows from the geoms scaled to this mass
        total_vol_mass = obj.mass
        for g in geoms:
            g.mass = total_vol_mass / len(geoms)
    return body
