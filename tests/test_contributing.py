"""docs/contributing.md names only what exists, so that the maintainer's guide cannot rot.

Every code span of the guide (text between backticks) is read for two kinds of name:

- a path (``estimators/models.py``, ``docs/files.md``, ``pyproject.toml``: a span, or a
  word of a span, ending in one of :data:`PATH_SUFFIXES`) must be a file or folder of the
  repository; one with a placeholder (``estimators/<name>.py``) is a pattern, not a name;
- a dotted name (a whole span such as ``dsest.estimators.fitters.FITTERS`` or
  ``mapping_keys.FORMATS``, an optional trailing ``()`` aside, and every ``dsest.…`` name
  inside any span) must resolve: its longest importable prefix is a module (``dsest.…``,
  or the last part of the name of exactly one dsest module, or a top-level package such
  as ``pyarrow`` or ``tests``) and the rest are attributes of it, a dataclass's fields
  included.

The guide also says that nothing outside the model modules compares a model's name
(``model == "kb"``): :func:`test_no_model_name_branch_outside_the_model_modules` holds it
to that.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import re
from pathlib import Path
from types import ModuleType

import pytest

from tests.test_imports import module_files

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "contributing.md"

#: The endings of the repository's files that the guide names as paths.
PATH_SUFFIXES = (".py", ".md", ".toml", ".yaml", ".yml", ".cfg", ".txt")
#: One code span (single backticks; the guide's fenced blocks hold shell commands).
_SPAN = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
#: A path-like word inside a span.
_PATH = re.compile(r"[\w.<>/-]+(?:" + "|".join(re.escape(s) for s in PATH_SUFFIXES) + r")\b")
#: A dotted name: identifiers joined by dots, an optional call after it.
_DOTTED = re.compile(r"([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+)(?:\(\))?")
#: A dsest name anywhere in a span (``{channel: dsest.ingest.readers.base.Series}``).
_DSEST = re.compile(r"(?<![\w.])dsest(?:\.[A-Za-z_]\w*)+")


def _text_outside_fences(text: str) -> str:
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def spans(text: str) -> list[str]:
    """The guide's code spans, in order (fenced blocks left out)."""
    return _SPAN.findall(_text_outside_fences(text))


def paths(text: str) -> list[str]:
    """Every path the guide names (patterns with a ``<placeholder>`` left out)."""
    found = [p for span in spans(text) for p in _PATH.findall(span)]
    return [p for p in dict.fromkeys(found) if "<" not in p and ">" not in p]


def dotted_names(text: str) -> list[str]:
    """Every dotted name that is a whole code span and not a path, and every ``dsest.…``
    name inside a span."""
    found = []
    for span in spans(text):
        m = _DOTTED.fullmatch(span)
        if m and not m[1].endswith(PATH_SUFFIXES):
            found.append(m[1])
        elif not m:
            found += [n for n in _DSEST.findall(span) if not n.endswith(PATH_SUFFIXES)]
    return list(dict.fromkeys(found))


def _importable(name: str) -> ModuleType | None:
    try:
        return importlib.import_module(name)
    except ImportError:
        return None


def _attribute(obj: object, name: str) -> object:
    """``obj.name``, a dataclass's field (which has no class attribute) as its type."""
    if hasattr(obj, name):
        return getattr(obj, name)
    if isinstance(obj, type) and dataclasses.is_dataclass(obj):
        fields = {f.name: f for f in dataclasses.fields(obj)}
        if name in fields:
            return fields[name].type
    raise AttributeError(name)


def resolve(name: str) -> str | None:
    """None when ``name`` resolves (see the module docstring); else what is wrong."""
    parts = name.split(".")
    head = parts[0]
    if head == "dsest":
        candidates = [head]
    else:
        # the modules of the installed layout (an editable install's dsest.__path__ holds
        # only dsest/, so pkgutil would not see dsest.ingest, dsest.estimators, ...)
        candidates = [m for m in module_files() if m.rsplit(".", 1)[-1] == head]
        if len(candidates) > 1:
            return f"{name}: {head} is ambiguous ({', '.join(candidates)}); write the full name"
        if not candidates and _importable(head) is not None:
            candidates = [head]
        if not candidates:
            return f"{name}: no module {head}"
    base = candidates[0]
    # the longest prefix that imports as a module
    module: ModuleType | None = None
    rest: list[str] = []
    for i in range(len(parts), 0, -1):
        qualified = ".".join([base, *parts[1:i]])
        module = _importable(qualified)
        if module is not None:
            rest = parts[i:]
            break
    if module is None:
        return f"{name}: no module {base}"
    obj: object = module
    done = [module.__name__]
    for part in rest:
        try:
            obj = _attribute(obj, part)
        except AttributeError:
            return f"{name}: {'.'.join(done)} has no {part}"
        done.append(part)
    return None


