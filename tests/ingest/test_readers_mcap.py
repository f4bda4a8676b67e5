"""MCAP reader on files written in the test by independent writers: ``mcap`` (JSON) and
``mcap_ros2.writer`` (standard ROS 2 message types), plus damaged and unusual files."""

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from dsest.errors import InputError
from dsest.ingest.mapping import parse_mapping
from dsest.ingest.readers.mcap import _Raw, read, split_chunk
from dsest.ingest.readers.registry import reader_for

T0_NS = 1_700_000_123_000_000_000

# ROS 2 message definitions as rosbag2 records them (written out here, independently of
# dsest.ingest.emit).
SEP = "=" * 80
HEADER = f"{SEP}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
POINT = f"{SEP}\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
MSGDEFS = {
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
    + HEADER
    + f"{SEP}\nMSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
    + POINT
    + f"{SEP}\nMSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\n"
    "float64 w 1\n",
    "geometry_msgs/msg/PointStamped": "std_msgs/Header header\ngeometry_msgs/Point point\n"
    + HEADER
    + POINT,
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n"
    + HEADER
    + f"{SEP}\nMSG: geometry_msgs/Wrench\nVector3 force\nVector3 torque\n"
    + f"{SEP}\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
    "sensor_msgs/msg/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
    "float64[] velocity\n"
    "float64[] effort\n" + HEADER,
}


def _source(doc, role="expert"):
    src = {"role": role, "format": "mcap", **doc}
    if role == "expert":
        src.setdefault("f1", {"topic": "/f", "field": "f"})
        src.setdefault("x2_hat", {"topic": "/r", "field": "x"})
    return parse_mapping({"source": [src]}, "map.toml").sources[0].for_axis("x")


