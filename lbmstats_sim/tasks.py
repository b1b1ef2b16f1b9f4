"""Tasks: instruction, scenario, latched milestone predicates, success predicate and timeout.

A task is a sequence of pick-and-place steps. Each step (obj, relation, target) contributes three
milestones in order: `<obj>_grasped`, `<obj>_lifted`, `<obj>_<relation>_<target>`.
Milestones latch in order: milestone k counts only once it holds at a control step at or after
the step at which milestone k-1 latched (a mug knocked onto the coaster before it was grasped is
not "placed"). Task completion of a rollout = (latched milestones) / (milestones).
Final relations require the object upright (predicates.MAX_TILT_DEG) and released. Success = every
milestone latched and every step's final relation holding with its object at rest, at each of
SETTLE_STEPS consecutive control steps; the episode ends there.

TASK_VERSION numbers these definitions. It is recorded in every rollout table (column
`task_version`), and `lbmstats compare` refuses to pair rollouts of different versions.
Version 1 (lbmstats_sim 0.1.0): success = final relations (no upright or at-rest test) at the
first control step they held, milestones latched independently.

Bimanual steps (still version 2: the rules above are unchanged, single-arm tasks keep their
milestones). A step may name the arm that must pick (`pick_arm`) and the arm that must place
(`place_arm`). Then its milestones are `<obj>_grasped_<pick_arm>` (both fingers of that gripper),
`<obj>_lifted`, and, when the arms differ, `<obj>_handed_over` (held by the place arm only, in the
air) before `<obj>_<relation>_<target>`. A handover task places its target out of the pick arm's
reach (tests/sim/test_bimanual.py checks this with the arm's IK), so one arm alone cannot succeed.
A hold-and-act step names an `opener` arm: its first milestone is `<target>_opened` (the target
chest's lid held by that gripper and open by predicates.OPEN_ANGLE); the lid shuts when released,
so the other arm must place while this one holds it. A two-handed step names 'both' for both arms: `<obj>_grasped_both` (each gripper holds it),
`<obj>_lifted` (held by both and lifted), `<obj>_<relation>_<target>`.
"""
from __future__ import annotations

from dataclasses import dataclass

from .predicates import (
    Predicate,
    all_of,
    at_rest,
    grasped,
    grasped_with,
    handed_over,
    held_open,
    inside,
    lifted,
    lifted_with,
    on,
    upright,
)
from .scenarios import SCENARIOS, Scenario

TASK_VERSION = 2
SETTLE_STEPS = 3  # control steps (0.3 s) the final state must hold, objects at rest


@dataclass(frozen=True)
class Step:
    """One pick-and-place step of a task: move `obj` so that `relation` ('on' | 'in') `target` holds.

    `pick_arm` / `place_arm` ('left' | 'right' | None = either): the arm that must grasp the object
    first, and the arm that must hold it alone before it is placed (a handover when they differ);
    'both' for both (a two-handed lift: both grippers hold the object while it is lifted)."""

    obj: str
    relation: str
    target: str
    pick_arm: str | None = None
    place_arm: str | None = None
    opener: str | None = None  # arm that must hold the target (a chest) open first

    def __post_init__(self) -> None:
        if self.opener not in (None, "left", "right") or (self.opener and self.opener in (self.pick_arm, self.place_arm)):
            raise ValueError(f"step opener must be 'left' or 'right' and not the pick/place arm, got {self.opener!r}")
        for arm in (self.pick_arm, self.place_arm):
            if arm not in (None, "left", "right", "both"):
                raise ValueError(f"step arm must be 'left', 'right', 'both' or None, got {arm!r}")
        if (self.pick_arm == "both") != (self.place_arm == "both"):
            raise ValueError("a two-handed step names 'both' as pick_arm and as place_arm")

    @property
    def is_handover(self) -> bool:
        return self.pick_arm in ("left", "right") and self.place_arm in ("left", "right") \
            and self.pick_arm != self.place_arm

    @property
    def is_two_handed(self) -> bool:
        return self.pick_arm == "both"

    def milestones(self) -> list[tuple[str, Predicate]]:
        """This step's named milestone predicates, in order."""
        o = self.obj
        first = (f"{o}_grasped_{self.pick_arm}", grasped_with(o, self.pick_arm)) if self.pick_arm \
            else (f"{o}_grasped", grasped(o))
        out = [(f"{self.target}_opened", held_open(self.target, self.opener))] if self.opener else []
        out += [first, (f"{o}_lifted", lifted_with(o, "both") if self.is_two_handed else lifted(o))]
        if self.is_handover:
            out.append((f"{o}_handed_over", handed_over(o, self.place_arm)))  # type: ignore[arg-type]
        out.append((f"{o}_{self.relation}_{self.target}", self.final()))
        return out

    def final(self) -> Predicate:
        """The step's relation holds, the object released and upright."""
        rel = on(self.obj, self.target) if self.relation == "on" else inside(self.obj, self.target)
        return all_of(rel, upright(self.obj))