def test_the_guide_names_real_paths():
    text = DOC.read_text()
    named = paths(text)
    assert len(named) > 20, named  # the parser still finds the paths
    missing = [p for p in named if not (ROOT / p).exists()]
    assert missing == [], f"docs/contributing.md names paths that do not exist: {missing}"


def test_the_guide_names_real_modules_and_names():
    text = DOC.read_text()
    named = dotted_names(text)
    assert len(named) > 20, named  # the parser still finds the names
    problems = [p for p in map(resolve, named) if p is not None]
    assert problems == [], "docs/contributing.md: " + "; ".join(problems)


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("dsest.estimators.fitters.FITTERS", None),
        ("dsest.estimators.models.Model.result_columns", None),  # a dataclass field
        ("dsest.jobs.context.JobContext.stage", None),
        ("mapping_keys.FORMATS", None),  # the one module called mapping_keys
        ("pyarrow.field", None),
        ("dsest.estimators.fitters.FITTER", "dsest.estimators.fitters has no FITTER"),
        ("dsest.estimators.fiters.FITTERS", "dsest.estimators has no fiters"),
        ("schema.UNITS", "schema is ambiguous"),
        ("nosuchmodule.NAME", "no module nosuchmodule"),
    ],
)
def test_a_missing_name_is_named(name, problem):
    found = resolve(name)
    assert found is None if problem is None else problem in (found or "")


def test_the_spans_are_read_as_paths_and_names():
    text = (
        "See `estimators/models.py`, `python tests/test_docs_files.py --write`, "
        "`estimators/<name>.py`, `README.md`, `dsest.estimators.fitters.fitter_of()` and "
        "`ruff check`.\n```sh\n`not/this.py`\n```\n"
    )
    assert paths(text) == ["estimators/models.py", "tests/test_docs_files.py", "README.md"]
    assert dotted_names(text) == ["dsest.estimators.fitters.fitter_of"]
    assert dotted_names("`{channel: dsest.ingest.readers.base.Series}`, `dsest ingest`") == [
        "dsest.ingest.readers.base.Series"
    ]


#: Where a model's name may be compared: the model modules.
MODEL_MODULES = frozenset(
    f"dsest.estimators.{m}" for m in ("models", "fitters", "stiffness", "damping")
)


def _model_name_comparisons(tree: ast.Module, names: frozenset[str]) -> list[ast.Compare]:
    """The comparisons of something called ``…model…`` with a model's name (or names)."""

    def is_name(node: ast.expr) -> bool:
        if isinstance(node, ast.Constant):
            return node.value in names
        if isinstance(node, ast.Tuple | ast.List | ast.Set):
            return bool(node.elts) and all(is_name(e) for e in node.elts)
        return False

    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            if any(is_name(s) for s in sides) and any(
                "model" in ast.unparse(s).lower() for s in sides if not is_name(s)
            ):
                found.append(node)
    return found


def test_no_model_name_branch_outside_the_model_modules():
    from dsest.estimators.models import MODELS

    names = frozenset(MODELS)
    offenders = [
        f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}"
        for module, path in module_files().items()
        if module not in MODEL_MODULES
        for node in _model_name_comparisons(ast.parse(path.read_text()), names)
    ]
    assert offenders == []


def test_a_model_name_branch_is_found():
    code = 'if config.model == "kb": pass\nif model in ("k", "kb"): pass\nif fit == "k": pass\n'
    found = _model_name_comparisons(ast.parse(code), frozenset({"k", "kb"}))
    assert [node.lineno for node in found] == [1, 2]
