"""Optional FR3 meshes from a local menagerie checkout: visual only, physics bitwise unchanged.

The checkout is synthetic (written per test into tmp_path): menagerie's fr3.xml layout (default
classes, meshdir, link0..link7 bodies with menagerie's FR3 frames) with cube meshes in STL and OBJ.
"""
from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest

from lbmstats_sim import make_env  # first: sets MUJOCO_GL=egl before mujoco is imported

# isort: split
import mujoco

from lbmstats_sim.cli import main
from lbmstats_sim.env import LbmSimEnv
from lbmstats_sim.expert import ScriptedExpert
from lbmstats_sim.menagerie import ENV_VAR, HIDDEN_GROUP, MESH_GROUP, load_fr3_meshes
from lbmstats_sim.station import ARM_BASE_POS, ARMS, HOME_Q, build_station

# menagerie's FR3 body frames (pos, quat) of link1..link7 relative to their parents
FR3_FRAMES = [("0 0 0.333", "1 0 0 0"), ("0 0 0", "1 -1 0 0"), ("0 -0.316 0", "1 1 0 0"),
              ("0.0825 0 0", "1 1 0 0"), ("-0.0825 0.384 0", "1 -1 0 0"), ("0 0 0", "1 1 0 0"),
              ("0.088 0 0", "1 1 0 0")]
H = 0.02  # cube half size (m)


def _cube() -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    v = np.array([[x, y, z] for x in (-H, H) for y in (-H, H) for z in (-H, H)])
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return v, faces


def _write_stl(path: Path) -> None:
    v, faces = _cube()
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *v[a], *v[b], *v[c], 0) for a, b, c in faces)
    path.write_bytes(b"\0" * 80 + struct.pack("<I", len(faces)) + body)


def _write_obj(path: Path) -> None:
    v, faces = _cube()
    lines = [f"v {x} {y} {z}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def make_checkout(root: Path) -> Path:
    """Menagerie-like checkout: link0..link7, one visual mesh each (plus one collision mesh on link1)."""
    fr3 = root / "franka_fr3"
    (fr3 / "assets").mkdir(parents=True)
    meshes = []
    for i in range(7):
        ext = "obj" if i % 2 else "stl"
        (_write_obj if ext == "obj" else _write_stl)(fr3 / "assets" / f"link{i}.{ext}")
        meshes.append(f'<mesh file="link{i}.{ext}"/>')
    # link7: an open, zero-volume mesh that only compiles with the source's inertia="shell"
    (fr3 / "assets" / "link7.obj").write_text("v 0 0 0\nv .03 0 0\nv 0 .03 0\nv .03 .03 0\nf 1 2 3\nf 2 4 3\n")
    meshes.append('<mesh file="link7.obj" inertia="shell"/>')
    meshes.append('<mesh name="link1_coll" file="link1.obj"/>')

    def geom(i: int) -> str:
        # link3 uses euler degrees and link5 axisangle: orientations must be resolved as MuJoCo does
        orient = {3: 'euler="90 0 30"', 5: 'axisangle="0 1 0 45"'}.get(i, 'quat="1 0 0 0"')
        return f'<geom mesh="link{i}" material="m{i % 2}" class="visual" pos="0.01 {0.002 * i} 0.03" {orient}/>'

    xml = "".join(f'<body name="fr3_link{i}" pos="{p}" quat="{q}"><inertial pos="0 0 0" mass="1" '
                  f'diaginertia=".01 .01 .01"/><joint name="fr3_joint{i}" axis="0 0 1"/>{geom(i)}'
                  + ('<geom mesh="link1_coll" class="collision"/>' if i == 1 else "")
                  for i, (p, q) in enumerate(FR3_FRAMES, start=1))
    xml += "</body>" * 7
    (fr3 / "fr3.xml").write_text(f"""<mujoco model="fr3">
  <compiler angle="degree" meshdir="assets"/>
  <default><default class="fr3">
    <default class="visual"><geom type="mesh" group="2" contype="0" conaffinity="0"/></default>
    <default class="collision"><geom type="mesh" group="3" mass="0" density="0"/></default>
  </default></default>
  <asset><material name="m0" rgba=".2 .2 .2 1"/><material name="m1" rgba="1 1 1 1"/>{''.join(meshes)}</asset>
  <worldbody><body name="base" childclass="fr3"><body name="fr3_link0">{geom(0)}{xml}</body></body></worldbody>
</mujoco>
""")
    return root


@pytest.fixture
def checkout(tmp_path: Path) -> Path:
    return make_checkout(tmp_path / "menagerie")


def _mesh_geoms(m: mujoco.MjModel) -> np.ndarray:
    return np.flatnonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_MESH)