def _stamp(ns):
    return {"sec": ns // 10**9, "nanosec": ns % 10**9}


def _json_file(path, n=200, shuffle=False, chunked=True, compression=CompressionType.ZSTD):
    """/x: nested JSON with a header stamp, /f and /r: flat, log time 1 ms after the stamp."""
    order = np.arange(n)
    if shuffle:
        order = np.random.default_rng(0).permutation(n)
    with open(path, "wb") as fh:
        w = Writer(fh, use_chunking=chunked, compression=compression, chunk_size=4096)
        w.start(profile="", library="test")
        sid = w.register_schema("Pose", "jsonschema", b'{"type": "object"}')
        cx = w.register_channel("/x", "json", sid)
        cf = w.register_channel("/f", "json", 0)
        cr = w.register_channel("/r", "json", 0)
        for i in order:
            ns = T0_NS + int(i) * 5_000_000
            x = float(np.sin(i / 20))
            w.add_message(
                cx,
                log_time=ns + 1_000_000,
                publish_time=ns,
                data=json.dumps(
                    {
                        "header": {"stamp": _stamp(ns), "frame_id": "base"},
                        "pose": {"position": {"x": x, "y": -x, "z": 0}},
                        "data": [1, 2, x],
                    }
                ).encode(),
            )
            w.add_message(
                cf,
                log_time=ns + 1_000_000,
                publish_time=ns,
                data=json.dumps({"f": 2 * x, "t_ms": ns / 1e6}).encode(),
            )
            w.add_message(
                cr, log_time=ns + 1_000_000, publish_time=ns, data=json.dumps({"x": x / 2}).encode()
            )
        w.finish()
    return path


def test_json_fields_log_time_and_header_stamp(tmp_path):
    path = _json_file(tmp_path / "j.mcap")
    log = read(path, _source({"x1": {"topic": "/x", "field": "pose.position.{axis}"}}))
    assert set(log) == {"x1", "f1", "x2_hat"}
    i = np.arange(200)
    assert np.allclose(log["x1"].v, np.sin(i / 20))
    assert np.allclose(log["f1"].v, 2 * np.sin(i / 20))
    assert np.allclose(log["x1"].t - T0_NS / 1e9, 0.001 + i * 0.005, atol=1e-6)
    stamped = read(
        path,
        _source(
            {
                "time": {"field": "header.stamp"},
                "x1": {"topic": "/x", "field": "data[2]", "scale": 10.0},
                "f1": {"topic": "/x", "field": "pose.position.y"},
                "x2_hat": {"topic": "/x", "field": "pose.position.x"},
            }
        ),
    )
    assert np.allclose(stamped["x1"].t - T0_NS / 1e9, i * 0.005, atol=1e-6)
    assert np.allclose(stamped["x1"].v, 10 * np.sin(i / 20))
    publish = read(
        path,
        _source(
            {"time": {"record": "publish_time"}, "x1": {"topic": "/x", "field": "pose.position.x"}}
        ),
    )
    assert np.allclose(publish["x1"].t, stamped["x1"].t)
    ms = read(
        path,
        _source(
            {
                "time": {"field": "t_ms", "unit": "ms"},
                "x1": {"topic": "/f", "field": "f"},
                "f1": {"topic": "/f", "field": "f"},
                "x2_hat": {"topic": "/f", "field": "f"},
            }
        ),
    )
    assert np.allclose(ms["x1"].t, stamped["x1"].t)
    assert reader_for("mcap") is read


@pytest.mark.parametrize(
    "chunked, compression",
    [
        (True, CompressionType.ZSTD),
        (True, CompressionType.LZ4),
        (True, CompressionType.NONE),
        (False, CompressionType.NONE),
    ],
)
def test_out_of_order_messages_are_sorted(tmp_path, chunked, compression):
    path = _json_file(tmp_path / "s.mcap", shuffle=True, chunked=chunked, compression=compression)
    log = read(path, _source({"x1": {"topic": "/x", "field": "pose.position.x"}}))
    assert (np.diff(log["x1"].t) > 0).all()
    assert np.allclose(log["x1"].v, np.sin(np.arange(200) / 20))


def test_chunk_walker_yields_what_mcap_iter_messages_yields(tmp_path):
    path = _json_file(tmp_path / "w.mcap", n=300, shuffle=True)
    with open(path, "rb") as fh:
        reference = [
            (c.id, m.sequence, m.log_time, m.publish_time, m.data)
            for _, c, m in make_reader(fh).iter_messages(log_time_order=False)
        ]
    from mcap.data_stream import ReadDataStream
    from mcap.reader import SeekingReader
    from mcap.records import Chunk
    from mcap.stream_reader import get_chunk_data_stream

    ours = []
    with open(path, "rb") as fh:
        summary = SeekingReader(fh).get_summary()
        for index in summary.chunk_indexes:
            fh.seek(index.chunk_start_offset + 9)
            stream, size = get_chunk_data_stream(Chunk.read(ReadDataStream(fh)))
            raws = {cid: _Raw(channel, None) for cid, channel in summary.channels.items()}
            assert split_chunk(stream.read(size), raws) > 0
            ours.extend(
                sorted(
                    (cid, r.log_time[i], r.publish_time[i], r.data[i])
                    for cid, r in raws.items()
                    for i in range(len(r.data))
                )
            )
    expect = [(cid, log, pub, data) for cid, _, log, pub, data in reference]
    assert sorted(ours) == sorted(expect) and len(ours) == 900
    only = {1: _Raw(summary.channels[1], None)}
    with open(path, "rb") as fh:
        fh.seek(summary.chunk_indexes[0].chunk_start_offset + 9)
        stream, size = get_chunk_data_stream(Chunk.read(ReadDataStream(fh)))
        split_chunk(stream.read(size), only)
    assert only[1].data == [d for c, _, _, d in expect if c == 1][: len(only[1].data)]
    with pytest.raises(ValueError, match="past the end"):
        split_chunk(b"\x05" + (100).to_bytes(8, "little") + b"\x00" * 30, {})


def _ros2_file(path, n=150, joints=("axis_x", "axis_y")):
    from mcap_ros2.writer import Writer as Ros2Writer

    with open(path, "wb") as fh:
        w = Ros2Writer(fh)
        schemas = {name: w.register_msgdef(name, text) for name, text in MSGDEFS.items()}
        for i in range(n):
            ns = T0_NS + i * 4_000_000
            header = {"stamp": _stamp(ns), "frame_id": "hman"}
            x = 0.05 * np.sin(i / 30)
            w.write_message(
                "/expert/pose",
                schemas["geometry_msgs/msg/PoseStamped"],
                {
                    "header": header,
                    "pose": {"position": {"x": x, "y": 2 * x, "z": 0}, "orientation": {"w": 1.0}},
                },
                log_time=ns + 300_000,
            )
            w.write_message(
                "/expert/wrench",
                schemas["geometry_msgs/msg/WrenchStamped"],
                {
                    "header": header,
                    "wrench": {"force": {"x": 100 * x, "y": 0, "z": 0}, "torque": {}},
                },
                log_time=ns + 200_000,
            )
            w.write_message(
                "/expert/received",
                schemas["geometry_msgs/msg/PointStamped"],
                {"header": header, "point": {"x": x / 2, "y": 0, "z": 0}},
                log_time=ns + 100_000,
            )
            w.write_message(
                "/novice/joint_states",
                schemas["sensor_msgs/msg/JointState"],
                {
                    "header": header,
                    "name": list(joints),
                    "position": [x, -x][: len(joints)],
                    "velocity": [],
                    "effort": [-60 * x, 60 * x][: len(joints)],
                },
                log_time=ns + 500_000,
            )
        w.finish()
    return path


ROS2_EXPERT = {
    "time": {"field": "header.stamp"},
    "x1": {"topic": "/expert/pose", "field": "pose.position.{axis}"},
    "f1": {"topic": "/expert/wrench", "field": "wrench.force.{axis}"},
    "x2_hat": {"topic": "/expert/received", "field": "point.x"},
}


def test_ros2_standard_types_and_joint_by_name(tmp_path):
    path = _ros2_file(tmp_path / "ros2.mcap")
    i = np.arange(150)
    x = 0.05 * np.sin(i / 30)
    log = read(path, _source(ROS2_EXPERT))
    assert np.allclose(log["x1"].v, x) and np.allclose(log["f1"].v, 100 * x)
    assert np.allclose(log["x2_hat"].v, x / 2)
    assert np.allclose(log["x1"].t - T0_NS / 1e9, i * 0.004, atol=1e-6)
    novice = parse_mapping(
        {
            "source": [
                {"role": "expert", "format": "mcap", **ROS2_EXPERT},
                {
                    "role": "novice",
                    "format": "mcap",
                    "x2": {"topic": "/novice/joint_states", "field": "position", "joint": "axis_y"},
                    "f2": {
                        "topic": "/novice/joint_states",
                        "field": "effort",
                        "joint": "axis_y",
                        "scale": -1.0,
                    },
                },
            ]
        },
        "m",
    ).sources[1]
    joints = read(path, novice)
    assert np.allclose(joints["x2"].v, -x) and np.allclose(joints["f2"].v, -60 * x)
    assert np.allclose(joints["x2"].t - T0_NS / 1e9, i * 0.004 + 0.0005, atol=1e-6)


def _fails(path, doc) -> str:
    with pytest.raises(InputError) as info:
        read(path, _source(doc))
    message = info.value.one_line()
    assert str(path) in message
    return message


def test_missing_topic_lists_the_topics(tmp_path):
    path = _ros2_file(tmp_path / "ros2.mcap")
    message = _fails(path, {**ROS2_EXPERT, "x1": {"topic": "/expert/pos", "field": "x"}})
    assert "x1.topic: no messages on topic '/expert/pos'" in message
    assert "/expert/pose" in message and "/novice/joint_states" in message


def test_missing_and_non_numeric_fields(tmp_path):
    path = _ros2_file(tmp_path / "ros2.mcap")
    message = _fails(
        path, {**ROS2_EXPERT, "x1": {"topic": "/expert/pose", "field": "pose.positon.x"}}
    )
    assert "x1.field" in message and "'positon'" in message and "position" in message
    message = _fails(
        path, {**ROS2_EXPERT, "x1": {"topic": "/expert/pose", "field": "header.frame_id"}}
    )
    assert "x1.field" in message and "is not numeric" in message and "'hman'" in message
    message = _fails(path, {**ROS2_EXPERT, "x1": {"topic": "/expert/pose", "field": "pose"}})
    assert "not numeric" in message and "position, orientation" in message
    message = _fails(
        path,
        {
            **ROS2_EXPERT,
            "x1": {"topic": "/novice/joint_states", "field": "position", "joint": "knee"},
        },
    )
    assert "no joint 'knee'" in message and "axis_x, axis_y" in message
    message = _fails(path, {**ROS2_EXPERT, "time": {"field": "header.frame_id"}})
    assert "time.field" in message and "neither a number nor a time" in message


def test_joint_index_beyond_the_values(tmp_path):
    path = _ros2_file(tmp_path / "short.mcap", joints=("axis_x",))
    message = _fails(
        path,
        {
            **ROS2_EXPERT,
            "x1": {"topic": "/novice/joint_states", "field": "velocity", "joint": "axis_x"},
        },
    )
    assert "has 0 element(s)" in message


def test_truncated_and_not_mcap_files(tmp_path):
    path = _json_file(tmp_path / "full.mcap", n=2000)
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 5, 12):
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(data[:cut])
        message = _fails(bad, {"x1": {"topic": "/x", "field": "pose.position.x"}})
        assert "not a readable MCAP file" in message and "mcap recover" in message
    other = tmp_path / "notes.mcap"
    other.write_text("time,x\n0,1\n")
    assert "not a readable MCAP file" in _fails(other, {"x1": {"topic": "/x", "field": "x"}})


