"""Evaluation conditions: nominal and distribution shifts.

A condition is sampled per trial from a seeded stream that depends only on (campaign seed, trial,
condition), never on the policy, so every compared policy sees exactly the same perturbation.

Condition names:
  nominal               nothing changed
  distribution_shift    all appearance kinds of the paper (VISUAL_KINDS) at once
  physical_shift        all physical kinds (PHYSICAL_KINDS) at once
  shift:<k1>,<k2>,...   chosen kinds only, e.g. shift:lighting,scene_camera
Appearance kinds do not change the dynamics (except distractor_objects, which are real bodies on
the table); a state-based policy is therefore unaffected by them. Physical kinds change dynamics
and placements and affect every policy.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .objects import ObjectSpec
from .station import CameraLook, StationLook

VISUAL_KINDS = ("lighting", "background", "table_texture", "distractor_textures", "distractor_objects",
                "scene_camera", "wrist_camera")
PHYSICAL_KINDS = ("object_size", "object_mass", "friction", "placement_range")
OTHER_KINDS = ("language",)
ALL_KINDS = VISUAL_KINDS + PHYSICAL_KINDS + OTHER_KINDS
NAMED = {"nominal": (), "distribution_shift": VISUAL_KINDS, "physical_shift": PHYSICAL_KINDS}


def condition_kinds(condition: str) -> tuple[str, ...]:
    """Perturbation kinds of a condition name.

    Parameters
    ----------
    condition : str
        "nominal", "distribution_shift", "physical_shift", or ``shift:<kind>,...``.

    Returns
    -------
    tuple of str
        The kinds the condition applies (empty for nominal).

    Raises
    ------
    ValueError
        Unknown condition or kind, with the accepted forms.
    """
    if condition in NAMED:
        return NAMED[condition]
    if condition.startswith("shift:"):
        kinds = tuple(k.strip() for k in condition[len("shift:"):].split(",") if k.strip())
        bad = [k for k in kinds if k not in ALL_KINDS]
        if not kinds or bad:
            raise ValueError(f"unknown shift kind(s) {bad or ['<none>']} in {condition!r}; "
                             f"known: {', '.join(ALL_KINDS)}")
        return kinds
    raise ValueError(f"unknown condition {condition!r}; use nominal, distribution_shift, physical_shift "
                     f"or shift:<kind>,... with kinds {', '.join(ALL_KINDS)}")


@dataclass
class Distractor:
    """An extra object on the table that no task refers to."""

    spec: ObjectSpec
    texture_rgb: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


@dataclass
class Perturbation:
    """Everything one trial's condition changes relative to nominal."""

    condition: str = "nominal"
    look: StationLook = field(default_factory=StationLook)
    size_factor: dict[str, float] = field(default_factory=dict)
    mass_factor: dict[str, float] = field(default_factory=dict)
    friction_factor: float = 1.0
    range_factor: float = 1.0
    distractors: list[Distractor] = field(default_factory=list)
    paraphrase: int | None = None  # index into the task's paraphrases

    def apply(self, objects: tuple[ObjectSpec, ...]) -> tuple[ObjectSpec, ...]:
        """Scenario objects with the physical changes applied (fixed objects unchanged).

        Parameters
        ----------
        objects : tuple of ObjectSpec
            The scenario's nominal objects.

        Returns
        -------
        tuple of ObjectSpec
            The objects with this trial's size, mass and friction factors.
        """
        out = []
        for o in objects:
            if o.fixed:
                out.append(o)
                continue
            out.append(o.scaled(self.size_factor.get(o.name, 1.0), self.mass_factor.get(o.name, 1.0),
                                self.friction_factor))
        return tuple(out)


def _rgb(rng: np.random.Generator, lo: float = 0.05, hi: float = 1.0) -> tuple[float, float, float]:
    return tuple(float(v) for v in rng.uniform(lo, hi, 3))  # type: ignore[return-value]


