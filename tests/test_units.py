"""Delays and trial lengths typed by a user (dsest.units): one parser, one error."""

import pytest

from dsest.errors import ConfigError
from dsest.units import parse_delay, parse_delays, parse_durations


def test_a_delay_is_seconds_or_milliseconds():
    for text, seconds in [
        ("0.08", 0.08),
        ("0.08s", 0.08),
        ("80ms", 0.08),
        ("80 ms", 0.08),
        ("160MS", 0.16),
        (" 1e-1 ", 0.1),
        ("0", 0.0),
        ("-0", 0.0),
        ("320ms", 0.32),
    ]:
        assert parse_delay(text, "delay_s") == seconds, text
    # exactly the number typed: 80ms is 80 / 1000, not 80 * 1e-3 (0.08 vs 0.08000000000000002)
    assert all(parse_delay(f"{i}ms", "d") == float(f"{i / 1000!r}") for i in range(2000))
    assert parse_delays("0, 80ms,0.16s", "delays") == [0.0, 0.08, 0.16]


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "-1", "-5ms", "NaNms"])
def test_a_delay_that_is_not_finite_and_positive_is_one_error(text):
    with pytest.raises(ConfigError) as info:
        parse_delay(text, "delay_s")
    assert info.value.key == "delay_s"
    assert info.value.problem == (
        f"must be a finite number of seconds >= 0 (e.g. 0.08, 0.08s or 80ms), got {text!r}"
    )


@pytest.mark.parametrize("text", ["soon", "ms", "80 us", "0x10", "1,5", ""])
def test_a_delay_that_is_not_a_number_says_how_to_write_one(text):
    with pytest.raises(ConfigError, match="must be a number of seconds"):
        parse_delay(text, "delay_s")
    with pytest.raises(ConfigError, match="'auto'"):
        parse_delay(text, "delay_s", auto=True)


def test_lists_and_lengths():
    with pytest.raises(ConfigError, match="at least one delay"):
        parse_delays(" , ", "delays")
    with pytest.raises(ConfigError, match="got 'nan'"):
        parse_delays("0,nan", "delays")
    assert parse_durations("10,20s,500ms", "durations_s") == [10.0, 20.0, 0.5]
    for bad in ("0", "-1", "inf", "ten"):
        with pytest.raises(ConfigError, match="number of seconds"):
            parse_durations(bad, "durations_s")
