"""The selection of a trial's windows (:func:`dsest.ingest.manifest.windows_select`) and
the conditions of a manifest's entries (:func:`dsest.ingest.manifest.condition_types`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dsest.estimators.selection import parse
from dsest.ingest.manifest import ManifestEntry, condition_types, windows_select


def test_windows_select_is_relative_to_the_trials_start() -> None:
    text = windows_select([(11.0, 15.0), (17.0, 21.5)], start_s=11.0)
    assert text == "(t <= 4) or (t >= 6 and t <= 10.5)"
    assert windows_select([(None, 12.0), (14.5, None)], start_s=10.0) == ("(t <= 2) or (t >= 4.5)")
    assert windows_select([(None, None)], start_s=0.0) == "(t >= 0)"
    t = np.linspace(0.0, 10.5, 22)
    mask = parse(text).mask({"t": t})
    assert mask.tolist() == ((t <= 4) | ((t >= 6) & (t <= 10.5))).tolist()


def test_windows_select_parses_small_and_odd_times() -> None:
    text = windows_select([(0.3 + 1e-7, 1.1), (2.0, 3.0)], start_s=0.3)
    assert text == "(t >= 1.00000000003e-07 and t <= 0.8) or (t >= 1.7 and t <= 2.7)"
    t = np.array([0.0, 2e-7, 0.8, 0.81, 1.7, 2.7, 2.71])
    assert parse(text).mask({"t": t}).tolist() == [False, True, True, False, True, True, False]


def test_condition_types_of_the_entries() -> None:
    entry = ManifestEntry("a", "x", 0.0, 0.0, None, None, {"e": Path("e.csv")})
    assert condition_types([]) == {} and condition_types([entry]) == {}
    with_conditions = ManifestEntry(
        "a",
        "x",
        0.0,
        0.0,
        None,
        None,
        {},
        conditions=(("speed", "int64", 3), ("env", "string", None)),
    )
    assert list(condition_types([with_conditions]).items()) == [
        ("speed", "int64"),
        ("env", "string"),
    ]