def test_meshes_are_visual_only_and_dynamics_parameters_unchanged(checkout):
    meshes = load_fr3_meshes(checkout)
    assert sorted(meshes.links) == list(range(8)) and len(meshes.meshes) == 8  # visual meshes only
    plain, meshed = build_station().compile(), build_station(menagerie=checkout).compile()
    ids = _mesh_geoms(meshed)
    assert len(_mesh_geoms(plain)) == 0 and len(ids) == 8 * len(ARMS)
    assert np.all(meshed.geom_contype[ids] == 0) and np.all(meshed.geom_conaffinity[ids] == 0)
    assert np.all(meshed.geom_group[ids] == MESH_GROUP)
    for side in ARMS:
        for name in [f"{side}_base"] + [f"{side}_link{i}" for i in range(1, 8)]:
            b = meshed.body(name).id
            own = np.flatnonzero(meshed.geom_bodyid == b)
            assert np.sum(meshed.geom_type[own] == mujoco.mjtGeom.mjGEOM_MESH) == 1, name
            prim = own[meshed.geom_type[own] != mujoco.mjtGeom.mjGEOM_MESH]
            assert len(prim) >= 1 and np.all(meshed.geom_group[prim] == HIDDEN_GROUP), name
    # every dynamics quantity the integrator sees is bitwise equal
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat",
                  "dof_armature", "dof_damping", "actuator_gainprm", "actuator_biasprm", "jnt_range"):
        assert getattr(plain, field).tobytes() == getattr(meshed, field).tobytes(), field
    assert plain.ngeom + 8 * len(ARMS) == meshed.ngeom


def test_mesh_poses_follow_menagerie_frames(checkout):
    """At the same joint angles each mesh geom has the same pose relative to the arm base as in the
    menagerie model itself (checks our FR3 frames = menagerie's and the geom pos/quat handling)."""
    ref = mujoco.MjSpec.from_file(str(checkout / "franka_fr3" / "fr3.xml")).compile()
    rd = mujoco.MjData(ref)
    rd.qpos[:7] = HOME_Q
    mujoco.mj_kinematics(ref, rd)
    m = build_station(menagerie=checkout).compile()
    d = mujoco.MjData(m)
    for side in ARMS:
        for i in range(7):
            d.qpos[m.joint(f"{side}_joint{i + 1}").qposadr[0]] = HOME_Q[i]
    mujoco.mj_kinematics(m, d)
    ref_ids = [g for g in _mesh_geoms(ref) if ref.geom_contype[g] == 0]
    for side in ARMS:
        ours = [g for g in _mesh_geoms(m) if m.body(m.geom_bodyid[g]).name.startswith(side)]
        assert len(ours) == len(ref_ids) == 8
        for g, r in zip(ours, ref_ids):
            np.testing.assert_allclose(d.geom_xpos[g] - ARM_BASE_POS[side], rd.geom_xpos[r], atol=1e-9)
            np.testing.assert_allclose(d.geom_xmat[g], rd.geom_xmat[r], atol=1e-9)


def _rollout(task: str, seed: int, steps: int, menagerie) -> tuple[np.ndarray, dict]:
    env = LbmSimEnv(task, menagerie=menagerie)
    obs, info = env.reset(seed=seed)
    pol = ScriptedExpert()
    pol.reset(obs["instruction"], seed)
    traj = []
    for _ in range(steps):
        obs, _r, te, tr, info = env.step(pol.act(obs))
        traj.append(np.concatenate([obs["proprio"], obs["objects"], env.data.qpos, env.data.qvel]))
        if te or tr:
            break
    assert (env.meshes is not None) == (menagerie != "")
    return np.stack(traj), info


def test_same_seed_same_outcome_with_and_without_meshes(checkout):
    a, info_a = _rollout("mug_on_coaster", 3, 200, "")
    b, info_b = _rollout("mug_on_coaster", 3, 200, checkout)
    assert a.shape == b.shape and a.tobytes() == b.tobytes()
    for k in ("success", "milestones", "milestone_steps", "task_completion", "sim_time", "mj_warnings"):
        assert info_a[k] == info_b[k], k
    assert info_a["success"]  # a full successful episode was compared, not a prefix


