"""``dsest.estimate``, ``dsest.track`` and ``dsest.run`` with ``select`` and ``contact``:
the command line's ``--select`` and ``--contact`` (#24), errors by keyword."""

from __future__ import annotations

import warnings
from pathlib import Path

import polars as pl
import pytest
from click.testing import CliRunner
from polars.testing import assert_frame_equal

import dsest
from dsest.api_args import selection_keywords, selection_shown
from dsest.cli.main import cli
from dsest.errors import ConfigError, InputError
from tests.builders import write_trials
from tests.cli.test_estimate_select import _device_table
from tests.estimators.wall import K


@pytest.fixture
def wall_file(tmp_path: Path) -> Path:
    return write_trials(tmp_path / "wall.parquet", [_device_table()])


def _cli(*args: str) -> None:
    result = CliRunner().invoke(cli, [*args, "-q"])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(
    ("keywords", "options"),
    [({"select": "x2 > 0"}, ["--select", "x2 > 0"]), ({"contact": "auto"}, ["--contact", "auto"])],
)
def test_estimate_and_track_equal_the_command_line(
    wall_file: Path, tmp_path: Path, keywords: dict[str, str], options: list[str]
) -> None:
    common = ["--methods", "naive", "--offsets", "fit"]
    _cli("estimate", str(wall_file), "-o", str(tmp_path / "r.parquet"), *common, *options)
    _cli("track", str(wall_file), "-o", str(tmp_path / "t.parquet"), *common, *options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = dsest.estimate(wall_file, methods="naive", offsets="fit", **keywords)
        tracks = dsest.track(wall_file, methods="naive", offsets="fit", **keywords)
    assert_frame_equal(results, pl.read_parquet(tmp_path / "r.parquet"))
    assert_frame_equal(tracks, pl.read_parquet(tmp_path / "t.parquet"))
    assert abs(results["k_hat"][0] - K) < 0.005 * K and results["segments"][0] == 3
    for frame in (results, tracks):
        step = dsest.provenance_of(frame)["steps"][-1]
        assert all(step["config"][k] == v for k, v in keywords.items())
        assert all(f"{k}={v!r}" in step["command"] for k, v in keywords.items())


def test_a_frame_in_memory_is_selected_too(wall_file: Path) -> None:
    trials = dsest.read(wall_file)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tracks = dsest.track(trials, methods="naive", select="x2 > 0", tau_s=float("inf"))
        with pytest.raises(InputError) as caught:
            dsest.estimate(trials, methods="naive", select="x2 > 1 m")
    assert abs(tracks["k_hat"][-1] - K) < 0.01 * K
    assert "selects no sample" in str(caught.value) and "wall" in str(caught.value)


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"select": "x2 >> 0"}, "select"),
        ({"select": 3}, "select"),
        ({"contact": "on"}, "contact"),
        ({"contact": True}, "contact"),
    ],
)
def test_bad_selections_name_the_keyword(wall_file: Path, kwargs: dict, key: str) -> None:
    for call in (dsest.estimate, dsest.track):
        with pytest.raises(ConfigError) as caught:
            call(wall_file, **kwargs)
        assert caught.value.key == key


def test_the_keywords_and_how_a_call_shows_them() -> None:
    assert selection_keywords(None, None) == {"select": None, "contact": "off"}
    assert selection_keywords("x2 > 0", "auto") == {"select": "x2 > 0", "contact": "auto"}
    assert selection_shown(None, "off") == {}
    assert selection_shown("x2 > 0", "auto") == {"select": "x2 > 0", "contact": "auto"}


def test_run_passes_the_selection_to_its_estimate(tmp_path: Path) -> None:
    small = {"protocol": {"repeats": 1, "delays_s": [0.0]}, "duration_s": 10.0}
    with pytest.raises(ConfigError) as caught:
        dsest.run(out_dir=tmp_path / "bad", select="x2 >> 0", **small)
    assert caught.value.key == "select" and not (tmp_path / "bad").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = dsest.run(out_dir=tmp_path / "r", methods="naive", select="t > 1", **small)
    assert (results["n_selected"] < results["n"]).all()
    step = dsest.provenance_of(results)["steps"][-1]
    assert step["config"]["select"] == "t > 1" and "select='t > 1'" in step["command"]
