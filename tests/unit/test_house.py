"""The house rules of the package's code that a reviewer would otherwise count by hand."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "omnikick"
MAX_PARAMETERS = 8  # a kernel or a function takes named bundles beyond this
MAX_ENGINE_LINES = 400


def parameter_count(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """The parameters a caller passes: every argument but a method's ``self`` or ``cls``."""
    a = node.args
    count = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)
    first = (a.posonlyargs + a.args)[:1]
    return count - (1 if first and first[0].arg in ("self", "cls") else 0)


def wide_functions(source: str) -> list[tuple[str, int]]:
    """``(name, parameters)`` of the functions of ``source`` with more than :data:`MAX_PARAMETERS`."""
    return [(node.name, parameter_count(node)) for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and parameter_count(node) > MAX_PARAMETERS]


def test_the_counter_counts_what_a_caller_passes() -> None:
    source = ("def f(a, b, c, d, e, f, g, h, i): pass\n"
              "class C:\n    def m(self, a, b, c, d, e, f, g, h): pass\n"
              "def k(a, *rest, b=1, **more): pass\n")
    assert wide_functions(source) == [("f", 9)]
    assert wide_functions("def g(a, /, b, *, c, d, e, f, g, h, i): pass") == [("g", 9)]


def test_no_function_takes_more_than_eight_parameters() -> None:
    wide = [f"{path.relative_to(PACKAGE)}: {name} takes {count}" for path in sorted(PACKAGE.rglob("*.py"))
            for name, count in wide_functions(path.read_text(encoding="utf-8"))]
    assert not wide, "\n".join(wide)


@pytest.mark.parametrize("module", ["kick/engine.py"])
def test_the_engine_stays_readable_in_one_sitting(module: str) -> None:
    lines = (PACKAGE / module).read_text(encoding="utf-8").count("\n")
    assert lines <= MAX_ENGINE_LINES, f"{module} has {lines} lines"