def test_unknown_encoding_and_bad_json(tmp_path):
    path = tmp_path / "proto.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("Pose", "protobuf", b"\x00")
        cid = w.register_channel("/x", "protobuf", sid)
        bad = w.register_channel("/f", "json", 0)
        for i in range(3):
            w.add_message(cid, log_time=i, publish_time=i, data=b"\x08\x01")
            w.add_message(
                bad, log_time=i, publish_time=i, data=b'{"f": 1' if i == 1 else b'{"f": 1}'
            )
        w.finish()
    message = _fails(
        path, {"x1": {"topic": "/x", "field": "x"}, "x2_hat": {"topic": "/f", "field": "f"}}
    )
    assert "no decoder for message encoding 'protobuf'" in message
    message = _fails(
        path, {"x1": {"topic": "/f", "field": "f"}, "x2_hat": {"topic": "/f", "field": "f"}}
    )
    assert "topic '/f': message 2 (file order) does not decode as json" in message


def test_duplicate_timestamps_on_a_topic(tmp_path):
    path = tmp_path / "dup.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        cid = w.register_channel("/x", "json", 0)
        for i, t in enumerate([0, 10, 10, 20]):
            w.add_message(
                cid, log_time=t, publish_time=t, data=json.dumps({"x": float(i)}).encode()
            )
        w.finish()
    message = _fails(
        path,
        {
            "x1": {"topic": "/x", "field": "x"},
            "f1": {"topic": "/x", "field": "x"},
            "x2_hat": {"topic": "/x", "field": "x"},
        },
    )
    assert "topic '/x': duplicate timestamp" in message