def sample_perturbation(condition: str, objects: tuple[ObjectSpec, ...], n_paraphrases: int,
                        seed: np.random.SeedSequence) -> Perturbation:
    """Draw one trial's perturbation of `condition`.

    Each kind draws from its own child stream of `seed`, so the kinds' values are independent of
    each other and a kind's values do not change when other kinds are added.

    Parameters
    ----------
    condition : str
        The condition name (see `condition_kinds`).
    objects : tuple of ObjectSpec
        The scenario's objects (sizes and masses to perturb).
    n_paraphrases : int
        Number of paraphrases of the task's instruction (the language shift picks one).
    seed : numpy.random.SeedSequence
        Derived from the trial seed and the condition name only (`lbmstats_sim.env.condition_seed`),
        so paired trials of different policies see the same perturbation.

    Returns
    -------
    Perturbation
        Looks, physical factors, distractors and paraphrase of the trial.
    """
    kinds = condition_kinds(condition)
    p = Perturbation(condition=condition)
    look = p.look
    # one child stream per kind keeps the kinds' draws independent of each other
    streams = {k: np.random.default_rng(s) for k, s in zip(ALL_KINDS, seed.spawn(len(ALL_KINDS)))}
    if "lighting" in kinds:
        r = streams["lighting"]
        intensity = float(r.uniform(0.4, 1.6))
        tint = np.array(_rgb(r, 0.5, 1.0))
        look.lights = [dict(light, diffuse=tuple(float(v) for v in
                                                 np.clip(np.array(light["diffuse"]) * intensity * tint, 0, 1)))
                       for light in look.lights]
        direction = r.normal(size=3)
        direction[2] = -abs(direction[2]) - 0.3
        look.lights.append(dict(pos=tuple(float(v) for v in r.uniform([-0.5, -1.5, 0.8], [2.0, 1.5, 2.5])),
                                dir=tuple(float(v) for v in direction / np.linalg.norm(direction)),
                                diffuse=_rgb(r, 0.2, 0.8)))
        look.ambient = tuple(float(v) for v in np.clip(np.array(look.ambient) * r.uniform(0.5, 1.8), 0, 1))
    if "background" in kinds:
        r = streams["background"]
        look.sky_rgb1, look.sky_rgb2 = _rgb(r), _rgb(r)
        look.backdrop_rgb1 = look.backdrop_rgb2 = _rgb(r)
    if "table_texture" in kinds:
        r = streams["table_texture"]
        look.table_texture = str(r.choice(["checker", "gradient", "flat"]))
        look.table_rgb1, look.table_rgb2 = _rgb(r), _rgb(r)
    if "distractor_textures" in kinds:
        r = streams["distractor_textures"]
        look.backdrop_rgb1, look.backdrop_rgb2 = _rgb(r), _rgb(r)
    if "distractor_objects" in kinds:
        r = streams["distractor_objects"]
        for i in range(int(r.integers(1, 4))):
            shape = str(r.choice(["box", "cylinder", "sphere"]))
            size = {"box": tuple(float(v) for v in r.uniform(0.015, 0.03, 3)),
                    "cylinder": (float(r.uniform(0.015, 0.03)), float(r.uniform(0.01, 0.04))),
                    "sphere": (float(r.uniform(0.015, 0.03)),)}[shape]
            tex = (_rgb(r), _rgb(r)) if "distractor_textures" in kinds else None
            p.distractors.append(Distractor(ObjectSpec(f"distractor{i}", shape, size, 0.05, (*_rgb(r), 1.0)), tex))
    if "scene_camera" in kinds:
        r = streams["scene_camera"]
        look.scene_cams = {name: CameraLook(tuple(float(v) for v in np.array(c.eye) + r.normal(0, 0.06, 3)),
                                            tuple(float(v) for v in np.array(c.target) + r.normal(0, 0.03, 3)),
                                            float(c.fovy + r.uniform(-8, 8)))
                           for name, c in look.scene_cams.items()}
    if "wrist_camera" in kinds:
        look.wrist_fovy = float(streams["wrist_camera"].uniform(55, 85))
    movable = [o.name for o in objects if not o.fixed]
    if "object_size" in kinds:
        r = streams["object_size"]
        p.size_factor = {n: float(r.uniform(0.75, 1.25)) for n in movable}
    if "object_mass" in kinds:
        r = streams["object_mass"]
        p.mass_factor = {n: float(r.uniform(3.0, 8.0)) for n in movable}
    if "friction" in kinds:
        p.friction_factor = float(streams["friction"].uniform(0.1, 0.3))
    if "placement_range" in kinds:
        p.range_factor = 1.8
    if "language" in kinds and n_paraphrases:
        p.paraphrase = int(streams["language"].integers(0, n_paraphrases))
    return p


def distractor_region() -> tuple[tuple[float, float], tuple[float, float]]:
    """Where distractors go: the table area around the task objects."""
    return (0.3, 0.75), (-0.4, 0.4)

