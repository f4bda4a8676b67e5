"""Field accessors of decoded messages: dict keys, attributes, indices, any message shape."""

from types import SimpleNamespace as NS

import pytest

from dsest.errors import InputError
from dsest.ingest.readers.messages import decode_each, getter

JSON = {"pose": {"position": {"x": 1.5}}, "data": [3.0, 4.0], "from": 9}
ROS = NS(pose=NS(position=NS(x=2.5)), data=[5.0, 6.0], header=NS(stamp=NS(sec=1, nanosec=2)))


@pytest.mark.parametrize(
    ("path", "message", "value"),
    [
        (("pose", "position", "x"), JSON, 1.5),
        (("pose", "position", "x"), ROS, 2.5),
        (("data", 1), JSON, 4.0),
        (("data", 1), ROS, 6.0),
        (("from",), JSON, 9),
        (("header", "stamp", "sec"), ROS, 1),
        ((), JSON, JSON),
    ],
)
def test_reads_the_path_of_messages_shaped_like_the_sample(path, message, value):
    assert getter(path, message)(message) == value
    assert getter(path)(message) == value  # no sample: the path is walked in each message


def test_keywords_and_other_names_are_attributes_too():
    message = NS(**{"class": 1.0, "two-words": 2.0})
    assert getter(("class",), message)(message) == 1.0
    assert getter(("two-words",), message)(message) == 2.0


@pytest.mark.parametrize(
    ("path", "other", "error"),
    [
        (("pose", "position", "x"), ROS, TypeError),  # built for dicts, given an object
        (("pose", "position", "x"), {"pose": {}}, KeyError),
        (("data", 1), {"data": [1.0]}, IndexError),
    ],
)
def test_a_message_of_another_shape_raises_for_the_caller_to_diagnose(path, other, error):
    with pytest.raises(error):
        getter(path, JSON)(other)
    with pytest.raises(AttributeError):
        getter(("pose", "position", "x"), ROS)(NS(pose=NS()))


def test_decode_each_decodes_in_order_and_names_the_first_message_that_fails():
    assert decode_each(int, ["1", "2"], topic="/t", order="file order", what="x", file="f") == [
        1,
        2,
    ]
    with pytest.raises(InputError) as err:
        decode_each(int, ["1", "b", "c"], topic="/pose", order="bag order", what="int", file="a")
    assert err.value.file == "a"
    assert err.value.problem == (
        "topic '/pose': message 2 (bag order) does not decode as int: ValueError: "
        "\"invalid literal for int() with base 10: 'b'\""
    )
    assert isinstance(err.value.__cause__, ValueError)
