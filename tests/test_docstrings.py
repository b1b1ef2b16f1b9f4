"""Public functions and methods carry numpydoc Parameters/Returns sections.

Issue 11: every public function or method (name not starting with ``_``) defined in a module of
`MODULES` that takes an argument besides self/cls has a ``Parameters`` section naming each
argument, one whose return annotation is not None has a ``Returns`` section, and one that raises
an exception itself (``raise X`` in its own body; bare re-raises and private control-flow
exceptions left out) has a ``Raises`` section. Properties and objects imported from elsewhere are
not checked here. Extend `MODULES` to bring more modules under
the rule.

Typer commands are exempt: their documentation is the ``--help`` text of their options (the
``help=`` of each typer.Option/Argument), which the CLI tests read; a numpydoc copy of it in the
function's docstring would only drift (typer also prints the docstring as the command's help, so
it stays a short summary). A command is recognised by being registered on a typer app of its
module, or by the module's ``register(app)``.

The modules of lbmstats_sim and lbmstats_policy import mujoco and torch: without them their cases
skip with the reason, as tests/sim and tests/policy are not collected (tests/conftest.py).
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

MODULES: tuple[str, ...] = (
    "lbmstats.posteriors",
    "lbmstats.multiplicity",
    "lbmstats.stopping_rule",
    "lbmstats.pairtests",
    "lbmstats.validation",
    "lbmstats.cld",
    "lbmstats.lai",
    "lbmstats.sequential_family",
    "lbmstats.dependence",
    "lbmstats.exact_tails",
    "lbmstats.compare",
    "lbmstats.schema",
    "lbmstats.results",
    "lbmstats.against",
    "lbmstats.plots",
    "lbmstats.atomic",
    "lbmstats.action_observation",
    "lbmstats.calibration_cache",
    "lbmstats.examples",
    "lbmstats.report",
    "lbmstats.report_html",
    "lbmstats.safecsv",
    "lbmstats.statuses",
    "lbmstats.io",
    "lbmstats.io._common",
    "lbmstats.io.cli",
    "lbmstats.io.dryad",
    "lbmstats.io.fieldtrial",
    "lbmstats.io.lbm_eval",
    "lbmstats.io.lerobot",
    "lbmstats.io.table",
    "lbmstats.cli",
    "lbmstats.entry",
    "lbmstats.session.cli",
    "lbmstats.session.display",
    "lbmstats.session.export",
    "lbmstats.session.integrity",
    "lbmstats.session.keyfile",
    "lbmstats.session.live",
    "lbmstats.session.parse",
    "lbmstats.session.plan",
    "lbmstats.session.power",
    "lbmstats.session.qa",
    "lbmstats.session.state",
    "lbmstats.session.store",
    # the simulator (needs mujoco and gymnasium)
    "lbmstats_sim",
    "lbmstats_sim.backends",
    "lbmstats_sim.backends.adapters",
    "lbmstats_sim.backends.aloha",
    "lbmstats_sim.backends.examples",
    "lbmstats_sim.backends.gymnasium",
    "lbmstats_sim.backends.station",
    "lbmstats_sim.campaign",
    "lbmstats_sim.chunks",
    "lbmstats_sim.cli",
    "lbmstats_sim.conditions",
    "lbmstats_sim.demos",
    "lbmstats_sim.env",
    "lbmstats_sim.executors",
    "lbmstats_sim.expert",
    "lbmstats_sim.ik",
    "lbmstats_sim.menagerie",
    "lbmstats_sim.objects",
    "lbmstats_sim.policy",
    "lbmstats_sim.predicates",
    "lbmstats_sim.render",
    "lbmstats_sim.resume",
    "lbmstats_sim.rollout",
    "lbmstats_sim.rotations",
    "lbmstats_sim.scenarios",
    "lbmstats_sim.station",
    "lbmstats_sim.table",
    "lbmstats_sim.tasks",
    "lbmstats_sim.validation",
    # the policy (needs torch, safetensors and mujoco)
    "lbmstats_policy.checkpoint",
    "lbmstats_policy.cli",
    "lbmstats_policy.config",
    "lbmstats_policy.data",
    "lbmstats_policy.ema",
    "lbmstats_policy.encoders",
    "lbmstats_policy.model",
    "lbmstats_policy.normalizer",
    "lbmstats_policy.plot",
    "lbmstats_policy.receding_horizon",
    "lbmstats_policy.rotations",
    "lbmstats_policy.schedule",
    "lbmstats_policy.synthetic",
    "lbmstats_policy.text",
    "lbmstats_policy.train",
)

class _Private(Exception):
    """Control flow of a test function (left out of the Raises rule, as ``_Quit`` is)."""


# Modules of the three packages with no public function or method to check (each says why).
NOTHING_TO_CHECK: dict[str, str] = {
    "lbmstats": "the package: lazy re-exports (module __getattr__)",
    "lbmstats._lai_dp": "documented too, but its one function is numba-compiled (not a Python function)",
    "lbmstats.errors": "exception classes only",
    "lbmstats.vocabulary": "type aliases, constants and the Interval named tuple",
    "lbmstats.meanings": "the sentences outputs print (constants only)",
    "lbmstats.session": "the package: no code",
    "lbmstats.session.errors": "exception classes only",
    "lbmstats.session.model": "dataclasses whose public methods are properties",
    "lbmstats_policy": "the package: no code",
}


# the optional dependencies (pyproject's sim and policy extras) whose absence skips a module's cases
OPTIONAL = ("mujoco", "gymnasium", "torch", "safetensors")


def _typer_commands(module: Any) -> set[Any]:
    """The callbacks of the typer commands and callbacks registered by the module."""
    import typer

    apps = [obj for obj in vars(module).values() if isinstance(obj, typer.Typer)]
    register = vars(module).get("register")
    if inspect.isfunction(register) and register.__module__ == module.__name__:
        app = typer.Typer()
        register(app)
        apps.append(app)
    found: set[Any] = set()
    while apps:
        app = apps.pop()
        found.update(c.callback for c in app.registered_commands)
        if app.registered_callback is not None:
            found.add(app.registered_callback.callback)
        apps.extend(g.typer_instance for g in app.registered_groups if g.typer_instance is not None)
    return found


def _public_callables(module_name: str) -> Iterator[tuple[str, Callable[..., Any]]]:
    """(qualified name, function) for each public function and method defined in the module."""
    module = importlib.import_module(module_name)
    commands = _typer_commands(module)
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module_name:
            continue
        if not inspect.isfunction(obj) and inspect.isfunction(getattr(obj, "__wrapped__", None)):
            obj = obj.__wrapped__  # a decorated function (functools.lru_cache): check what it wraps
        if inspect.isfunction(obj):
            if obj in commands:
                continue  # a typer command: documented by its options' help (module docstring)
            yield f"{module_name}.{name}", obj
        elif inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, (classmethod, staticmethod)):
                    member = member.__func__
                if inspect.isfunction(member):
                    yield f"{module_name}.{name}.{attr}", member


def _missing_optional(module_name: str) -> str | None:
    """The reason to skip the module's cases (an optional dependency it imports is missing), or None."""
    try:
        importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if e.name is not None and e.name.split(".")[0] in OPTIONAL:
            return f"{module_name} needs {e.name}, not installed"
        raise
    return None


