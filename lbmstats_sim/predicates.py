"""Predicates on the simulator state (evaluated once per control step by the env).

`WorldView` is a read-only view of the MuJoCo state with the scenario's object specs; predicates are
small callables `WorldView -> bool` built by the factories below.
"""
from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from .objects import ObjectSpec

LIFT_HEIGHT = 0.04  # an object counts as lifted when 4 cm above its resting height
# A placed object must stand as it should (docs/sim.md, "Success"): tilt of its resting axis from
# the vertical at most MAX_TILT_DEG; at rest = origin speed below REST_SPEED and angular speed below
# REST_ANGULAR_SPEED (checked by the env for SETTLE_STEPS consecutive control steps).
MAX_TILT_DEG = 20.0
REST_SPEED = 0.02  # m/s
REST_ANGULAR_SPEED = 0.5  # rad/s


class WorldView:
    """Object poses, contacts and grasp state of one MuJoCo model/data pair."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, objects: dict[str, ObjectSpec]):
        self.model, self.data, self.objects = model, data, objects
        self.body = {name: model.body(name).id for name in objects}
        self.finger_bodies = {side: (model.body(f"{side}_finger_a").id, model.body(f"{side}_finger_b").id)
                              for side in ("left", "right")}
        self._pairs: set[tuple[int, int]] = set()

    def refresh(self) -> None:
        """Recompute the set of touching body pairs (call after each control step)."""
        n = self.data.ncon
        if n == 0:
            self._pairs = set()
            return
        geoms = self.data.contact.geom[:n]
        dist = self.data.contact.dist[:n]
        bodies = self.model.geom_bodyid[geoms]
        touching = bodies[dist <= 0.002]
        self._pairs = {(int(min(a, b)), int(max(a, b))) for a, b in touching}

    def touching(self, a: int, b: int) -> bool:
        """Whether bodies `a` and `b` are in contact now.

        Parameters
        ----------
        a, b : int
            MuJoCo body ids.

        Returns
        -------
        bool
            True if some contact pair joins them.
        """
        return (min(a, b), max(a, b)) in self._pairs

    def pos(self, name: str) -> np.ndarray:
        """World position of an object's body origin.

        Parameters
        ----------
        name : str
            A scenario object (body name).

        Returns
        -------
        numpy.ndarray
            (3,), m (a view into the sim data).
        """
        return self.data.xpos[self.body[name]]

    def mat(self, name: str) -> np.ndarray:
        """World rotation matrix of an object's body.

        Parameters
        ----------
        name : str
            A scenario object (body name).

        Returns
        -------
        numpy.ndarray
            (3, 3).
        """
        return self.data.xmat[self.body[name]].reshape(3, 3)

    def grasped_by(self, name: str) -> str | None:
        """Arm whose two fingers both touch the object, else None.

        Parameters
        ----------
        name : str
            A scenario object (body name).

        Returns
        -------
        str or None
            "left", "right" or None.
        """
        b = self.body[name]
        for side, (fa, fb) in self.finger_bodies.items():
            if self.touching(b, fa) and self.touching(b, fb):
                return side
        return None

    def tilt_deg(self, name: str) -> float:
        """Angle between the object's resting axis and the world vertical.

        Cylinders stand on a flat end (axis = body z); boxes may rest on any face (the body axis
        closest to the vertical); capsules lie on their side (0 when the long axis x is horizontal);
        spheres have no orientation (always 0).

        Parameters
        ----------
        name : str
            A scenario object (body name).

        Returns
        -------
        float
            Degrees, in [0, 90].
        """
        shape = self.objects[name].shape
        r = self.mat(name)
        if shape == "sphere":
            return 0.0
        if shape == "capsule":
            return float(np.degrees(np.arcsin(min(1.0, abs(r[2, 0])))))
        if shape == "box":
            c = float(np.max(np.abs(r[2, :])))
        else:
            c = abs(float(r[2, 2]))
        return float(np.degrees(np.arccos(min(1.0, c))))

    def speeds(self, name: str) -> tuple[float, float]:
        """Linear and angular speed of the object, world frame.

        Parameters
        ----------
        name : str
            A scenario object (body name).

        Returns
        -------
        linear : float
            Speed of the body origin, m/s.
        angular : float
            rad/s.
        """
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self.body[name], vel, 0)
        return float(np.linalg.norm(vel[3:])), float(np.linalg.norm(vel[:3]))

    def held_by(self, name: str, side: str) -> bool:
        """Both fingers of the `side` gripper touch the object (another gripper may hold it too).

        Parameters
        ----------
        name : str
            A scenario object (body name).
        side : str
            "left" or "right".

        Returns
        -------
        bool
        """
        b = self.body[name]
        fa, fb = self.finger_bodies[side]
        return self.touching(b, fa) and self.touching(b, fb)

    def touched_by(self, name: str, side: str) -> bool:
        """Some finger of the `side` gripper touches the object.

        Parameters
        ----------
        name : str
            A scenario object (body name).
        side : str
            "left" or "right".

        Returns
        -------
        bool
        """
        b = self.body[name]
        return any(self.touching(b, f) for f in self.finger_bodies[side])

    def lid_angle(self, name: str) -> float:
        """Opening angle of a chest's lid.

        Parameters
        ----------
        name : str
            A chest.

        Returns
        -------
        float
            rad, 0 = shut.
        """
        return float(self.data.qpos[self.model.joint(f"{name}_lid_hinge").qposadr[0]])

    def lid_held_by(self, name: str, side: str) -> bool:
        """Both fingers of the `side` gripper touch the chest's lid (its knob).

        Parameters
        ----------
        name : str
            A chest.
        side : str
            "left" or "right".

        Returns
        -------
        bool
        """
        b = self.model.body(f"{name}_lid").id
        fa, fb = self.finger_bodies[side]
        return self.touching(b, fa) and self.touching(b, fb)

    def finger_contact(self, name: str) -> bool:
        """Some finger of either gripper touches the object.

        Parameters
        ----------
        name : str
            A scenario object (body name).

        Returns
        -------
        bool
        """
        b = self.body[name]
        return any(self.touching(b, f) for pair in self.finger_bodies.values() for f in pair)


Predicate = Callable[[WorldView], bool]


def grasped(obj: str) -> Predicate:
    """Both fingers of one gripper touch `obj`.

    Parameters
    ----------
    obj : str
        The object.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    return lambda w: w.grasped_by(obj) is not None


