"""Optional FR3 link meshes from a local mujoco_menagerie checkout, added as visual-only geoms.

Nothing is downloaded: the user points to a checkout folder (argument, `--menagerie PATH` or the
environment variable LBMSTATS_MENAGERIE) laid out like menagerie: `PATH/franka_fr3/fr3.xml` plus its
mesh folder. Which mesh belongs to which link is read from that MJCF (parsed by MuJoCo itself, so
default classes, `meshdir` and angle conventions are honoured): bodies `link0..link7` or
`fr3_link0..fr3_link7`, their mesh geoms and each geom's pos/quat in its body frame.

Assumption: our link frames follow the FR3 modified-DH convention, as menagerie's do (same joint
offsets and x-rotations, link0 = arm base), so a geom pose in a menagerie body frame is used unchanged
in the corresponding station body frame. Collision primitives, masses and joints are untouched: the
meshes have contype = conaffinity = 0 and zero mass, so physics is identical with and without them;
the primitive stand-ins of a meshed link move to a hidden render group.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco

ENV_VAR = "LBMSTATS_MENAGERIE"
MESH_GROUP = 2  # rendered by default (mjvOption shows groups 0-2)
HIDDEN_GROUP = 3  # hidden by default; toggle it in a viewer to see the primitive stand-ins
N_LINKS = 8  # link0 (base) .. link7


@dataclass(frozen=True)
class LinkMesh:
    """One visual mesh geom of FR3 link `link` (0 = base), pose in that link's body frame."""

    link: int
    file: Path
    scale: tuple[float, float, float]
    refpos: tuple[float, float, float]
    refquat: tuple[float, float, float, float]
    inertia: mujoco.mjtMeshInertia  # as in the source MJCF, so a mesh that compiles there compiles here
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Fr3Meshes:
    """Validated FR3 visual meshes of one menagerie checkout."""

    root: Path
    meshes: tuple[LinkMesh, ...]

    @property
    def links(self) -> frozenset[int]:
        return frozenset(m.link for m in self.meshes)


def resolve_menagerie(path: str | os.PathLike | None) -> Path | None:
    """Checkout folder to use: `path`, else $LBMSTATS_MENAGERIE, else None.

    Parameters
    ----------
    path : str or os.PathLike or None
        A mujoco_menagerie checkout; an empty string means none.

    Returns
    -------
    Path or None
        The resolved folder, or None for the primitive arm visuals.
    """
    if path is None:
        path = os.environ.get(ENV_VAR) or None
    if path is None or str(path) == "":
        return None
    return Path(path).expanduser().resolve()


def _link_index(body_name: str) -> int | None:
    for prefix in ("fr3_link", "link"):
        if body_name.startswith(prefix) and body_name[len(prefix):].isdigit():
            i = int(body_name[len(prefix):])
            return i if 0 <= i < N_LINKS else None
    return None


def _parse(xml: Path) -> tuple[LinkMesh, ...]:
    try:
        src = mujoco.MjSpec.from_file(str(xml))
    except ValueError as e:  # mujoco's message spans several lines
        raise ValueError(f"{xml}: cannot parse MJCF: {' '.join(str(e).split())}") from None
    meshdir = Path(src.modelfiledir or xml.parent) / (src.meshdir or "")
    assets = {m.name or Path(m.file).stem: m for m in src.meshes}
    out: list[LinkMesh] = []
    found_links = False
    for body in src.bodies:
        link = _link_index(body.name)
        if link is None:
            continue
        found_links = True
        geoms = [g for g in body.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH]
        visual = [g for g in geoms if g.contype == 0 and g.conaffinity == 0]
        for g in visual or geoms:  # no visual-class geoms: fall back to the body's other meshes
            if g.frame is not None:
                raise ValueError(f"{xml}: body {body.name!r}: mesh geoms inside <frame> are not supported")
            mesh = assets.get(g.meshname)
            if mesh is None or not mesh.file:
                raise ValueError(f"{xml}: body {body.name!r}: geom references unknown mesh {g.meshname!r}")
            quat = src.resolve_orientation(degree=src.compiler.degree, sequence=src.compiler.eulerseq,
                                           orientation=g.alt) \
                if g.alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT else list(g.quat)
            rgba = tuple(g.rgba)
            if g.material:
                rgba = tuple(src.material(g.material).rgba)
            out.append(LinkMesh(link, (meshdir / mesh.file).resolve(), tuple(mesh.scale), tuple(mesh.refpos),
                                tuple(mesh.refquat), mesh.inertia, tuple(g.pos), tuple(float(q) for q in quat), rgba))
    if not found_links:
        raise ValueError(f"{xml}: no FR3 link bodies (link0..link7 or fr3_link0..fr3_link7)")
    if not out:
        raise ValueError(f"{xml}: the FR3 link bodies have no mesh geoms")
    return tuple(out)


