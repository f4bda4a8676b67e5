"""No library module is over 600 lines (#23: a module holds one job; split one that grows)."""

from __future__ import annotations

from tests.test_imports import module_files

MAX_LINES = 600


def test_no_module_is_over_600_lines():
    long = {
        name: n
        for name, path in module_files().items()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert long == {}, f"split these modules by what they hold: {long}"