def grasped_with(obj: str, side: str) -> Predicate:
    """Both fingers of the `side` gripper touch `obj`.

    Parameters
    ----------
    obj : str
        The object.
    side : str
        "left", "right", or "both" (both fingers of each gripper).

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    if side == "both":
        return lambda w: w.held_by(obj, "left") and w.held_by(obj, "right")
    return lambda w: w.held_by(obj, side)


def lifted_with(obj: str, side: str, height: float = LIFT_HEIGHT) -> Predicate:
    """`obj` is held by the `side` gripper (or by both) and `height` above its resting height.

    Parameters
    ----------
    obj : str
        The object.
    side : str
        "left", "right" or "both".
    height : float
        Lift above the resting height, m.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    held = grasped_with(obj, side)
    return lambda w: held(w) and w.pos(obj)[2] > w.objects[obj].rest_z + height


def handed_over(obj: str, side: str, height: float = LIFT_HEIGHT) -> Predicate:
    """`obj` is held by the `side` gripper only (no finger of the other touches it) and `height`
    above its resting height: a mid-air handover has completed.

    Parameters
    ----------
    obj : str
        The object.
    side : str
        The receiving arm.
    height : float
        Lift above the resting height, m.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    other = "right" if side == "left" else "left"

    def pred(w: WorldView) -> bool:
        return (w.held_by(obj, side) and not w.touched_by(obj, other)
                and w.pos(obj)[2] > w.objects[obj].rest_z + height)
    return pred


OPEN_ANGLE = 0.9  # rad (52 deg): a lid at least this far open leaves room to put an object in


def held_open(container: str, side: str, min_angle: float = OPEN_ANGLE) -> Predicate:
    """The chest's lid is held by the `side` gripper and open by at least `min_angle`.

    Parameters
    ----------
    container : str
        A chest.
    side : str
        "left" or "right".
    min_angle : float
        rad.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    return lambda w: w.lid_held_by(container, side) and w.lid_angle(container) >= min_angle


