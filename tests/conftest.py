"""Suite-wide settings."""

import importlib.util
import os

# Offscreen rendering for the sim tests: MuJoCo picks its GL backend when first imported, so this
# must be set before any test module imports mujoco (EGL works on these CPUs).
os.environ.setdefault("MUJOCO_GL", "egl")

# A core-only install (`pip install -e .`, no sim/policy extras) collects and runs the core tests:
# the folders that need an extra are left out of collection when it is missing, and said so.
_EXTRAS = {"sim": ("mujoco", "gymnasium"), "policy": ("torch", "safetensors", "mujoco")}
_MISSING = {folder: [m for m in mods if importlib.util.find_spec(m) is None] for folder, mods in _EXTRAS.items()}
collect_ignore = [folder for folder, missing in _MISSING.items() if missing]


def pytest_report_header(config):
    return [f"tests/{folder}/ not collected: {', '.join(missing)} not installed (pip install -e '.[{folder}]')"
            for folder, missing in _MISSING.items() if missing]


# Under pytest-xdist (scripts/test.sh runs 2 processes) a long test that starts last is a long tail:
# the heaviest tests run first, then the other slow ones, then the quick set, each in collection
# order. The list holds node-id prefixes, heaviest first, with the CPU seconds that
# `benchmarks/bench_suite.py --all --workers 0 -- <the test>` measured (one process; "2 procs": the
# test runs a process pool of 2 itself, whose CPU is counted). Dates: 2026-12-16 before 23:00 UTC
# ("a"), and 23:00-23:45 UTC at a load average of 9-13 on 2 cores ("b"); a test missing from the
# list only starts later.
HEAVIEST_FIRST = (
    "tests/policy/test_learning_sim.py::test_state_policy_learns_sim_task",  # 361 s (a), one thread
    "tests/sim/test_expert_slow.py",  # 159 s (b; 168 s before the sim's IK speed-up, same hour), 2 procs
    "tests/sim/test_ci_campaign.py",  # 157 s (b; 167 s before, same hour), 2 procs (one xdist group: the campaign runs once)
    "tests/policy/test_miniature.py",  # 142 s (a) before the script's redesign (more steps since), CLI processes
    "tests/policy/test_learning_sim.py::test_image_policy_trains_and_runs_end_to_end",  # 36 s (a)
    # waits on CLI processes it kills: 31 s CPU but 67 s wall (b), so it starts early
    "tests/session/test_session_live.py::test_kill_9_at_random_points_loses_no_acknowledged_entry",
    "tests/test_tc_coverage.py::test_default_interval_covers_on_the_issue_grid",  # 27 s (b)
    "tests/test_lai.py::test_large_calibration_equals_reference_implementation",  # 8 tests, 4-9 s each, 46 s (b)
    "tests/test_notebook.py",  # 15 s (b)
)


def _start_rank(item) -> int:
    for rank, prefix in enumerate(HEAVIEST_FIRST):
        if item.nodeid.startswith(prefix):
            return rank
    return len(HEAVIEST_FIRST) + (0 if item.get_closest_marker("slow") else 1)


def pytest_collection_modifyitems(config, items):
    items.sort(key=_start_rank)  # stable: collection order within a rank