def _check_meshes(meshes: tuple[LinkMesh, ...]) -> None:
    """Compile every mesh once so an unreadable or broken file fails here, with its name."""
    for m in meshes:
        if not m.file.is_file():
            raise ValueError(f"menagerie mesh not found: {m.file}")
        if not os.access(m.file, os.R_OK):
            raise ValueError(f"menagerie mesh not readable: {m.file}")
    for f, inertia in sorted({(m.file, m.inertia) for m in meshes}, key=lambda x: (str(x[0]), int(x[1]))):
        spec = mujoco.MjSpec()
        spec.add_mesh(name="m", file=str(f), inertia=inertia)
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="m", contype=0, conaffinity=0,
                                mass=0.0)
        try:
            spec.compile()
        except ValueError as e:
            raise ValueError(f"menagerie mesh {f} cannot be loaded: {' '.join(str(e).split())}") from None


@lru_cache(maxsize=8)
def _load_cached(root: Path, stamp: tuple[float, ...]) -> Fr3Meshes:
    meshes = _parse(root / "franka_fr3" / "fr3.xml")
    _check_meshes(meshes)
    return Fr3Meshes(root, meshes)


def load_fr3_meshes(path: str | os.PathLike | Fr3Meshes) -> Fr3Meshes:
    """Parse and validate `path/franka_fr3/fr3.xml` and its link meshes.

    Results are cached per process (keyed by the files' modification times).

    Parameters
    ----------
    path : str or os.PathLike or Fr3Meshes
        A mujoco_menagerie checkout (Fr3Meshes are returned as they are).

    Returns
    -------
    Fr3Meshes
        The FR3 link meshes.

    Raises
    ------
    ValueError
        One line: missing folder or file, or meshes that do not validate.
    """
    if isinstance(path, Fr3Meshes):
        return path
    root = Path(path).expanduser().resolve()
    if not root.is_dir():
        raise ValueError(f"menagerie folder not found: {root}")
    xml = root / "franka_fr3" / "fr3.xml"
    if not xml.is_file():
        raise ValueError(f"not a mujoco_menagerie checkout: {xml} is missing")
    stamp = (xml.stat().st_mtime,)
    meshes = _parse(xml)  # cheap (no mesh files read); gives the mesh files for the cache key
    stamp += tuple(m.file.stat().st_mtime if m.file.exists() else -1.0 for m in meshes)
    return _load_cached(root, stamp)


def add_fr3_meshes(spec: mujoco.MjSpec, meshes: Fr3Meshes, sides: tuple[str, ...]) -> None:
    """Attach the FR3 link meshes to a station spec as visual-only, massless geoms.

    The meshes go on `<side>_base` (link0) and `<side>_link1..7`; those bodies' primitive geoms
    are hidden (render group 3) but still simulated, so physics is unchanged.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The station spec (modified).
    meshes : Fr3Meshes
        From `load_fr3_meshes`.
    sides : tuple of str
        The arms to dress ("left", "right").
    """
    def key(m: LinkMesh) -> tuple:
        return (str(m.file), m.scale, m.refpos, m.refquat, int(m.inertia))

    names: dict[tuple, str] = {}
    for m in meshes.meshes:
        if key(m) not in names:
            names[key(m)] = f"fr3_mesh{len(names)}"
            spec.add_mesh(name=names[key(m)], file=str(m.file), scale=list(m.scale), refpos=list(m.refpos),
                          refquat=list(m.refquat), inertia=m.inertia)
    for side in sides:
        bodies = {i: spec.body(f"{side}_base" if i == 0 else f"{side}_link{i}") for i in meshes.links}
        for body in bodies.values():
            for g in body.geoms:  # the primitive stand-ins: still simulated, no longer drawn
                g.group = HIDDEN_GROUP
        for m in meshes.meshes:
            bodies[m.link].add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=names[key(m)],
                                    pos=list(m.pos), quat=list(m.quat), rgba=list(m.rgba), contype=0,
                                    conaffinity=0, group=MESH_GROUP, mass=0.0, density=0.0)
