"""Scenarios: the objects on the table and the initial-condition distribution they share.

All tasks of one scenario draw initial conditions from the same sampler, so a scene alone does
not say which task is asked ("visually ambiguous"); only the instruction does.
The `objects` observation has one fixed slot per object name of the station's vocabulary
(`lbmstats.action_observation.OBJECT_VOCABULARY`, the union of the scenarios' objects below), so
every object of every scenario must have a slot there, and one name means one object (the same
spec) in every scenario; `check_vocabulary` enforces both at import. Adding an object means a new
slot, hence a new observation layout version.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lbmstats.action_observation import OBJECT_VOCABULARY

from .objects import ObjectSpec

TABLE_X = (0.12, 0.98)  # usable table-top extent for placements (m)
TABLE_Y = (-0.65, 0.65)


@dataclass(frozen=True)
class Region:
    """Uniform placement region of one object: x, y ranges (m) and yaw range (rad)."""

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float] = (-np.pi, np.pi)

    def widened(self, factor: float) -> Region:
        """Region grown about its centre by `factor` (placement-range distribution shift), clipped to the table.

        Parameters
        ----------
        factor : float
            Factor on the x and y half-ranges (yaw range unchanged).

        Returns
        -------
        Region
            The widened region.
        """
        def grow(r: tuple[float, float], lim: tuple[float, float]) -> tuple[float, float]:
            c, h = (r[0] + r[1]) / 2, (r[1] - r[0]) / 2 * factor
            return (max(c - h, lim[0]), min(c + h, lim[1]))
        return Region(grow(self.x, TABLE_X), grow(self.y, TABLE_Y), self.yaw)


@dataclass(frozen=True)
class Scenario:
    """A scene: ordered objects with placement regions; `clearance` = min gap between footprints."""

    name: str
    objects: tuple[ObjectSpec, ...]
    regions: dict[str, Region]
    clearance: float = 0.03

    def object(self, name: str) -> ObjectSpec:
        """The scenario's object of that name.

        Parameters
        ----------
        name : str
            The object name.

        Returns
        -------
        ObjectSpec
            The object.

        Raises
        ------
        KeyError
            The scenario has no such object.
        """
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"scenario {self.name} has no object {name!r}")


class SamplingError(RuntimeError):
    """Rejection sampling found no collision-free initial condition."""


def sample_placements(objects: tuple[ObjectSpec, ...], regions: dict[str, Region], rng: np.random.Generator,
                      clearance: float, range_factor: float = 1.0, max_tries: int = 2000,
                      avoid: list[tuple[np.ndarray, float]] | None = None,
                      ) -> dict[str, tuple[np.ndarray, float]]:
    """Rejection-sample (xyz, yaw) per object: uniform in its region, footprints separated by `clearance`.

    Objects are drawn in order; a draw whose footprint circle comes closer than `clearance` to an
    earlier one (or to a circle in `avoid`) is rejected; after 50 rejections of one object the whole
    configuration restarts. The result is a draw from the uniform distribution on
    non-interpenetrating configurations (up to the small restart bias). Objects rest on the table.

    Parameters
    ----------
    objects : tuple of ObjectSpec
        The objects, in drawing order.
    regions : dict of str to Region
        Each object's placement region.
    rng : numpy.random.Generator
        The initial-condition stream (from `lbmstats_sim.env.ic_seed`).
    clearance : float
        Minimum gap between footprint circles, m.
    range_factor : float
        Widening of every region (`Region.widened`).
    max_tries : int
        Whole-configuration restarts before giving up.
    avoid : list of (numpy.ndarray, float) or None
        Extra circles (xy, radius) to keep clear of.

    Returns
    -------
    dict of str to (numpy.ndarray, float)
        Per object its position (3,) in m and yaw in rad.

    Raises
    ------
    SamplingError
        No non-overlapping configuration was found in `max_tries` restarts.
    """
    fixed = [(np.asarray(p, float)[:2], r) for p, r in (avoid or [])]
    for _attempt in range(max_tries):
        placed: dict[str, tuple[np.ndarray, float]] = {}
        circles = list(fixed)
        ok = True
        for obj in objects:
            reg = regions[obj.name].widened(range_factor) if range_factor != 1.0 else regions[obj.name]
            for _ in range(50):
                xy = np.array([rng.uniform(*reg.x), rng.uniform(*reg.y)])
                yaw = float(rng.uniform(*reg.yaw))
                if all(np.hypot(*(xy - c)) >= obj.footprint + r + clearance for c, r in circles):
                    placed[obj.name] = (np.array([xy[0], xy[1], obj.rest_z]), yaw)
                    circles.append((xy, obj.footprint))
                    break
            else:
                ok = False
                break
        if ok:
            return placed
    raise SamplingError(f"no non-overlapping placement after {max_tries} restarts")


def _rgba(r: float, g: float, b: float) -> tuple[float, float, float, float]:
    return (r, g, b, 1.0)


_NEAR = (0.38, 0.58)
_WIDE_Y = (-0.22, 0.22)

BREAKFAST = Scenario(
    name="breakfast",
    objects=(
        ObjectSpec("mug", "cylinder", (0.028, 0.045), 0.20, _rgba(0.25, 0.45, 0.8)),
        ObjectSpec("plate", "cylinder", (0.075, 0.007), 0.40, _rgba(0.95, 0.95, 0.92)),
        ObjectSpec("coaster", "cylinder", (0.045, 0.004), 0.05, _rgba(0.45, 0.3, 0.15)),
        ObjectSpec("apple", "sphere", (0.028,), 0.15, _rgba(0.85, 0.12, 0.1), friction=1.5),
    ),
    regions={
        "mug": Region(_NEAR, _WIDE_Y), "plate": Region(_NEAR, _WIDE_Y),
        "coaster": Region(_NEAR, _WIDE_Y), "apple": Region(_NEAR, _WIDE_Y),
    },
)

KITCHEN = Scenario(
    name="kitchen",
    objects=(
        ObjectSpec("red_bin", "bin", (0.07, 0.07, 0.06, 0.008), 0.5, _rgba(0.8, 0.2, 0.2)),
        ObjectSpec("blue_bin", "bin", (0.07, 0.07, 0.06, 0.008), 0.5, _rgba(0.2, 0.3, 0.8)),
        ObjectSpec("lemon", "sphere", (0.026,), 0.12, _rgba(0.95, 0.85, 0.15), friction=1.5),
        ObjectSpec("carrot", "capsule", (0.017, 0.045), 0.08, _rgba(0.95, 0.5, 0.1)),
        ObjectSpec("plate", "cylinder", (0.075, 0.007), 0.40, _rgba(0.95, 0.95, 0.92)),
    ),
    regions={
        "red_bin": Region((0.48, 0.6), (0.12, 0.24), (-0.3, 0.3)),
        "blue_bin": Region((0.48, 0.6), (-0.24, -0.12), (-0.3, 0.3)),
        "lemon": Region(_NEAR, (-0.15, 0.15)), "carrot": Region(_NEAR, (-0.15, 0.15)),
        "plate": Region((0.36, 0.5), (-0.2, 0.2)),
    },
)

SHELF = Scenario(
    name="shelf",
    objects=(
        ObjectSpec("shelf", "shelf", (0.06, 0.18, 0.10), 0.0, _rgba(0.55, 0.4, 0.25), fixed=True),
        ObjectSpec("red_block", "box", (0.022, 0.022, 0.022), 0.10, _rgba(0.85, 0.15, 0.15)),
        ObjectSpec("green_block", "box", (0.022, 0.022, 0.022), 0.10, _rgba(0.2, 0.7, 0.25)),
        ObjectSpec("blue_block", "box", (0.022, 0.022, 0.022), 0.10, _rgba(0.2, 0.3, 0.85)),
    ),
    regions={
        "shelf": Region((0.64, 0.66), (-0.04, 0.04), (-0.05, 0.05)),
        "red_block": Region((0.36, 0.5), _WIDE_Y), "green_block": Region((0.36, 0.5), _WIDE_Y),
        "blue_block": Region((0.36, 0.5), _WIDE_Y),
    },
)

# Bimanual handover: the bar lies on the far left (reachable by the left arm only), the mat on the
# far right (reachable by the right arm only; tests/sim/test_bimanual.py checks both with the IK).
HANDOVER = Scenario(
    name="handover",
    objects=(
        ObjectSpec("bar", "box", (0.08, 0.02, 0.02), 0.08, _rgba(0.9, 0.55, 0.1)),
        ObjectSpec("mat", "box", (0.05, 0.04, 0.004), 0.20, _rgba(0.3, 0.6, 0.35)),
    ),
    regions={
        "bar": Region((0.40, 0.50), (0.44, 0.52), (-0.3, 0.3)),
        "mat": Region((0.40, 0.50), (-0.60, -0.54), (-0.3, 0.3)),
    },
)

# Two-handed lift: a tray 30 cm wide (14 cm deep) with a handle at each end, to be put on the pad.
TRAY = Scenario(
    name="tray",
    objects=(
        ObjectSpec("tray", "tray", (0.07, 0.15, 0.006, 0.03), 0.40, _rgba(0.6, 0.45, 0.7)),
        ObjectSpec("pad", "box", (0.05, 0.05, 0.004), 0.20, _rgba(0.3, 0.6, 0.35)),
    ),
    regions={
        "tray": Region((0.34, 0.40), (-0.03, 0.03), (-0.2, 0.2)),
        "pad": Region((0.64, 0.70), (-0.04, 0.04), (-0.3, 0.3)),
    },
)

# Hold-and-act: a fixed chest whose lid (hinged on its left edge) shuts unless held; a ball on the right.
CHEST = Scenario(
    name="chest",
    objects=(
        ObjectSpec("chest", "chest", (0.06, 0.08, 0.06, 0.008), 0.0, _rgba(0.55, 0.35, 0.2), fixed=True),
        ObjectSpec("ball", "sphere", (0.025,), 0.08, _rgba(0.2, 0.5, 0.9), friction=1.5),
    ),
    regions={
        "chest": Region((0.50, 0.56), (-0.02, 0.02), (-0.15, 0.15)),
        "ball": Region((0.36, 0.46), (-0.32, -0.22)),
    },
)

SCENARIOS: dict[str, Scenario] = {s.name: s for s in (BREAKFAST, KITCHEN, SHELF, HANDOVER, TRAY, CHEST)}



def check_vocabulary(scenarios: dict[str, Scenario], vocabulary: tuple[str, ...] = OBJECT_VOCABULARY) -> None:
    """Check that every scenario object has an observation slot and each name is one object.

    Parameters
    ----------
    scenarios : dict of str to Scenario
        The scenarios.
    vocabulary : tuple of str
        The object slots of the observation layout.

    Raises
    ------
    ValueError
        An object without a slot, or two different objects of one name.
    """
    seen: dict[str, ObjectSpec] = {}
    for sc in scenarios.values():
        for o in sc.objects:
            if o.name not in vocabulary:
                raise ValueError(f"scenario {sc.name}: object {o.name!r} has no slot in OBJECT_VOCABULARY "
                                 "(add one: a new observation layout version)")
            if o.name in seen and seen[o.name] != o:
                raise ValueError(f"scenario {sc.name}: object {o.name!r} differs from the object of that name "
                                 "in another scenario (one name, one object)")
            seen[o.name] = o


check_vocabulary(SCENARIOS)