@dataclass(frozen=True)
class Task:
    """A task of a scenario. `timeout_s` is simulated seconds; the control rate is 10 Hz."""

    name: str
    scenario_name: str
    instruction: str
    paraphrases: tuple[str, ...]
    steps: tuple[Step, ...]
    timeout_s: float
    version: int = TASK_VERSION

    @property
    def scenario(self) -> Scenario:
        return SCENARIOS[self.scenario_name]

    @property
    def milestone_names(self) -> tuple[str, ...]:
        return tuple(name for name, _p in self.milestones())

    def milestones(self) -> list[tuple[str, Predicate]]:
        """Named milestone predicates in task order."""
        return [m for s in self.steps for m in s.milestones()]

    def success(self) -> Predicate:
        """All final relations hold simultaneously, every placed object at rest (the env also needs
        this for SETTLE_STEPS consecutive control steps, and every milestone latched in order)."""
        return all_of(*[s.final() for s in self.steps], *[at_rest(s.obj) for s in self.steps])

    @property
    def timeout_steps(self) -> int:
        return int(round(self.timeout_s * 10))


def _t(name: str, scen: str, instr: str, para: tuple[str, ...], steps: list[tuple],
       timeout: float) -> Task:
    return Task(name, scen, instr, para, tuple(Step(*s) for s in steps), timeout)


TASKS: dict[str, Task] = {t.name: t for t in (
    _t("mug_on_coaster", "breakfast", "put the mug on the coaster",
       ("place the mug onto the coaster", "set the cup down on the coaster"), [("mug", "on", "coaster")], 12.0),
    _t("apple_on_plate", "breakfast", "put the apple on the plate",
       ("place the apple onto the plate", "move the red fruit to the plate"), [("apple", "on", "plate")], 12.0),
    _t("mug_on_plate", "breakfast", "put the mug on the plate",
       ("place the mug onto the plate", "set the cup down on the plate"), [("mug", "on", "plate")], 12.0),
    _t("set_breakfast", "breakfast", "put the mug on the coaster and the apple on the plate",
       ("set the table: mug onto the coaster, apple onto the plate",),
       [("mug", "on", "coaster"), ("apple", "on", "plate")], 24.0),
    _t("lemon_in_red_bin", "kitchen", "put the lemon in the red bin",
       ("place the lemon into the red container", "drop the yellow fruit in the red bin"),
       [("lemon", "in", "red_bin")], 12.0),
    _t("carrot_in_blue_bin", "kitchen", "put the carrot in the blue bin",
       ("place the carrot into the blue container", "drop the vegetable in the blue bin"),
       [("carrot", "in", "blue_bin")], 12.0),
    _t("sort_produce", "kitchen", "put the lemon in the red bin and the carrot in the blue bin",
       ("sort the produce: lemon to the red bin, carrot to the blue bin",),
       [("lemon", "in", "red_bin"), ("carrot", "in", "blue_bin")], 24.0),
    _t("red_block_on_shelf", "shelf", "put the red block on the shelf",
       ("place the red cube onto the shelf", "move the red block up to the shelf"),
       [("red_block", "on", "shelf")], 12.0),
    _t("stack_red_on_blue", "shelf", "stack the red block on the blue block",
       ("put the red cube on top of the blue cube",), [("red_block", "on", "blue_block")], 12.0),
    _t("build_tower", "shelf", "stack the blue block on the green block, then the red block on the blue block",
       ("build a tower: green at the bottom, then blue, then red",),
       [("blue_block", "on", "green_block"), ("red_block", "on", "blue_block")], 24.0),
    # bimanual: the bar starts within the left arm's reach only, the mat within the right arm's only
    _t("handover_bar", "handover", "hand the bar from the left hand to the right hand and put it on the mat",
       ("pass the bar to the right hand, then set it on the mat",
        "pick up the bar with the left arm, hand it over and place it on the mat"),
       [("bar", "on", "mat", "left", "right")], 24.0),
    # bimanual: the tray is wider than a gripper opens (either way), so each arm takes one handle
    _t("tray_on_pad", "tray", "lift the tray with both hands and put it on the pad",
       ("carry the tray to the pad using both arms", "put the tray down on the green pad"),
       [("tray", "on", "pad", "both", "both")], 24.0),
    # bimanual: the chest's lid falls shut unless held, so one arm holds it open while the other puts
    _t("ball_in_chest", "chest", "hold the chest open with the left hand and put the ball in with the right",
       ("open the chest and put the ball inside", "lift the lid, then drop the ball into the chest"),
       [("ball", "in", "chest", "right", "right", "left")], 24.0),
)}


def get_task(name: str) -> Task:
    """Task by name.

    Parameters
    ----------
    name : str
        A key of TASKS.

    Returns
    -------
    Task
        The task.

    Raises
    ------
    ValueError
        One line listing the known tasks.
    """
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; known: {', '.join(sorted(TASKS))}") from None


def task_of_instruction(instruction: str) -> Task:
    """The task whose instruction or paraphrase is exactly `instruction` (used by scripted policies).

    Parameters
    ----------
    instruction : str
        An episode's instruction.

    Returns
    -------
    Task
        The first task of TASKS that has it.

    Raises
    ------
    ValueError
        No task has the instruction.
    """
    for t in TASKS.values():
        if instruction == t.instruction or instruction in t.paraphrases:
            return t
    raise ValueError(f"no task has the instruction {instruction!r}")