def lifted(obj: str, height: float = LIFT_HEIGHT) -> Predicate:
    """`obj` is grasped and its origin is `height` above its resting height on the table.

    Parameters
    ----------
    obj : str
        The object.
    height : float
        Lift above the resting height, m.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    def pred(w: WorldView) -> bool:
        return w.grasped_by(obj) is not None and w.pos(obj)[2] > w.objects[obj].rest_z + height
    return pred


def upright(obj: str, max_tilt_deg: float = MAX_TILT_DEG) -> Predicate:
    """`obj` rests as it should: its resting axis within `max_tilt_deg` of the vertical.

    Parameters
    ----------
    obj : str
        The object.
    max_tilt_deg : float
        Degrees (see `WorldView.tilt_deg`).

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    return lambda w: w.tilt_deg(obj) <= max_tilt_deg


def at_rest(obj: str, max_speed: float = REST_SPEED, max_angular: float = REST_ANGULAR_SPEED) -> Predicate:
    """`obj` is (momentarily) still: origin speed and angular speed below the thresholds.

    Parameters
    ----------
    obj : str
        The object.
    max_speed : float
        m/s.
    max_angular : float
        rad/s.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    def pred(w: WorldView) -> bool:
        v, om = w.speeds(obj)
        return v < max_speed and om < max_angular
    return pred


def _inside_support(w: WorldView, obj: str, support: str, margin: float) -> bool:
    rel = w.mat(support).T @ (w.pos(obj) - w.pos(support))
    hx, hy = w.objects[support].support_halfextent
    if w.objects[support].shape in ("cylinder", "sphere"):
        return float(np.hypot(rel[0], rel[1])) <= hx - margin
    return abs(rel[0]) <= hx - margin and abs(rel[1]) <= hy - margin


def on(obj: str, support: str, margin: float = 0.0) -> Predicate:
    """`obj` rests on `support`: touching it, centre above its top face and inside its outline, released.

    Parameters
    ----------
    obj : str
        The object.
    support : str
        The supporting object.
    margin : float
        How far inside the support's outline the centre must be, m.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    def pred(w: WorldView) -> bool:
        if w.finger_contact(obj) or not w.touching(w.body[obj], w.body[support]):
            return False
        top = w.pos(support)[2] + w.objects[support].top_z
        return w.pos(obj)[2] > top and _inside_support(w, obj, support, margin)
    return pred


def inside(obj: str, container: str) -> Predicate:
    """`obj` is inside the open container (within its inner walls, below the rim) and released.

    Parameters
    ----------
    obj : str
        The object.
    container : str
        The container.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    def pred(w: WorldView) -> bool:
        if w.finger_contact(obj):
            return False
        c = w.objects[container]
        rel = w.mat(container).T @ (w.pos(obj) - w.pos(container))
        hx, hy = c.support_halfextent
        return abs(rel[0]) <= hx and abs(rel[1]) <= hy and 0.0 < rel[2] < c.size[2] + w.objects[obj].half_height
    return pred


def all_of(*preds: Predicate) -> Predicate:
    """Conjunction of predicates on the same state.

    Parameters
    ----------
    *preds : Predicate
        The predicates.

    Returns
    -------
    Predicate
        WorldView -> bool, evaluated on the current state (not latched).
    """
    return lambda w: all(p(w) for p in preds)
