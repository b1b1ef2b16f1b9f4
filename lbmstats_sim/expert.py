"""Scripted expert: a pick-and-place state machine on privileged object poses.

The expert reads the task from the instruction, then for each step of the task picks the object
with the arm on that side of the table (by the midpoint of pick and place), grasps it top-down,
lifts, carries it above the target, lowers, releases and retreats. The idle arm holds its home
pose. It uses the *nominal* object geometry of the scenario (it is tuned to nominal conditions).

A handover step (Step.is_handover) runs two-arm phases: the pick arm grasps the bar-like object
HANDOVER_OFFSET from its centre along its long (body x) axis, lifts it to a handover point between
the arms, the place arm grasps the other end top-down, the pick arm opens and withdraws upwards,
and the place arm then carries, lowers and releases it with the single-arm phases.
A two-handed step (Step.is_two_handed, a tray) grasps the tray's two handles at once, the left arm
the handle on its side, lifts, carries and lowers it with both arms moving in step, and releases.
A hold-and-act step (Step.opener) first has the opener grasp the chest's knob and swing the lid
open along its arc to OPEN_TO rad; it holds it there while the other arm does the single-arm
pick-and-place phases (dropping the object on the chest's side away from the lid), then lets go.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lbmstats.action_observation import matrix_to_rot6d, object_slot, rot6d_to_matrix

from .objects import chest_knob_world
from .rotations import rot_z, yaw_of
from .station import ARMS, GRIPPER_MAX
from .tasks import Step, Task, task_of_instruction

DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down, fingers closing along world y at yaw 0
SPEED = 0.05  # m per control step (0.5 m/s)
CARRY_SPEED = 0.035  # while holding an object
APPROACH_H = 0.10
POS_TOL = 0.012
CLOSE_STEPS = 6
OPEN_STEPS = 4
HANDOVER_OFFSET = 0.035  # each gripper holds the object this far from its centre (m)
HANDOVER_POINT = np.array([0.45, 0.0, 0.20])  # object centre during the handover (base frame)
OPEN_TO = 1.25  # rad the opener swings a chest's lid to
OPEN_RATE = 0.08  # rad per control step along the lid's arc
DROP_OFFSET = 0.02  # m: the object is dropped this far from the chest's centre, away from the hinge


def grip_rot(yaw: float) -> np.ndarray:
    """Top-down gripper orientation with yaw about world z.

    Parameters
    ----------
    yaw : float
        rad.

    Returns
    -------
    numpy.ndarray
        (3, 3) rotation matrix.
    """
    return rot_z(yaw) @ DOWN


@dataclass
class _ArmCmd:
    pos: np.ndarray
    yaw: float
    width: float


class ScriptedExpert:
    """Policy protocol implementation (reset/act) of the scripted expert."""

    def __init__(self) -> None:
        self.task: Task | None = None
        self.home: dict[str, np.ndarray] = {}

    def reset(self, instruction: str, seed: int) -> None:
        """Start the state machine on the instruction's task (the expert is deterministic: `seed` is unused).

        Parameters
        ----------
        instruction : str
            The episode's language instruction (names the task).
        seed : int
            The trial seed; the policy's own randomness in this episode is a function of it alone.
        """
        self.task = task_of_instruction(instruction)
        self.set_task(self.task)

    def set_task(self, task: Task) -> None:
        """(Re)start the state machine on `task` (degraded variants may swap the task).

        Parameters
        ----------
        task : Task
            The task whose steps to execute.
        """
        self.task = task
        self.names = [o.name for o in task.scenario.objects]
        self.specs = {o.name: o for o in task.scenario.objects}
        self.step_idx = 0
        self.phase = "start"
        self.phase_steps = 0
        self.home = {}
        self.cmd: dict[str, _ArmCmd] = {}
        self.side = "left"
        self.max_off = 0.04  # largest object-TCP offset the carry phase corrects for
        self.holding = False  # the idle arm holds a lid open (not sent home)

    # -------------------------------------------------------------- helpers
    def _obj(self, objs: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        pos, r6, _present = object_slot(objs, name)
        return pos.astype(float), rot6d_to_matrix(r6)

    def _grasp_yaw(self, name: str, rot: np.ndarray, objs: np.ndarray) -> float:
        """Gripper yaw for a top-down grasp: along the object's axes where the shape requires it, and
        among the admissible yaws the one whose palm (long along the closing direction) points most
        away from the nearest other object."""
        shape = self.specs[name].shape
        p = self._obj(objs, name)[0][:2]
        others = [self._obj(objs, n)[0][:2] for n in self.names if n != name and self.specs[n].shape != "shelf"]
        u = None
        if others:
            near = min(others, key=lambda q: float(np.hypot(*(q - p))))
            if np.hypot(*(near - p)) > 1e-6:
                u = (near - p) / np.hypot(*(near - p))
        if shape in ("sphere", "cylinder"):
            if u is None:
                return 0.0
            c = np.array([-u[1], u[0]])  # closing direction perpendicular to the neighbour direction
            cands = [float(np.arctan2(c[0], -c[1]))]
        else:
            base = yaw_of(rot)
            cands = [base, base + np.pi / 2] if shape == "box" else [base]
        def wrap(y: float) -> float:
            return float((y + np.pi / 2) % np.pi - np.pi / 2)
        cands = [wrap(y) for y in cands]
        if u is None or len(cands) == 1:
            return cands[0]
        # closing direction of yaw y is (sin y, -cos y); prefer it perpendicular to u
        return min(cands, key=lambda y: abs(np.sin(y) * u[0] - np.cos(y) * u[1]))

    def _place_z(self, step: Step, target_pos: np.ndarray) -> float:
        obj, tgt = self.specs[step.obj], self.specs[step.target]
        if step.relation == "in":
            return target_pos[2] + tgt.size[2] + obj.half_height + 0.015
        return target_pos[2] + tgt.top_z + obj.half_height + 0.012

    @staticmethod
    def _tcp(proprio: np.ndarray, side: str) -> np.ndarray:
        o = 0 if side == "left" else 9
        return proprio[o:o + 3].astype(float)

    def _move(self, side: str, target: np.ndarray, yaw: float, width: float, proprio: np.ndarray) -> bool:
        """Command a rate-limited move; True once the measured TCP is within POS_TOL of target."""
        cur = self.cmd[side].pos
        d = target - cur
        n = np.linalg.norm(d)
        # speed ramps down near the target (held objects are not flung at the end of a move)
        v = min(SPEED if width > 0 else CARRY_SPEED, 0.4 * n + 0.004)
        nxt = target if n <= v else cur + d * (v / n)
        self.cmd[side] = _ArmCmd(nxt, yaw, width)
        return bool(np.linalg.norm(self._tcp(proprio, side) - target) < POS_TOL)

    def _action(self) -> np.ndarray:
        parts = []
        for side in ARMS:
            c = self.cmd[side]
            parts += [c.pos, matrix_to_rot6d(grip_rot(c.yaw))]
        parts.append(np.array([self.cmd["left"].width, self.cmd["right"].width]))
        return np.concatenate(parts).astype(np.float32)

    def _next(self, phase: str) -> None:
        self.phase, self.phase_steps = phase, 0

    # -------------------------------------------------------------- policy
    def act(self, obs: dict) -> np.ndarray:
        """The next action of the pick/place/handover/open state machine.

        Parameters
        ----------
        obs : dict
            The current observation.

        Returns
        -------
        numpy.ndarray
            The action, float32 of shape (20,): per arm the TCP position (m) and rot6d, then the two gripper widths (m) (lbmstats.action_observation).
        """
        assert self.task is not None, "reset() first"
        proprio, objs = np.asarray(obs["proprio"]), np.asarray(obs["objects"])
        if not self.cmd:
            for side in ARMS:
                self.home[side] = self._tcp(proprio, side)
                self.cmd[side] = _ArmCmd(self.home[side].copy(), 0.0, GRIPPER_MAX)
        self.phase_steps += 1
        if self.step_idx >= len(self.task.steps):
            for side in ARMS:
                self._move(side, self.home[side], 0.0, GRIPPER_MAX, proprio)
            return self._action()
        step = self.task.steps[self.step_idx]
        opos, orot = self._obj(objs, step.obj)
        tpos, trot = self._obj(objs, step.target)
        if step.opener:
            if not self.holding:
                self._open_lid(step, tpos, trot, proprio)
                return self._action()
            tpos = tpos + trot @ np.array([0.0, -DROP_OFFSET, 0.0])
        if step.is_two_handed:
            self._two_handed(step, opos, orot, tpos, proprio)
            return self._action()
        if step.is_handover and self.phase.startswith(("start", "h_")):
            self._handover(step, opos, orot, proprio)
            return self._action()
        if self.phase == "start":
            self.side = "left" if (opos[1] + tpos[1]) / 2 >= 0 else "right"
            if step.pick_arm in ARMS:
                self.side = step.pick_arm
            self.grasp_yaw = self._grasp_yaw(step.obj, orot, objs)
            self._next("pregrasp")
        s, other = self.side, ("right" if self.side == "left" else "left")
        if not self.holding:
            self._move(other, self.home[other], 0.0, GRIPPER_MAX, proprio)
        if self.phase in ("pregrasp", "descend"):
            self.grasp_z = max(float(opos[2]), 0.025)  # frozen once the gripper closes
        grasp_z = self.grasp_z
        above = np.array([opos[0], opos[1], grasp_z + APPROACH_H])
        carry_z = max(self._place_z(step, tpos) + APPROACH_H, grasp_z + APPROACH_H)
        if self.phase == "pregrasp":
            self.grasp_yaw = self._grasp_yaw(step.obj, orot, objs)
            if step.opener:  # palm across the chest's hinge axis, clear of the open lid and the opener
                self.grasp_yaw = self.lid_yaw
            if self._move(s, above, self.grasp_yaw, GRIPPER_MAX, proprio) or self.phase_steps > 40:
                self._next("descend")
        elif self.phase == "descend":
            target = np.array([opos[0], opos[1], grasp_z])
            if self._move(s, target, self.grasp_yaw, GRIPPER_MAX, proprio) or self.phase_steps > 20:
                self._next("close")
        elif self.phase == "close":
            self.cmd[s] = _ArmCmd(self.cmd[s].pos, self.grasp_yaw, 0.0)
            if self.phase_steps >= CLOSE_STEPS:
                self.lift_xy = self.cmd[s].pos[:2].copy()
                self._next("lift")
        elif self.phase == "lift":
            target = np.array([*self.lift_xy, carry_z])
            if self._move(s, target, self.grasp_yaw, 0.0, proprio) or self.phase_steps > 20:
                self._next("carry")
        elif self.phase == "carry":
            # closed loop on the held object: aim the object (not the TCP) at the target
            off = opos[:2] - self._tcp(proprio, s)[:2]
            off = off if np.linalg.norm(off) < self.max_off else np.zeros(2)
            self.place_xy = tpos[:2] - off
            target = np.array([*self.place_xy, carry_z])
            if self._move(s, target, self.grasp_yaw, 0.0, proprio) or self.phase_steps > 40:
                self._next("lower")
        elif self.phase == "lower":
            target = np.array([*self.place_xy, self._place_z(step, tpos)])
            if self._move(s, target, self.grasp_yaw, 0.0, proprio) or self.phase_steps > 20:
                self._next("release")
        elif self.phase == "release":
            self.cmd[s] = _ArmCmd(self.cmd[s].pos, self.grasp_yaw, GRIPPER_MAX)
            if self.phase_steps >= OPEN_STEPS:
                self.retreat = self.cmd[s].pos + np.array([0, 0, APPROACH_H])
                self._next("retreat")
        elif self.phase == "retreat":
            if self._move(s, self.retreat, self.grasp_yaw, GRIPPER_MAX, proprio) or self.phase_steps > 15:
                self.step_idx += 1
                self.max_off = 0.04
                self.holding = False  # the opener lets go of the lid with the next command
                self._next("start")
        return self._action()

    def _open_lid(self, step: Step, tpos: np.ndarray, trot: np.ndarray, proprio: np.ndarray) -> None:
        """Opener phases: grasp the chest's knob top-down and swing the lid open along its arc."""
        side, spec = step.opener, self.specs[step.target]
        assert side is not None
        other = "right" if side == "left" else "left"
        self._move(other, self.home[other], 0.0, GRIPPER_MAX, proprio)
        if self.phase == "start":
            # fingers close along the chest's x axis: the knob turns about it as the lid opens
            self.lid_yaw = float((yaw_of(trot) + np.pi / 2 + np.pi / 2) % np.pi - np.pi / 2)
            self._next("o_pregrasp")
        grip = np.array([0.0, 0.0, 0.01])  # grasp 1 cm above the knob's centre (pads clear of the lid)
        knob = chest_knob_world(spec, tpos, trot, 0.0) + grip
        if self.phase == "o_pregrasp":
            if self._move(side, knob + [0, 0, APPROACH_H], self.lid_yaw, GRIPPER_MAX, proprio) \
                    or self.phase_steps > 40:
                self._next("o_descend")
        elif self.phase == "o_descend":
            if self._move(side, knob, self.lid_yaw, GRIPPER_MAX, proprio) or self.phase_steps > 20:
                self._next("o_close")
        elif self.phase == "o_close":
            self.cmd[side] = _ArmCmd(self.cmd[side].pos, self.lid_yaw, 0.0)
            if self.phase_steps >= CLOSE_STEPS:
                self._next("o_open")
        elif self.phase == "o_open":
            angle = min(OPEN_TO, OPEN_RATE * self.phase_steps)
            target = chest_knob_world(spec, tpos, trot, angle) + grip
            self.cmd[side] = _ArmCmd(target, self.lid_yaw, 0.0)
            if angle >= OPEN_TO and self.phase_steps > OPEN_TO / OPEN_RATE + 5:
                self.holding = True
                self._next("start")

    def _move_both(self, targets: dict[str, np.ndarray], yaw: float, width: float, proprio: np.ndarray) -> bool:
        done = [self._move(side, targets[side], yaw, width, proprio) for side in ARMS]
        return all(done)

    def _two_handed(self, step: Step, opos: np.ndarray, orot: np.ndarray, tpos: np.ndarray,
                    proprio: np.ndarray) -> None:
        """Phases of a two-handed lift: each gripper on one handle, the arms moving in step."""
        spec, tgt = self.specs[step.obj], self.specs[step.target]
        hy, hz = spec.handle_offset()
        if self.phase == "start":
            self._next("b_pregrasp")
        if self.phase in ("b_pregrasp", "b_descend"):
            self.grasp_yaw = yaw_of(orot)
            handles = [opos + orot @ np.array([0.0, sign * hy, hz + 0.005]) for sign in (1.0, -1.0)]
            handles.sort(key=lambda p: -p[1])  # the left arm takes the handle on its side (y > 0)
            self.grasp_pts = dict(zip(ARMS, handles))
        up = np.array([0.0, 0.0, APPROACH_H])
        if self.phase == "b_pregrasp":
            if self._move_both({s: p + up for s, p in self.grasp_pts.items()}, self.grasp_yaw, GRIPPER_MAX,
                               proprio) or self.phase_steps > 40:
                self._next("b_descend")
        elif self.phase == "b_descend":
            if self._move_both(self.grasp_pts, self.grasp_yaw, GRIPPER_MAX, proprio) or self.phase_steps > 20:
                self._next("b_close")
        elif self.phase == "b_close":
            for side in ARMS:
                self.cmd[side] = _ArmCmd(self.cmd[side].pos, self.grasp_yaw, 0.0)
            if self.phase_steps >= CLOSE_STEPS:
                self.lift_pts = {side: self.cmd[side].pos + up for side in ARMS}
                self._next("b_lift")
        elif self.phase == "b_lift":
            if self._move_both(self.lift_pts, self.grasp_yaw, 0.0, proprio) or self.phase_steps > 25:
                shift = np.array([*(tpos[:2] - opos[:2]), 0.0])
                self.carry_pts = {side: p + shift for side, p in self.lift_pts.items()}
                # handles end up above the target's top face: tray plate on it, a little clearance
                place_z = tpos[2] + tgt.top_z + spec.rest_z + hz + 0.005 + 0.008
                self.lower_pts = {side: np.array([p[0], p[1], place_z]) for side, p in self.carry_pts.items()}
                self._next("b_carry")
        elif self.phase == "b_carry":
            if self._move_both(self.carry_pts, self.grasp_yaw, 0.0, proprio) or self.phase_steps > 50:
                self._next("b_lower")
        elif self.phase == "b_lower":
            if self._move_both(self.lower_pts, self.grasp_yaw, 0.0, proprio) or self.phase_steps > 25:
                self._next("b_release")
        elif self.phase == "b_release":
            for side in ARMS:
                self.cmd[side] = _ArmCmd(self.cmd[side].pos, self.grasp_yaw, GRIPPER_MAX)
            if self.phase_steps >= OPEN_STEPS:
                self.retreat_pts = {side: self.cmd[side].pos + up for side in ARMS}
                self._next("b_retreat")
        elif self.phase == "b_retreat":
            if self._move_both(self.retreat_pts, self.grasp_yaw, GRIPPER_MAX, proprio) or self.phase_steps > 15:
                self.step_idx += 1
                self._next("start")

    def _handover(self, step: Step, opos: np.ndarray, orot: np.ndarray, proprio: np.ndarray) -> None:
        """Two-arm phases of a handover step, up to the place arm holding the object alone."""
        giver, taker = step.pick_arm, step.place_arm
        assert giver is not None and taker is not None
        axis = orot[:2, 0] / max(float(np.linalg.norm(orot[:2, 0])), 1e-9)
        axis = axis if axis[0] >= 0 else -axis  # the giver holds the far (+x) end, the taker the near end
        yaw = float(np.arctan2(axis[1], axis[0]))  # closing direction perpendicular to the long axis
        d = HANDOVER_OFFSET
        if self.phase == "start":
            self.side = giver
            self.grasp_yaw = yaw
            self._next("h_pregrasp")
        if self.phase in ("h_pregrasp", "h_descend"):
            self.grasp_z = max(float(opos[2]), 0.025)
            self.grasp_yaw = yaw
        pick = np.array([*(opos[:2] + d * axis), self.grasp_z])
        if self.phase not in ("h_take_above", "h_take_descend", "h_take_close", "h_release", "h_withdraw"):
            self._move(taker, self.home[taker], 0.0, GRIPPER_MAX, proprio)
        if self.phase == "h_pregrasp":
            if self._move(giver, pick + [0, 0, APPROACH_H], self.grasp_yaw, GRIPPER_MAX, proprio) \
                    or self.phase_steps > 40:
                self._next("h_descend")
        elif self.phase == "h_descend":
            if self._move(giver, pick, self.grasp_yaw, GRIPPER_MAX, proprio) or self.phase_steps > 20:
                self._next("h_close")
        elif self.phase == "h_close":
            self.cmd[giver] = _ArmCmd(self.cmd[giver].pos, self.grasp_yaw, 0.0)
            if self.phase_steps >= CLOSE_STEPS:
                self.lift_xy = self.cmd[giver].pos[:2].copy()
                self._next("h_lift")
        elif self.phase == "h_lift":
            target = np.array([*self.lift_xy, HANDOVER_POINT[2]])
            if self._move(giver, target, self.grasp_yaw, 0.0, proprio) or self.phase_steps > 20:
                self._next("h_present")
        elif self.phase == "h_present":
            # the object's centre to the handover point, the giver's grip HANDOVER_OFFSET beyond it
            off = self._tcp(proprio, giver) - opos
            off = off if np.linalg.norm(off[:2]) < 0.06 else np.array([*(d * axis), 0.0])
            target = HANDOVER_POINT + np.array([off[0], off[1], 0.0])
            if (self._move(giver, target, self.grasp_yaw, 0.0, proprio) and self.phase_steps > 3) \
                    or self.phase_steps > 50:
                self._next("h_take_above")
        elif self.phase == "h_take_above":
            take = np.array([*(opos[:2] - d * axis), opos[2] + APPROACH_H])
            if self._move(taker, take, yaw, GRIPPER_MAX, proprio) or self.phase_steps > 40:
                self._next("h_take_descend")
        elif self.phase == "h_take_descend":
            take = np.array([*(opos[:2] - d * axis), opos[2]])
            if self._move(taker, take, yaw, GRIPPER_MAX, proprio) or self.phase_steps > 20:
                self.take_yaw = yaw
                self._next("h_take_close")
        elif self.phase == "h_take_close":
            self.cmd[taker] = _ArmCmd(self.cmd[taker].pos, self.take_yaw, 0.0)
            if self.phase_steps >= CLOSE_STEPS:
                self._next("h_release")
        elif self.phase == "h_release":
            self.cmd[giver] = _ArmCmd(self.cmd[giver].pos, self.grasp_yaw, GRIPPER_MAX)
            if self.phase_steps >= OPEN_STEPS:
                self.retreat = self.cmd[giver].pos + np.array([0, 0, APPROACH_H])
                self._next("h_withdraw")
        elif self.phase == "h_withdraw":
            if self._move(giver, self.retreat, self.grasp_yaw, GRIPPER_MAX, proprio) or self.phase_steps > 15:
                # the place arm finishes with the single-arm phases; the giver goes home meanwhile
                self.side, self.grasp_yaw, self.max_off = taker, self.take_yaw, 0.06
                self._next("carry")
