"""docs/python.md states the API as it is: each function's heading is its signature
(names, order, which are keyword-only, the defaults, the return type), and the summary
table names every function with parameters it has."""

from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path
from typing import Any

import pytest

from dsest import api

DOC = Path(__file__).resolve().parents[1] / "docs" / "python.md"
#: ``### `dsest.NAME(PARAMETERS) -> RETURNS` ``
HEADING = re.compile(r"^### `dsest\.(\w+)\((.*)\)(?: -> (.+))?`$", re.M)
#: ``| `dsest.NAME(PARAMETERS)` | command | returns |``
ROW = re.compile(r"^\| `dsest\.(\w+)\((.*?)\)` \|", re.M)
#: The API's functions: everything public but the warning class.
FUNCTIONS = sorted(name for name in api.__all__ if inspect.isfunction(getattr(api, name)))
#: How the docs spell a return annotation's names.
SPELLED = {"pl.DataFrame": "polars.DataFrame", "Path": "pathlib.Path"}


def headings() -> dict[str, tuple[str, str | None]]:
    return {
        name: (params, returns)
        for name, params, returns in HEADING.findall(DOC.read_text(encoding="utf-8"))
    }


def documented(params: str) -> list[tuple[str, Any, Any]]:
    """The parameters of a documented signature: (name, kind, default or empty)."""
    tree = ast.parse(f"def f({params}): pass")
    args = tree.body[0].args  # type: ignore[attr-defined]
    out: list[tuple[str, Any, Any]] = []
    positional = args.args
    defaults = [inspect.Parameter.empty] * (len(positional) - len(args.defaults)) + [
        _value(d) for d in args.defaults
    ]
    out += [
        (a.arg, inspect.Parameter.POSITIONAL_OR_KEYWORD, d)
        for a, d in zip(positional, defaults, strict=True)
    ]
    out += [
        (a.arg, inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.empty if d is None else _value(d))
        for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True)
    ]
    if args.kwarg is not None:
        out.append((args.kwarg.arg, inspect.Parameter.VAR_KEYWORD, inspect.Parameter.empty))
    return out


def _value(node: ast.expr) -> Any:
    """A documented default: a literal, or ``range``/``tuple`` of literals."""
    return eval(
        compile(ast.Expression(node), "<docs>", "eval"),  # noqa: S307
        {"__builtins__": {}, "range": range, "tuple": tuple},
    )


def actual(name: str) -> list[tuple[str, Any, Any]]:
    return [
        (p.name, p.kind, p.default)
        for p in inspect.signature(getattr(api, name)).parameters.values()
    ]


def _spelled(annotation: str) -> str:
    """A return annotation as the docs write it: ``dict[str, Any] | None`` -> ``dict | None``."""
    bare = re.sub(r"\[[^\]]*\]", "", annotation)
    return " | ".join(SPELLED.get(part.strip(), part.strip()) for part in bare.split("|"))


def test_every_function_has_a_heading_and_a_row() -> None:
    text = DOC.read_text(encoding="utf-8")
    assert sorted(headings()) == FUNCTIONS
    assert sorted(name for name, _ in ROW.findall(text)) == FUNCTIONS


@pytest.mark.parametrize("name", FUNCTIONS)
def test_the_heading_is_the_signature(name: str) -> None:
    params, returns = headings()[name]
    assert documented(params) == actual(name)
    annotation = inspect.signature(getattr(api, name)).return_annotation
    assert returns is not None and returns == _spelled(str(annotation)), (returns, annotation)


def test_the_table_names_parameters_the_functions_have() -> None:
    """A row shows some parameters (``...`` stands for the others), in their order."""
    for name, shown in ROW.findall(DOC.read_text(encoding="utf-8")):
        real = [p for p, _, _ in actual(name)]
        names = [
            re.split(r"[=\s]", part.strip().lstrip("*"))[0]
            for part in shown.split(",")
            if part.strip() not in ("", "...", "*")
        ]
        assert all(n in real for n in names), (name, names)
        assert names == sorted(names, key=real.index), (name, names)
