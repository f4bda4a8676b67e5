"""Every public module, class and function of dsest has a docstring (python-control style)."""

import importlib
import inspect

import dsest
from tests.test_imports import module_files


def _public_objects():
    # Every module as it installs (an editable install's dsest.__path__ holds dsest/ only).
    for dotted in module_files():
        module = importlib.import_module(dotted)
        yield dotted, module
        for name, obj in vars(module).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
                continue
            if inspect.isfunction(obj) or inspect.isclass(obj):
                yield f"{dotted}.{name}", obj


def test_every_public_object_has_a_docstring():
    missing = [
        name
        for name, obj in _public_objects()
        if not (inspect.getdoc(obj) or "").strip()
        and not isinstance(obj, type(dsest))  # modules checked below
    ] + [
        name
        for name, obj in _public_objects()
        if isinstance(obj, type(dsest)) and not (obj.__doc__ or "").strip()
    ]
    assert missing == []