def test_environment_variable_is_the_default_and_empty_string_disables(checkout, monkeypatch):
    monkeypatch.setenv(ENV_VAR, str(checkout))
    assert make_env("mug_on_coaster").meshes is not None
    assert LbmSimEnv("mug_on_coaster", menagerie="").meshes is None
    monkeypatch.delenv(ENV_VAR)
    assert make_env("mug_on_coaster").meshes is None


def test_render_draws_the_meshes(checkout):
    envs = [LbmSimEnv("mug_on_coaster", menagerie=x) for x in ("", checkout)]
    for env in envs:
        env.reset(seed=0)
    try:
        imgs = [env.render_camera("scene_left", (96, 128)) for env in envs]
    except (RuntimeError, mujoco.FatalError) as e:  # no EGL/OSMesa context on this host
        pytest.skip(f"offscreen rendering unavailable: {type(e).__name__}: {e}")
    finally:
        for env in envs:
            env.close()
    assert imgs[0].shape == imgs[1].shape == (96, 128, 3)
    assert np.mean(np.any(imgs[0] != imgs[1], axis=2)) > 0.005  # the arms look different


def _break(root: Path, what: str) -> None:
    fr3 = root / "franka_fr3"
    if what == "no_xml":
        (fr3 / "fr3.xml").unlink()
    elif what == "broken_mesh":
        (fr3 / "assets" / "link2.stl").write_bytes(b"\0" * 80 + struct.pack("<I", 1000) + b"junk")
    elif what == "missing_mesh":
        (fr3 / "assets" / "link4.stl").unlink()
    elif what == "bad_xml":
        (fr3 / "fr3.xml").write_text("<mujoco><worldbody><body name='x'></worldbody>")
    elif what == "no_links":
        (fr3 / "fr3.xml").write_text("<mujoco><worldbody><body name='x'/></worldbody></mujoco>")


@pytest.mark.parametrize("what, msg", [("no_folder", "menagerie folder not found"),
                                       ("no_xml", "fr3.xml is missing"),
                                       ("broken_mesh", "link2.stl cannot be loaded"),
                                       ("missing_mesh", "mesh not found"),
                                       ("bad_xml", "cannot parse MJCF"),
                                       ("no_links", "no FR3 link bodies")])
def test_bad_checkouts_give_one_line_errors_and_cli_exit_2(tmp_path, what, msg, capsys):
    root = tmp_path / "nothing" if what == "no_folder" else make_checkout(tmp_path / "m")
    _break(root, what)
    with pytest.raises(ValueError, match=msg) as e:
        load_fr3_meshes(root)
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match=msg):
        LbmSimEnv("mug_on_coaster", menagerie=root)
    capsys.readouterr()
    rc = main(["render", "--task", "mug_on_coaster", "--out", str(tmp_path / "x.png"), "--menagerie", str(root)])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("lbmstats-sim: error: ") and msg in err and err.count("\n") == 1
    assert not (tmp_path / "x.png").exists()


def test_cli_run_and_render_with_menagerie(checkout, tmp_path, monkeypatch, capsys):
    """Same campaign with and without --menagerie: equal outcomes (config hash included)."""
    import pandas as pd

    from lbmstats_sim.campaign import OUTCOME_COLUMNS

    monkeypatch.setenv(ENV_VAR, "")  # the CLI exports the checkout; monkeypatch restores it afterwards
    tables = []
    for name, extra in (("plain", []), ("meshes", ["--menagerie", str(checkout)])):
        out = tmp_path / f"{name}.parquet"
        rc = main(["run", "-t", "mug_on_coaster", "-n", "1", "-s", "5", "-e", "serial", "-o", str(out), *extra])
        assert rc == 0, capsys.readouterr().err
        tables.append(pd.read_parquet(out))
    assert os.environ[ENV_VAR] == str(checkout.resolve())
    cols = [c for c in OUTCOME_COLUMNS if c in tables[0].columns and "time" not in c]
    pd.testing.assert_frame_equal(tables[0][cols], tables[1][cols])
    rc = main(["render", "-t", "mug_on_coaster", "-o", str(tmp_path / "ic.png"), "--size", "64x48",
               "--menagerie", str(checkout)])
    assert rc == 0 and (tmp_path / "ic.png").stat().st_size > 100
