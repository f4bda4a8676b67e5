"""docs/files.md lists every column of every file dsest writes, with its type and unit.

The column tables between ``<!-- columns:NAME -->`` markers are rendered from the
schema modules (the single source of truth); this test fails when they drift.
Regenerate them with ``python tests/test_docs_files.py --write``.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pyarrow as pa

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "files.md"
_BLOCK = re.compile(r"(<!-- columns:(\w+) -->\n)(.*?)(<!-- /columns -->)", re.S)


def _type(t: pa.DataType) -> str:
    return {"string": "string", "double": "float64", "int64": "int64", "bool": "bool"}.get(
        str(t), str(t)
    )


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render(name: str) -> str:
    """The markdown table of one file kind's columns."""
    from dsest.estimators import schema as results
    from dsest.estimators import tracks_schema as tracks
    from dsest.ingest import schema as trials

    rows = ["| column | type | unit | nullable | meaning |", "|---|---|---|---|---|"]
    if name in ("trials", "trials_extra"):
        cols = trials.TRIALS_COLUMNS if name == "trials" else trials.EXTRA_COLUMNS
        for c in cols:
            rows.append(
                f"| `{c.name}` | {_type(c.type)} | {c.unit} | "
                f"{'yes' if c.nullable else 'no'} | {_cell(c.meaning)} |"
            )
    else:
        module = results if name == "results" else tracks
        # every model's columns: a new model's own columns are listed without a change here
        for f in module.ALL_RESULTS_SCHEMA if name == "results" else module.ALL_TRACKS_SCHEMA:
            meaning = module.MEANINGS.get(f.name, "") if hasattr(module, "MEANINGS") else ""
            rows.append(
                f"| `{f.name}` | {_type(f.type)} | {module.UNITS.get(f.name, '')} | "
                f"{'yes' if f.nullable else 'no'} | {_cell(meaning)} |"
            )
    return "\n".join(rows) + "\n"


def rendered(text: str) -> str:
    return _BLOCK.sub(lambda m: m[1] + render(m[2]) + m[4], text)


def test_column_tables_match_the_schemas():
    text = DOC.read_text()
    assert {m[2] for m in _BLOCK.finditer(text)} == {"trials", "trials_extra", "results", "tracks"}
    assert text == rendered(text), "run: python tests/test_docs_files.py --write"


if __name__ == "__main__" and "--write" in sys.argv:
    DOC.write_text(rendered(DOC.read_text()))