def _cases() -> list[Any]:
    cases = []
    for mod in MODULES:
        reason = _missing_optional(mod)
        if reason is not None:
            cases.append(pytest.param(None, id=mod, marks=pytest.mark.skip(reason=reason)))
        else:
            cases.extend(pytest.param(fn, id=qual) for qual, fn in _public_callables(mod))
    return cases


def _has_section(doc: str, title: str) -> bool:
    return re.search(rf"^\s*{title}\n\s*-{{{len(title)}}}\s*$", doc, re.MULTILINE) is not None


@pytest.mark.parametrize("mod", MODULES)
def test_the_modules_have_public_callables(mod: str) -> None:
    reason = _missing_optional(mod)
    if reason is not None:
        pytest.skip(reason)
    assert list(_public_callables(mod)), f"{mod}: no public function or method found"


def test_every_module_is_under_the_rule() -> None:
    """A new module of lbmstats, lbmstats_sim or lbmstats_policy joins MODULES (or says why not)."""
    root = Path(__file__).resolve().parents[1]
    found = set()
    for package in ("lbmstats", "lbmstats_sim", "lbmstats_policy"):
        for path in (root / package).rglob("*.py"):
            parts = path.relative_to(root).with_suffix("").parts
            found.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    assert found - set(MODULES) - set(NOTHING_TO_CHECK) == set()
    assert set(MODULES) | set(NOTHING_TO_CHECK) <= found  # no stale entries
    assert not set(MODULES) & set(NOTHING_TO_CHECK)