def _int_file(path, n=50):
    """/p: an encoder's integer counts and a float force, JSON, one message per 5 ms."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        cid = w.register_channel("/p", "json", 0)
        for i in range(n):
            ns = T0_NS + i * 5_000_000
            w.add_message(
                cid,
                log_time=ns,
                publish_time=ns,
                data=json.dumps(
                    {"counts": int(1000 * np.sin(i / 10)), "force": 0.5 * i + 0.25}
                ).encode(),
            )
        w.finish()
    return path


def test_integer_positions_need_an_explicit_scale(tmp_path):
    path = _int_file(tmp_path / "int.mcap")
    doc = {
        "x1": {"topic": "/p", "field": "counts"},
        "f1": {"topic": "/p", "field": "force"},
        "x2_hat": {"topic": "/p", "field": "force"},
    }
    message = _fails(path, doc)
    assert (
        "mapping key source 'expert'.x1: topic '/p' field 'counts' holds integers "
        "(millimetres or encoder counts, most likely), not float metres"
    ) in message
    assert "add scale = ... to source 'expert'.x1" in message
    doc["x1"]["scale"] = 1e-5  # metres per count
    log = read(path, _source(doc))
    assert log["x1"].v.dtype == np.float64
    assert np.allclose(
        log["x1"].v, 1e-5 * np.array([int(1000 * np.sin(i / 10)) for i in range(50)])
    )
