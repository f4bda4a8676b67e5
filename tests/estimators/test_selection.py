"""``--select EXPR``: the grammar of dsest.estimators.selection, checked against numpy."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from dsest.errors import ConfigError, InputError
from dsest.estimators.selection import CHANNELS, Selection, SelectionError, parse
from dsest.estimators.selection_tokens import spelled, tokens

RNG = np.random.default_rng(7)
N = 500
CH = {name: RNG.normal(0.0, 0.01 if name != "t" else 1.0, N) for name in CHANNELS}
CH["f1"] = RNG.normal(0.0, 1.0, N)
CH["f2"] = RNG.normal(0.0, 1.0, N)
x1, x2, f1, f2, v2, t = (CH[k] for k in ("x1", "x2", "f1", "f2", "v2", "t"))


def mask(text: str, units: str = "linear") -> np.ndarray:
    out = parse(text, units=units).mask(CH)
    assert out.dtype == np.bool_ and out.shape == (N,)
    return out


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("x2 < 0.001", x2 < 0.001),
        ("x2 <= 0.001", x2 <= 0.001),
        ("x2 > 0.001", x2 > 0.001),
        ("x2 >= 0.001", x2 >= 0.001),
        ("x2 == x2", x2 == x2),
        ("x2 != x1", x2 != x1),
        ("x2 >= x1", x2 >= x1),
        ("abs(f2) > 0.5", np.abs(f2) > 0.5),
        ("x1 + x2 > 0", x1 + x2 > 0),
        ("x1 - x2 > 0", x1 - x2 > 0),
        ("x1 * f1 > 0.001 N*m", x1 * f1 > 0.001),
        ("-x2 > 0", -x2 > 0),
        ("+x2 > 0", x2 > 0),
        ("x2 > 0 and f2 > 0", (x2 > 0) & (f2 > 0)),
        ("x2 > 0 or f2 > 0", (x2 > 0) | (f2 > 0)),
        ("not x2 > 0", ~(x2 > 0)),
        ("not not x2 > 0", x2 > 0),
        ("-0.005 < x2 < 0.005", (-0.005 < x2) & (x2 < 0.005)),
        ("0 < x2 <= x1 < 1", (0 < x2) & (x2 <= x1) & (x1 < 1)),
        ("t > 0 and t < 1 and x2 > 0 and f1 > 0", (t > 0) & (t < 1) & (x2 > 0) & (f1 > 0)),
        ("x2 > 0 or f2 > 0 or v2 > 0", (x2 > 0) | (f2 > 0) | (v2 > 0)),
    ],
)
def test_every_operator_is_numpys(text, expected):
    np.testing.assert_array_equal(mask(text), expected)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # and binds tighter than or, not tighter than and, comparisons tighter than not
        ("x2 > 0 or f2 > 1 and v2 > 0", (x2 > 0) | ((f2 > 1) & (v2 > 0))),
        ("x2 > 0 and f2 > 1 or v2 > 0", ((x2 > 0) & (f2 > 1)) | (v2 > 0)),
        ("not x2 > 0 or f2 > 0", (~(x2 > 0)) | (f2 > 0)),
        ("not (x2 > 0 or f2 > 0)", ~((x2 > 0) | (f2 > 0))),
        ("(x2 > 0 or f2 > 1) and v2 > 0", ((x2 > 0) | (f2 > 1)) & (v2 > 0)),
        # * before + and -, left to right, unary minus on its operand
        ("0.002 + 3 * x2 > 0.001", 0.002 + 3 * x2 > 0.001),
        ("x1 - x2 - x2 > 0", (x1 - x2) - x2 > 0),
        ("x1 - (x2 - x2) > 0", x1 > 0),
        ("-x2 * 2 > 0.001", (-x2) * 2 > 0.001),
        ("abs(x1 - x2) * 2 > 0.01", np.abs(x1 - x2) * 2 > 0.01),
        ("abs(x2) > abs(x1)", np.abs(x2) > np.abs(x1)),
        ("((x2)) > ((0))", x2 > 0),
    ],
)
def test_precedence(text, expected):
    np.testing.assert_array_equal(mask(text), expected)


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("2 mm", 0.002),
        ("2mm", 0.002),
        ("3 cm", 0.03),
        ("5 um", 5e-6),
        ("5 µm", 5e-6),
        ("1.5 m", 1.5),
        ("2.5e-1 mm", 2.5e-4),
        (".5 mm", 5e-4),
    ],
)
def test_lengths_convert_to_metres_exactly(text, value):
    sel = parse(f"x2 >= {text}")
    just = np.array([np.nextafter(value, -np.inf), value, np.nextafter(value, np.inf)])
    assert sel.mask({"x2": just}).tolist() == [False, True, True]


def test_every_millimetre_is_as_typed():
    # 3 mm is 3/1000 correctly rounded (0.003), not 3 * 0.001 (0.0030000000000000001)
    values = np.arange(2000) / 1000
    for i in range(0, 2000, 7):
        got = parse(f"x2 >= {i} mm").mask({"x2": values})
        assert int(np.argmax(got)) == i


@pytest.mark.parametrize(
    ("text", "units", "channel", "si"),
    [
        ("f2 > 50 mN", "linear", "f2", 0.05),
        ("f2 > 0.05 N", "linear", "f2", 0.05),
        ("t > 10 ms", "linear", "t", 0.01),
        ("v2 > 20 mm/s", "linear", "v2", 0.02),
        ("a2 > 2 m/s^2", "linear", "a2", 2.0),
        ("a2 > 2 m/s²", "linear", "a2", 2.0),
        ("f2 > 1.5 N*m", "rotary", "f2", 1.5),
        ("f2 > 1.5 N·m", "rotary", "f2", 1.5),
        ("f2 > 1.5 Nm", "rotary", "f2", 1.5),
        ("x2 > 3 deg", "rotary", "x2", math.pi / 60),
        ("x2 > 50 mrad", "rotary", "x2", 0.05),
        ("v2 > 90 deg/s", "rotary", "v2", math.pi / 2),
        ("a2 > 1 rad/s^2", "rotary", "a2", 1.0),
    ],
)
def test_units_convert_to_si(text, units, channel, si):
    values = np.array([si * (1 - 1e-12), si * (1 + 1e-12)])
    assert parse(text, units=units).mask({channel: values}).tolist() == [False, True]


def test_a_product_multiplies_the_units_and_a_bare_number_takes_the_other_sides():
    np.testing.assert_array_equal(mask("x1 * 1000 > 2 mm"), x1 * 1000 > 0.002)
    np.testing.assert_array_equal(mask("2 mm * x2 < 1 mm*mm"), 0.002 * x2 < 1e-6)
    np.testing.assert_array_equal(mask("x2 + 1 mm > 2"), x2 + 0.001 > 2)


@pytest.mark.parametrize(
    ("text", "position", "token", "says"),
    [
        ("", 1, "the end of the expression", "the selection is empty"),
        ("x2 >> 0", 5, "'>'", "expected a number, a channel, 'abs' or '('"),
        ("x2 > ", 6, "the end of the expression", "expected a number"),
        ("x3 > 0", 1, "'x3'", "unknown channel (channels: t, x1,"),
        ("x2 > 0 && f2 > 0", 8, "'&'", "use 'and'"),
        ("x2 > 0 || f2 > 0", 8, "'|'", "use 'or'"),
        ("!(x2 > 0)", 1, "'!'", "use 'not'"),
        ("x2 = 0", 4, "'='", "use '=='"),
        ("x2 / 2 > 0", 4, "'/'", "no division"),
        ("x2 > 0,5", 7, "','", "decimal point"),
        ("abs x2 > 0", 5, "'x2'", "expected '(' after abs"),
        ("abs(x2 + 1", 11, "the end of the expression", "expected ')' to close abs("),
        ("(x2 > 0", 8, "the end of the expression", "close the '(' at 1"),
        ("x2 > 0)", 7, "')'", "expected 'and', 'or', an operator or the end"),
        ("x2 > 0 x1", 8, "'x1'", "expected 'and', 'or'"),
        ("x2", 1, "'x2'", "must be a condition (e.g. x2 > 0), not a number"),
        ("abs(x2)", 1, "'abs(x2)'", "must be a condition"),
        ("1 > 0", 1, "'1 > 0'", "uses no channel"),
        ("x2 > 0 and 3", 12, "'3'", "'and' needs a condition here"),
        ("not x2", 5, "'x2'", "'not' needs a condition here"),
        ("(x2 > 0) + 1 > 0", 1, "'(x2 > 0)'", "'+' needs a number here"),
        ("abs(x2 > 0) > 1", 5, "'x2 > 0'", "'abs' needs a number here"),
        ("(x2 > 0) > f2", 1, "'(x2 > 0)'", "'>' needs a number here"),
        ("x2 > 3 deg", 6, "'3 deg'", "'x2' is in m and '3 deg' in rad"),
        ("f2 > 1 N*m", 6, "'1 N*m'", "'f2' is in N and '1 N*m' in N·m"),
        ("t > 2 mm", 5, "'2 mm'", "'t' is in s and '2 mm' in m"),
        ("x2 > 2 mm/s", 6, "'2 mm/s'", "in m/s: the comparison '>' needs one unit"),
        ("x2 + f2 > 0", 6, "'f2'", "a sum needs one unit on both sides"),
        ("x2 - t > 0", 6, "'t'", "a difference needs one unit"),
        ("0 < x2 < 1 N", 10, "'1 N'", "'x2' is in m and '1 N' in N"),
        ("x2 > 2 mm*x2", 6, "'2 mm*x2'", "in m²"),
        ("x2 > 1e", 7, "'e'", "unknown unit (units: m, cm, mm,"),  # 1, then e
        ("x2 > 2 inch", 8, "'inch'", "unknown unit"),
        ("x2 > 2 mmx", 8, "'mmx'", "unknown unit"),
        ("x2 > 20 °C", 9, "'°C'", "unknown unit"),
        ("x2 > 2 x1", 8, "'x1'", "expected 'and', 'or'"),
        ("(" * 40 + "x2 > 0" + ")" * 40, 33, "'('", "nested more than 32 deep"),
        ("-" * 40 + "x2 > 0", 33, "'-'", "nested more than 32 deep"),
        ("not " * 40 + "x2 > 0", 129, "'not'", "nested more than 32 deep"),
        ("x2" + " + x2" * 150 + " > 0", 501, "'x2'", "longer than 200 tokens"),
        ("abs(" * 40 + "x2" + ")" * 40 + " > 0", 129, "'abs'", "nested more than 32 deep"),
    ],
)
def test_each_error_names_its_position_and_token(text, position, token, says):
    with pytest.raises(SelectionError) as info:
        parse(text)
    error = info.value
    assert error.position == position
    assert f"at position {position}, {token}: " in str(error)
    assert says in str(error)
    assert str(error).startswith("select: ")
    assert isinstance(error, ConfigError) and error.key == "select"


def test_a_rotary_trial_takes_radians_and_torques():
    assert parse("x2 > 3 deg", units="rotary").columns == ("x2",)
    with pytest.raises(SelectionError, match=r"'x2' is in rad and '2 mm' in m"):
        parse("x2 > 2 mm", units="rotary")
    with pytest.raises(SelectionError, match=r"'f2' is in N·m and '1 N' in N"):
        parse("f2 > 1 N", units="rotary")
    with pytest.raises(ConfigError, match="units: must be 'linear' or 'rotary'"):
        parse("x2 > 0", units="angular")


def test_columns_lists_each_channel_once_in_order_of_first_use():
    sel = parse("abs(f2) > 0.05 N and x2 > 0 or f2 < -1 and t > 1 s")
    assert sel.columns == ("f2", "x2", "t")
    assert isinstance(sel, Selection) and str(sel) == sel.text


def test_a_missing_column_is_named_with_its_position():
    sel = parse("x2 > 0 and abs(f2) > 0.05 N")
    for channels in ({"x2": x2}, {"x2": x2, "f2": None}):
        with pytest.raises(SelectionError) as info:
            sel.mask(channels)
        assert info.value.column == "f2" and info.value.position == 16
        assert "at position 16, 'f2': the trial has no column 'f2' (its channels: x2)" in str(
            info.value
        )


def test_arrays_of_other_shapes_are_bad_data():
    sel = parse("x2 > 0 and f2 > 0")
    with pytest.raises(InputError, match=r"column 'f2': has 3 samples and 'x2' has 4"):
        sel.mask({"x2": np.zeros(4), "f2": np.zeros(3)})
    with pytest.raises(InputError, match=r"column 'x2': must be 1-D"):
        sel.mask({"x2": np.zeros((2, 2)), "f2": np.zeros(4)})


def test_a_nan_sample_is_never_selected():
    values = np.array([1.0, np.nan, -1.0])
    assert parse("x2 > 0").mask({"x2": values}).tolist() == [True, False, False]
    assert parse("not x2 > 0").mask({"x2": values}).tolist() == [False, False, True]
    assert parse("x2 != 0").mask({"x2": values}).tolist() == [True, False, True]


def test_the_error_survives_pickling():
    with pytest.raises(SelectionError) as info:
        parse("x2 > 0").mask({})
    again = pickle.loads(pickle.dumps(info.value))
    assert (str(again), again.position, again.column, again.key) == (
        str(info.value),
        1,
        "x2",
        "select",
    )


def test_tokens_and_units_spelled():
    kinds = [(tok.kind, tok.text) for tok in tokens("abs(f2)>=1.5 N*m")]
    assert kinds == [
        ("name", "abs"),
        ("op", "("),
        ("name", "f2"),
        ("op", ")"),
        ("op", ">="),
        ("number", "1.5 N*m"),
        ("end", ""),
    ]
    # a unit joiner followed by a channel ends the unit: 2 mm * x2
    assert [tok.text for tok in tokens("2 mm*x2")] == ["2 mm", "*", "x2", ""]
    assert spelled((1, 0, -2, 0)) == "m/s²"
    assert spelled((1, 1, 0, 0)) == "N·m"
    assert spelled((0, 0, -1, 1)) == "rad/s"
    assert spelled((0, 0, -4, 0)) == "1/s^4"
    assert spelled(None) == "no unit"