def test_cached_functions_are_under_the_rule() -> None:
    """functools.lru_cache hides a function from inspect.isfunction; the rule unwraps it."""
    names = dict(_public_callables("lbmstats.sequential_family"))
    assert "lbmstats.sequential_family.ladder" in names
    assert inspect.isfunction(names["lbmstats.sequential_family.ladder"])


def test_typer_commands_are_recognised() -> None:
    import lbmstats.io.cli as io_cli

    commands = _typer_commands(io_cli)
    assert io_cli.dryad in commands and io_cli.table in commands
    assert io_cli.register not in commands and io_cli._run not in commands


@pytest.mark.parametrize("fn", _cases())
def test_numpydoc_sections(fn: Callable[..., Any]) -> None:
    sig = inspect.signature(fn)
    params = [p for p in sig.parameters if p not in ("self", "cls")]
    doc = inspect.getdoc(fn) or ""
    assert doc.strip(), "no docstring"
    if params:
        assert _has_section(doc, "Parameters"), f"no numpydoc Parameters section (takes {params})"
        for p in params:
            assert re.search(rf"^(\*{{0,2}}\w+, )*\*{{0,2}}{p}\b", doc, re.MULTILINE), f"parameter {p!r} not documented"
    if sig.return_annotation not in (None, "None", inspect.Signature.empty) and params:
        assert _has_section(doc, "Returns"), "no numpydoc Returns section"
    raised = _raised(fn)
    if raised:
        assert _has_section(doc, "Raises"), f"no numpydoc Raises section (raises {sorted(raised)})"


def _raised(fn: Callable[..., Any]) -> set[str]:
    """Exceptions a function raises itself (``raise X`` / ``raise X(...)`` in its own body, not in
    nested functions; bare re-raises and private control-flow exceptions such as ``_Quit`` left out)."""
    import ast
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn))).body[0]
    except (OSError, TypeError):
        return set()
    found: set[str] = set()
    todo = list(ast.iter_child_nodes(tree))
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue
        if isinstance(node, ast.Raise) and node.exc is not None:
            exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            name = exc.attr if isinstance(exc, ast.Attribute) else getattr(exc, "id", "?")
            if not name.startswith("_"):
                found.add(name)
        todo.extend(ast.iter_child_nodes(node))
    return found


def test_raises_rule_sees_raises() -> None:
    """The Raises check finds a function's own raises, and only those."""

    def raises_two(x: int) -> int:
        if x:
            raise ValueError("x")
        try:
            return 1
        except KeyError:
            raise  # a bare re-raise is the caller's exception
        finally:
            raise _Private from None

    def nested() -> None:
        def inner() -> None:
            raise TypeError

    assert _raised(raises_two) == {"ValueError"} and _raised(nested) == set()
