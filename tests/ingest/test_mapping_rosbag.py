"""Mapping files for ROS bags: MCAP's keys with format = "rosbag", the bag's one record time,
and which paths a source's log may be (a rosbag2 bag is a folder)."""

import pytest

from dsest.errors import InputError
from dsest.ingest.mapping import CHANNEL_KEYS, TIME_KEYS, parse_mapping

EXPERT = {
    "role": "expert",
    "x1": {"topic": "/p", "field": "pose.position.{axis}"},
    "f1": {"topic": "/w", "field": "wrench.force.{axis}"},
    "x2_hat": {"topic": "/r", "field": "point.x"},
    "x2_hat_sent": {"topic": "/r", "field": "header.stamp"},
}


def _parse(source, default_format=None):
    return parse_mapping({"source": [source]}, "map.toml", default_format).sources[0]


def _error(source) -> str:
    with pytest.raises(InputError) as info:
        _parse(source)
    line = info.value.one_line()
    assert line.startswith("map.toml: mapping key ")
    return line


def test_the_keys_of_mcap_and_the_bag_time_by_default():
    assert CHANNEL_KEYS["rosbag"] == CHANNEL_KEYS["mcap"]
    assert TIME_KEYS["rosbag"] == TIME_KEYS["mcap"]
    src = _parse(EXPERT, default_format="rosbag").for_axis("y")
    assert src.format == "rosbag"
    assert src.time is not None and src.time.field is None and src.time.record == "log_time"
    assert src.channels["x1"].field == "pose.position.y" and src.channels["x1"].topic == "/p"
    assert src.channels["x2_hat_sent"].is_stamp
    stamped = _parse(
        {**EXPERT, "format": "rosbag", "time": {"field": "header.stamp", "offset_s": 1.5}}
    )
    assert stamped.time.field == "header.stamp" and stamped.time.offset_s == 1.5


def test_a_bag_has_one_record_time():
    assert (
        _parse({**EXPERT, "format": "rosbag", "time": {"record": "log_time"}}).time.record
        == "log_time"
    )
    line = _error({**EXPERT, "format": "rosbag", "time": {"record": "publish_time"}})
    assert "time.record: is 'publish_time'; expected one of log_time" in line
    line = _error({**EXPERT, "format": "rosbag", "time": {"record": "log_time", "unit": "ms"}})
    assert "record times are nanoseconds" in line


def test_topic_and_field_are_required():
    line = _error({**EXPERT, "format": "rosbag", "x1": {"field": "x"}})
    assert "x1.topic: missing: the bag topic holding this channel" in line
    line = _error({**EXPERT, "format": "rosbag", "x1": {"topic": "/p", "column": "x"}})
    assert "x1.column: unknown key; expected one of topic, field, joint" in line


def test_a_rosbag_log_may_be_a_folder_a_csv_log_may_not(tmp_path):
    bag = _parse({**EXPERT, "format": "rosbag"})
    csv = _parse(
        {
            "role": "expert",
            "format": "csv",
            "time": {"column": "t"},
            "x1": {"column": "a"},
            "f1": {"column": "b"},
            "x2_hat": {"column": "c"},
        }
    )
    folder, file = tmp_path / "bag", tmp_path / "log.csv"
    folder.mkdir()
    file.write_text("t\n")
    assert bag.log_exists(folder) and bag.log_exists(file)
    assert csv.log_exists(file) and not csv.log_exists(folder)
    assert not bag.log_exists(tmp_path / "absent")
