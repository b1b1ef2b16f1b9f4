"""Gymnasium environment: one task of one scenario under one condition, controlled at 10 Hz.

Action (float32, shape (20,)), all poses in the station base frame (= MuJoCo world frame):
  [0:3]   left TCP xyz          [3:9]   left TCP rot6d (first two rows of R, row-major)
  [9:12]  right TCP xyz         [12:18] right TCP rot6d
  [18]    left gripper width (m, 0..0.08)   [19] right gripper width
  A rot6d whose rows are zero, parallel or non-finite is refused (ValueError; the rollout records
  an infra_failure): see lbmstats.action_observation for the one decoding rule.
Observation dict:
  proprio (29,): left xyz+rot6d, right xyz+rot6d, right-relative-to-left xyz+rot6d, gripper widths (2)
  objects (120,): observation layout 2 (OBS_LAYOUT_VERSION): one fixed slot per object name of the
    station's vocabulary (OBJECT_VOCABULARY, the union of all scenarios' objects), each slot
    xyz(3) + rot6d(6) + present(1); objects not in this scene have present = 0 and zeros, so slot i
    is the same object in every scene. Distractors have no slot.
  instruction: str;  images/<camera>: uint8 (H, W, 3) for each requested camera
The layout (sizes, slices, vocabulary, rot6d) is `lbmstats.action_observation`, shared with the policy.
Optional FR3 link meshes from a local menagerie checkout (`menagerie=`, default $LBMSTATS_MENAGERIE)
are visual only: outcomes are bitwise the same with and without them (lbmstats_sim.menagerie).
"""
from __future__ import annotations

import os
import string
import zlib
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from lbmstats.action_observation import (
    ACTION_DIM,
    GRIPPERS,
    LEFT_POS,
    LEFT_ROT,
    OBJECTS_DIM,
    PROPRIO_DIM,
    RIGHT_POS,
    RIGHT_ROT,
    encode_objects,
    matrix_to_rot6d,
    rot6d_to_matrix,
)

from .conditions import Perturbation, distractor_region, sample_perturbation
from .ik import ArmIK
from .menagerie import Fr3Meshes, load_fr3_meshes, resolve_menagerie
from .objects import add_object
from .predicates import WorldView
from .scenarios import Region, sample_placements
from .station import (
    ARMS,
    CAMERAS,
    CONTROL_HZ,
    GRIPPER_MAX,
    HOME_Q,
    PHYSICS_DT,
    build_station,
)
from .tasks import SETTLE_STEPS, Task, get_task

INSTRUCTION_CHARSET = string.ascii_letters + string.digits + " ,.:;'-_!?()"
SUBSTEPS = int(round(1.0 / (CONTROL_HZ * PHYSICS_DT)))
INTERP_SEGMENTS = 5  # joint-target interpolation segments per control step (SUBSTEPS divisible by it)
WORKSPACE_LO = np.array([0.05, -0.75, 0.022])  # TCP target clipping box (keeps fingertips off the table)
WORKSPACE_HI = np.array([0.95, 0.75, 0.9])


def stable_hash(text: str) -> int:
    """Process-independent 32-bit hash of a string (Python's hash() is salted per process).

    Parameters
    ----------
    text : str
        The string.

    Returns
    -------
    int
        CRC-32 of its UTF-8 bytes.
    """
    return zlib.crc32(text.encode("utf-8"))


def ic_seed(trial_seed: int, scenario: str) -> np.random.SeedSequence:
    """Initial-condition stream: depends on the trial seed and the scenario only (not the policy).

    Parameters
    ----------
    trial_seed : int
        The trial seed.
    scenario : str
        The scenario name.

    Returns
    -------
    numpy.random.SeedSequence
        The stream the object placements are drawn from.
    """
    return np.random.SeedSequence([int(trial_seed), stable_hash(scenario)])


