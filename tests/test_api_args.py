"""dsest.api_args: the model keywords and the track configuration, checked by keyword."""

import pytest

from dsest.api_args import model_keywords, track_config_of
from dsest.errors import ConfigError
from dsest.estimators.defaults import DEFAULT_TAU_S, DEFAULT_VELOCITY_WINDOW_S


def test_model_keywords_defaults_and_values():
    assert model_keywords("k", None, None) == {
        "model": "k",
        "velocity_window_s": DEFAULT_VELOCITY_WINDOW_S,
        "robot": None,
    }
    given = model_keywords("kb", 0.1, "h-man")
    assert given["model"] == "kb"
    assert given["velocity_window_s"] == 0.1
    assert given["robot"] is not None
    assert {axis for axis, _ in given["robot"]} >= {"x", "y"}


@pytest.mark.parametrize(
    ("model", "window", "key"),
    [(3, None, "model"), ("k", 0.1, "velocity_window_s"), ("kb", "0.1", "velocity_window_s")],
)
def test_model_keywords_name_the_keyword(model, window, key):
    with pytest.raises(ConfigError) as caught:
        model_keywords(model, window, None)
    assert caught.value.key == key


def _track(**given):
    keywords = {
        "methods": "ols,nwls",
        "tau_s": None,
        "window_s": None,
        "rate_hz": 10.0,
        "eps_m": 1e-4,
        "min_excitation_m": 1e-3,
        "reference": None,
        "offsets": "start",
        "jobs": 1,
        "model": "k",
        "velocity_window_s": None,
        "robot": None,
    }
    return track_config_of(**{**keywords, **given})


def test_track_config_of():
    config = _track()
    assert config.methods == ("ols", "nwls")
    assert config.tau_s == DEFAULT_TAU_S  # neither tau_s nor window_s: the default
    assert config.window_s is None
    assert config.velocity_window_s == DEFAULT_VELOCITY_WINDOW_S
    windowed = _track(window_s=2, model="kb", velocity_window_s=0.1)
    assert (windowed.tau_s, windowed.window_s) == (None, 2.0)
    assert (windowed.model, windowed.velocity_window_s) == ("kb", 0.1)


@pytest.mark.parametrize(
    ("given", "key"),
    [
        ({"reference": "yes"}, "reference"),
        ({"rate_hz": "10"}, "rate_hz"),
        ({"jobs": 1.5}, "jobs"),
        ({"model": None}, "model"),
    ],
)
def test_track_config_of_names_the_keyword(given, key):
    with pytest.raises(ConfigError) as caught:
        _track(**given)
    assert caught.value.key == key
