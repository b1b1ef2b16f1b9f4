"""Public functions and methods of the statistics core carry numpydoc Parameters/Returns sections.

Issue 11: every public function or method (name not starting with ``_``) defined in a module of
`MODULES` that takes an argument besides self/cls has a ``Parameters`` section, and one whose
return annotation is not None has a ``Returns`` section. Properties and objects imported from
elsewhere are not checked here. Extend `MODULES` to bring more modules under the rule.
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Callable, Iterator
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
)  # lbmstats._lai_dp is documented too, but its one function is numba-compiled (not a Python function)


def _public_callables(module_name: str) -> Iterator[tuple[str, Callable[..., Any]]]:
    """(qualified name, function) for each public function and method defined in the module."""
    module = importlib.import_module(module_name)
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module_name:
            continue
        if inspect.isfunction(obj):
            yield f"{module_name}.{name}", obj
        elif inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, (classmethod, staticmethod)):
                    member = member.__func__
                if inspect.isfunction(member):
                    yield f"{module_name}.{name}.{attr}", member


def _cases() -> list[Any]:
    return [pytest.param(fn, id=qual) for mod in MODULES for qual, fn in _public_callables(mod)]


def _has_section(doc: str, title: str) -> bool:
    return re.search(rf"^\s*{title}\n\s*-{{{len(title)}}}\s*$", doc, re.MULTILINE) is not None


def test_the_modules_have_public_callables() -> None:
    for mod in MODULES:
        assert list(_public_callables(mod)), f"{mod}: no public function or method found"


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