def condition_seed(trial_seed: int, condition: str) -> np.random.SeedSequence:
    """Perturbation stream: depends on the trial seed and the condition only (not the policy).

    Parameters
    ----------
    trial_seed : int
        The trial seed.
    condition : str
        The condition name.

    Returns
    -------
    numpy.random.SeedSequence
        The stream `sample_perturbation` draws from.
    """
    return np.random.SeedSequence([int(trial_seed), stable_hash(condition), 1])


def home_action() -> np.ndarray:
    """Action that holds both arms at the home pose with open grippers."""
    from .station import build_station as _bs  # local: avoids a module-level compile

    m = _bs().compile()
    d = mujoco.MjData(m)
    out = []
    for side in ARMS:
        ik = ArmIK(m, side)
        p, r = ik.fk(d, HOME_Q)
        out.append(np.concatenate([p, matrix_to_rot6d(r)]))
    return np.concatenate(out + [np.array([GRIPPER_MAX, GRIPPER_MAX])]).astype(np.float32)


class LbmSimEnv(gym.Env):
    """A rollout of `task` under `condition`. reset(seed=s) fixes the initial condition and the
    condition's perturbation as a function of s alone, so equal seeds give equal episodes."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(self, task: str, condition: str = "nominal", *, image_size: tuple[int, int] | None = None,
                 cameras: tuple[str, ...] = (), seed: int | None = None,
                 menagerie: str | os.PathLike | Fr3Meshes | None = None):
        # optional FR3 visual meshes (default: $LBMSTATS_MENAGERIE; "" = none); never changes physics
        root = menagerie if isinstance(menagerie, Fr3Meshes) else resolve_menagerie(menagerie)
        self.meshes: Fr3Meshes | None = load_fr3_meshes(root) if root is not None else None
        self.task: Task = get_task(task)
        sample_perturbation(condition, self.task.scenario.objects, 0, np.random.SeedSequence(0))  # validates
        self.condition = condition
        bad = [c for c in cameras if c not in CAMERAS]
        if bad:
            raise ValueError(f"unknown camera(s) {bad}; known: {', '.join(CAMERAS)}")
        if cameras and image_size is None:
            image_size = (128, 128)
        self.cameras = tuple(cameras)
        self.image_size = tuple(image_size) if image_size else None
        self._ctor_seed = seed
        spaces: dict[str, gym.Space] = {
            "proprio": gym.spaces.Box(-np.inf, np.inf, (PROPRIO_DIM,), np.float32),
            "objects": gym.spaces.Box(-np.inf, np.inf, (OBJECTS_DIM,), np.float32),
            "instruction": gym.spaces.Text(256, charset=INSTRUCTION_CHARSET),
        }
        for c in self.cameras:
            h, w = self.image_size  # type: ignore[misc]
            spaces[f"images/{c}"] = gym.spaces.Box(0, 255, (h, w, 3), np.uint8)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Box(-np.inf, np.inf, (ACTION_DIM,), np.float32)
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._renderer: mujoco.Renderer | None = None
        self._render_model: mujoco.MjModel | None = None
        self._model_key: str | None = None

    # ------------------------------------------------------------------ building
    def _build(self, trial_seed: int) -> None:
        scen = self.task.scenario
        pert: Perturbation = sample_perturbation(self.condition, scen.objects, len(self.task.paraphrases),
                                                 condition_seed(trial_seed, self.condition))
        objects = pert.apply(scen.objects)
        rng_ic = np.random.default_rng(ic_seed(trial_seed, scen.name))
        placements = sample_placements(objects, scen.regions, rng_ic, scen.clearance, pert.range_factor)
        dis_specs = tuple(d.spec for d in pert.distractors)
        if dis_specs:
            dx, dy = distractor_region()
            rng_d = np.random.default_rng(condition_seed(trial_seed, self.condition + "/distractors"))
            avoid = [(placements[o.name][0], o.footprint) for o in objects]
            placements.update(sample_placements(dis_specs, {d.name: Region(dx, dy) for d in dis_specs}, rng_d,
                                                0.02, avoid=avoid))
        key = repr((objects, pert.look, pert.distractors))
        if key != self._model_key:
            self._compile(objects, pert)
            self._model_key = key
        m = self.model
        # fixed bodies are positioned in the model, free bodies through qpos (set in reset)
        for o in objects:
            if o.fixed:
                pos, yaw = placements[o.name]
                bid = m.body(o.name).id
                m.body_pos[bid] = pos
                m.body_quat[bid] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        self.perturbation = pert
        self.objects = {o.name: o for o in objects}
        self.placements = placements
        self.world = WorldView(self.model, self.data, self.objects)
        self.iks = {side: ArmIK(self.model, side) for side in ARMS}
        self._scratch = mujoco.MjData(self.model)
        self._arm_act = {side: np.array([self.model.actuator(f"{side}_act{i + 1}").id for i in range(7)])
                         for side in ARMS}
        self._finger_act = {side: np.array([self.model.actuator(f"{side}_finger_{k}_act").id for k in "ab"])
                            for side in ARMS}
        self._finger_q = {side: np.array([self.model.joint(f"{side}_finger_{k}_joint").qposadr[0] for k in "ab"])
                          for side in ARMS}
        self._tcp = {side: self.model.site(f"{side}_tcp").id for side in ARMS}
        self._milestones = self.task.milestones()
        self._milestone_names = self.task.milestone_names
        self._success = self.task.success()

    def _compile(self, objects, pert: Perturbation) -> None:
        """Compile the station with all objects at a canonical pose; the trial's placement is applied
        afterwards, so a model reused across trials is identical to a freshly compiled one."""
        spec = build_station(pert.look, menagerie=self.meshes)
        for o in objects:
            add_object(spec.worldbody, o, np.array([0.5, 0.0, o.rest_z]), 0.0)
        for d in pert.distractors:
            mat = None
            if d.texture_rgb is not None:
                tex = spec.add_texture(name=f"{d.spec.name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D,
                                       builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=list(d.texture_rgb[0]),
                                       rgb2=list(d.texture_rgb[1]), width=32, height=32)
                mt = spec.add_material(name=f"{d.spec.name}_mat")
                mt.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
                mt.texrepeat = [3, 3]
                mat = mt.name
            add_object(spec.worldbody, d.spec, np.array([0.5, 0.0, d.spec.rest_z]), 0.0, material=mat)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._free_qadr = {b: self.model.joint(f"{b}_free").qposadr[0]
                           for b in [o.name for o in objects if not o.fixed] + [d.spec.name for d in pert.distractors]}

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Build the trial's scene from `seed` and place the arms at home.

        Initial condition and perturbation are functions of the seed (and scenario, condition) only.

        Parameters
        ----------
        seed : int or None
            The trial seed; None uses the constructor's seed once, then a draw of the env's generator.
        options : dict or None
            Ignored (Gymnasium API).

        Returns
        -------
        obs : dict
            proprio (29,), objects (OBJECTS_DIM,), instruction, and images/<camera> (H, W, 3) uint8 when
            cameras are rendered (lbmstats.action_observation).
        info : dict
            milestones (latched), milestones_now, milestone_steps, task_completion (fraction of
            milestones reached), sim_time, step, mj_warnings and trial_seed.
        """
        super().reset(seed=seed)
        if seed is None:
            seed = self._ctor_seed if self._ctor_seed is not None else int(self.np_random.integers(0, 2**31 - 1))
            self._ctor_seed = None
        self.trial_seed = int(seed)
        self._build(self.trial_seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for name, adr in self._free_qadr.items():
            pos, yaw = self.placements[name]
            d.qpos[adr:adr + 3] = pos
            d.qpos[adr + 3:adr + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        for side in ARMS:
            d.qpos[self.iks[side].qadr] = HOME_Q
            d.ctrl[self._arm_act[side]] = HOME_Q
            d.ctrl[self._finger_act[side]] = GRIPPER_MAX / 2
            d.qpos[self._finger_q[side]] = GRIPPER_MAX / 2
        self.q_cmd = {side: HOME_Q.copy() for side in ARMS}
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, nstep=25)  # let contacts settle (objects start exactly on the table)
        self.steps = 0
        self.milestone_steps = [-1] * len(self._milestones)
        self._settled = 0  # consecutive control steps at which the success state held
        self.instruction = (self.task.instruction if self.perturbation.paraphrase is None
                            else self.task.paraphrases[self.perturbation.paraphrase])
        self.world.refresh()
        self.n_warnings = 0
        return self._obs(), self._info(False)

    def step(self, action: np.ndarray):
        """One 10 Hz control step: IK towards the commanded TCP poses, then the physics substeps.

        Success = all milestones reached and the success state held for SETTLE_STEPS control steps.

        Parameters
        ----------
        action : numpy.ndarray
            Shape (20,): per arm TCP xyz (m, clipped to the workspace) and rot6d, then the gripper
            widths (m, clipped to [0, GRIPPER_MAX]).

        Returns
        -------
        obs : dict
            As `reset`.
        reward : float
            1.0 on success, else 0.0.
        terminated : bool
            Success.
        truncated : bool
            The task's timeout without success.
        info : dict
            As `reset`, with ``success`` and ``mj_warnings`` (MuJoCo's cumulative warning count).

        Raises
        ------
        RuntimeError, ValueError
            step() before reset(); an action of the wrong shape, with NaN or inf, or with a
            degenerate rot6d (DegenerateRotationError, a ValueError).
        """
        if self.model is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have shape ({ACTION_DIM},), got {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError("action contains NaN or inf")
        m, d = self.model, self.data
        q_prev = {side: self.q_cmd[side].copy() for side in ARMS}
        widths = a[GRIPPERS].tolist()
        for i, (side, pos, rot) in enumerate(zip(ARMS, (LEFT_POS, RIGHT_POS), (LEFT_ROT, RIGHT_ROT))):
            # clipping as np.clip does (a is finite), with less overhead: this runs every control step
            p_des = np.minimum(np.maximum(a[pos], WORKSPACE_LO), WORKSPACE_HI)
            r_des = rot6d_to_matrix(a[rot])
            self.q_cmd[side] = self.iks[side].solve(self._scratch, self.q_cmd[side], p_des, r_des)
            d.ctrl[self._finger_act[side]] = min(max(widths[i], 0.0), GRIPPER_MAX) / 2
        # joint targets ramp linearly over the control period (no 10 Hz jerks in the servos)
        per = SUBSTEPS // INTERP_SEGMENTS
        for k in range(1, INTERP_SEGMENTS + 1):
            f = k / INTERP_SEGMENTS
            for side in ARMS:
                d.ctrl[self._arm_act[side]] = q_prev[side] + f * (self.q_cmd[side] - q_prev[side])
            mujoco.mj_step(m, d, nstep=per)
        self.steps += 1
        self.world.refresh()
        info = self._info(False)  # latches milestones at this step
        holds = all(s >= 0 for s in self.milestone_steps) and bool(self._success(self.world))
        self._settled = self._settled + 1 if holds else 0
        success = self._settled >= SETTLE_STEPS
        info["success"] = success
        terminated = success
        truncated = (not terminated) and self.steps >= self.task.timeout_steps
        if terminated or truncated or self.steps % 10 == 0:
            # MuJoCo's warning counters are cumulative: checking now and then misses nothing
            self.n_warnings = int(sum(w.number for w in d.warning))
        info["mj_warnings"] = self.n_warnings
        return self._obs(), float(success), terminated, truncated, info

    # ------------------------------------------------------------------ observations
    def _update_milestones(self) -> list[bool]:
        """Current truth of each milestone; latch those that hold now and whose predecessor has
        latched (milestones count in task order)."""
        now = []
        for k, (_name, pred) in enumerate(self._milestones):
            v = bool(pred(self.world))
            now.append(v)
            if v and self.milestone_steps[k] < 0 and (k == 0 or self.milestone_steps[k - 1] >= 0):
                self.milestone_steps[k] = self.steps
        return now

    def _info(self, success: bool) -> dict[str, Any]:
        now = self._update_milestones()
        reached = [s >= 0 for s in self.milestone_steps]
        return {
            "success": success,
            "milestones": dict(zip(self._milestone_names, reached)),
            "milestones_now": now,
            "milestone_steps": list(self.milestone_steps),
            # = float(np.mean(reached)) (a count over n), without the array round trip
            "task_completion": sum(reached) / len(reached) if reached else float("nan"),
            "sim_time": float(self.data.time),
            "step": self.steps,
            "mj_warnings": self.n_warnings,
            "trial_seed": self.trial_seed,
        }

    def tcp_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Measured TCP position and rotation matrix of one arm (base frame).

        Parameters
        ----------
        side : str
            "left" or "right".

        Returns
        -------
        position : numpy.ndarray
            Shape (3,), m.
        rotation : numpy.ndarray
            Shape (3, 3).
        """
        sid = self._tcp[side]
        return self.data.site_xpos[sid].copy(), self.data.site_xmat[sid].reshape(3, 3).copy()

    def _obs(self) -> dict[str, Any]:
        d = self.data
        (pl, rl), (pr, rr) = self.tcp_pose("left"), self.tcp_pose("right")
        rel_p = rl.T @ (pr - pl)
        rel_r = rl.T @ rr
        widths = [float(d.qpos[self._finger_q[s]].sum()) for s in ARMS]
        proprio = np.concatenate([pl, matrix_to_rot6d(rl), pr, matrix_to_rot6d(rr), rel_p, matrix_to_rot6d(rel_r), widths])
        objs = encode_objects({o.name: (self.world.pos(o.name), self.world.mat(o.name))
                               for o in self.task.scenario.objects})
        obs: dict[str, Any] = {"proprio": proprio.astype(np.float32), "objects": objs.astype(np.float32),
                               "instruction": self.instruction}
        for cam in self.cameras:
            obs[f"images/{cam}"] = self.render_camera(cam)
        return obs

    def render_camera(self, camera: str, size: tuple[int, int] | None = None) -> np.ndarray:
        """RGB image of one camera at the current state (offscreen, no shadows).

        Parameters
        ----------
        camera : str
            A station camera.
        size : tuple of (int, int) or None
            (H, W) in pixels; default the env's image size, else (128, 128).

        Returns
        -------
        numpy.ndarray
            (H, W, 3) uint8.

        Raises
        ------
        RuntimeError
            mujoco was imported before lbmstats_sim without MUJOCO_GL.
        """
        h, w = size or self.image_size or (128, 128)
        import lbmstats_sim

        if lbmstats_sim.GL_SET_TOO_LATE:
            raise RuntimeError("mujoco was imported before lbmstats_sim without MUJOCO_GL: set MUJOCO_GL=egl "
                               "(or osmesa) in the environment, or import lbmstats_sim first")
        if self._renderer is None or self._render_model is not self.model or \
                (self._renderer.height, self._renderer.width) != (h, w):
            self.close_renderer()
            self._renderer = mujoco.Renderer(self.model, h, w)
            self._render_model = self.model
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render().copy()

    def render(self):  # gymnasium API: first scene camera
        return self.render_camera(self.cameras[0] if self.cameras else "scene_left")

    def close_renderer(self) -> None:
        """Free the offscreen renderer (a later render makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
            self._render_model = None

    def close(self) -> None:
        self.close_renderer()
