"""pytest plugin for benchmarks/bench_suite.py: the CPU seconds of every test phase.

On a shared machine a test's wall time says as much about the other jobs as about the test; its CPU
time (this process plus the child processes it waited for, from getrusage) hardly moves with the load.
Each phase's CPU time rides on its report (user_properties), so it also reaches the controller under
pytest-xdist. At the end the plugin prints the total and the phases with the most CPU time.

    python -m pytest -p suite_cpu_plugin --cpu-top 25 ...   (benchmarks/ on PYTHONPATH)
"""
from __future__ import annotations

import resource

import pytest

_KEY = "cpu_s"


def _cpu() -> float:
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--cpu-top", type=int, default=25, help="how many test phases to list by CPU time")


_phase_cpu: dict[tuple[str, str], float] = {}
_collected: list[tuple[str, str, float]] = []


def _measure(item: pytest.Item, when: str):
    t0 = _cpu()
    yield
    _phase_cpu[(item.nodeid, when)] = _cpu() - t0


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item: pytest.Item):
    yield from _measure(item, "setup")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item: pytest.Item):
    yield from _measure(item, "call")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item: pytest.Item):
    yield from _measure(item, "teardown")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    outcome = yield
    report = outcome.get_result()
    cpu = _phase_cpu.pop((item.nodeid, call.when), None)
    if cpu is not None:
        report.user_properties.append((_KEY, cpu))


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    for key, value in report.user_properties:
        if key == _KEY:
            _collected.append((report.nodeid, report.when, float(value)))


def pytest_terminal_summary(terminalreporter, exitstatus, config: pytest.Config) -> None:
    if hasattr(config, "workerinput") or not _collected:
        return
    top = config.getoption("--cpu-top")
    total = sum(c for _, _, c in _collected)
    tr = terminalreporter
    tr.write_sep("=", f"cpu time: {total:.1f} s in {len({n for n, _, _ in _collected})} tests")
    for nodeid, when, cpu in sorted(_collected, key=lambda x: -x[2])[:top]:
        tr.write_line(f"{cpu:8.2f}s cpu {when:<8} {nodeid}")
