"""A study's conditions: the extra columns of a manifest, one per-trial key each (#24).

A manifest column that dsest does not know (``speed_deg_s``, ``environment``,
``controller``) is a condition of the trial on its row: a per-trial key, typed by the rule
of a dataset's partition keys (:func:`dsest.dataset.infer_type` over the column's non-empty
cells: ``int64`` when every one is an integer, else ``float64`` when every one is a finite
number, else ``string``; an empty cell is null). The log ingest writes one constant column
per condition into the trials file, after the other columns, and records the conditions'
names and types in its provenance step under :data:`CONDITIONS_KEY`; ``dsest estimate``
copies them onto every results row of the trial, after the key columns, and records them
again (:func:`conditions_of` reads them back from a file's provenance).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Collection, Mapping, Sequence

import pyarrow as pa

from dsest.dataset import KEY_TYPES, KeyValue, infer_type
from dsest.errors import excerpt

__all__ = [
    "CONDITIONS_KEY",
    "Condition",
    "condition_fields",
    "conditions_of",
    "conditions_record",
    "name_problem",
    "type_column",
]

#: The provenance key of a step's configuration that records the conditions of its
#: trials (``[name, type]`` pairs, in column order); absent when there are none.
CONDITIONS_KEY = "conditions"
#: A condition's name: a letter, then letters, digits or ``_`` (a column name every
#: output format, ``report --by`` and a ``KEY=VALUE`` folder level can carry as it is).
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")

#: One condition of a trial: its name, its type (a key of
#: :data:`dsest.dataset.KEY_TYPES`) and its value (None: an empty cell).
Condition = tuple[str, str, KeyValue]


def name_problem(name: str, reserved: Collection[str]) -> str | None:
    """Why ``name`` cannot be a condition (None when it can): not a name of letters,
    digits and ``_`` starting with a letter, or one of the columns ``reserved`` (the
    trials and results columns it would be written next to)."""
    if not _NAME.match(name):
        return (
            "is not a valid condition name (a letter, then letters, digits or '_'; an "
            "extra manifest column is a condition of its trials)"
        )
    if name in reserved:
        return (
            "is a condition (an extra manifest column) named like a column of the "
            "trials or results files; rename it"
        )
    return None


def type_column(cells: Sequence[str | None], fail: Callable[[int, str], Exception]) -> str:
    """The type of a condition column from its cells (stripped text, None when empty), by
    the partition keys' rule (:func:`dsest.dataset.infer_type`). ``fail(i, problem)``
    makes the error of cell ``i``: a number that is not finite (``nan``, ``inf``: no
    type holds it as a number) or a control character (no output can carry it)."""
    for i, cell in enumerate(cells):
        if cell is None:
            continue
        if _CONTROL.search(cell):
            raise fail(i, f"is {excerpt(cell)}: a condition cannot hold a control character")
        try:
            number = float(cell)
        except ValueError:
            continue
        if not math.isfinite(number):
            raise fail(i, f"is {excerpt(cell)}; a numeric condition must be finite")
    return infer_type([c for c in cells if c is not None])


def condition_fields(conditions: Mapping[str, str]) -> list[pa.Field]:
    """The (nullable) Arrow fields of conditions ``name -> type``, in order."""
    return [pa.field(name, KEY_TYPES[kind], nullable=True) for name, kind in conditions.items()]


def conditions_record(conditions: Mapping[str, str]) -> list[list[str]]:
    """Conditions ``name -> type`` as a provenance step records them under
    :data:`CONDITIONS_KEY`: ``[name, type]`` pairs, in column order (a JSON object's keys
    would be sorted)."""
    return [[name, kind] for name, kind in conditions.items()]


def conditions_of(provenance: Mapping[str, object] | None) -> dict[str, str]:
    """The conditions (name -> type, in column order) a file's provenance records: those of
    its latest step that records any (a results file carries its trials' ingest step in its
    chain; :func:`conditions_record`); empty for a file without conditions."""
    steps = provenance.get("steps") if provenance else None
    for step in reversed(steps if isinstance(steps, list) else []):
        config = step.get("config") if isinstance(step, Mapping) else None
        found = config.get(CONDITIONS_KEY) if isinstance(config, Mapping) else None
        if isinstance(found, list) and found:
            return {
                str(pair[0]): str(pair[1])
                for pair in found
                if isinstance(pair, list) and len(pair) == 2 and pair[1] in KEY_TYPES
            }
    return {}
