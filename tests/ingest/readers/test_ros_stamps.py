"""ROS times as packet stamps and as time bases: the known packet exchange of
tests/ingest/test_echo_ingest.py, logged by ROS recorders instead of CSV loggers.

The expert's bag holds x1 and f1 (PoseStamped, WrenchStamped), the received x2_hat in a
PointStamped whose ``header.stamp`` is the novice's send time (a ``builtin_interfaces/msg/
Time`` on the novice's clock: ``x2_hat_sent``), and the echo in a PointStamped whose stamp
is the echoed expert time (``x1_tilde_sent``); the bag time (receive time) is the time
base. The novice's JointState carries its own clock in ``header.stamp``. Written as
rosbag2 (.db3), ROS 1 .bag and ROS 2 MCAP, and as JSON MCAP with ROS 1 ``secs``/``nsecs``,
each must ingest to the trial the CSV logs with numeric stamps give."""

import json

import numpy as np
import polars as pl
import pytest
from mcap.writer import Writer as JsonWriter
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from dsest.errors import InputError
from dsest.ingest.manifest import TrialDefaults
from dsest.ingest.mapping import parse_mapping
from dsest.ingest.readers.registry import reader_for
from dsest.jobs.context import JobContext
from dsest.jobs.ingest_logs import IngestConfig, ingest_files
from tests.ingest.test_echo_ingest import (  # noqa: F401 - exchange is a fixture
    BASE_S,
    NOVICE_BEHIND,
    STAMP1,
    STAMP2,
    X2_HAT,
    _mapping,
    _write_logs,
    exchange,
)
from tests.ingest.test_readers_mcap import MSGDEFS

COLUMNS = ("t", "x1", "f1", "x2_hat", "x1_tilde", "x2", "f2", "delay_x2_hat_s", "delay_x1_tilde_s")
MAPPING = f"""
[[source]]
name = "expert"
role = "expert"
x1 = {{ topic = "/expert/pose", field = "pose.position.{{axis}}" }}
f1 = {{ topic = "/expert/wrench", field = "wrench.force.{{axis}}" }}
x2_hat = {{ topic = "/expert/remote", field = "point.{{axis}}" }}
x2_hat_sent = {{ topic = "/expert/remote", field = "header.stamp" }}
x1_tilde_sent = {{ topic = "/expert/echo", field = "header.stamp", unit = "ms" }}  # a Time: s

[[source]]
name = "novice"
role = "novice"
time = {{ field = "header.stamp", offset_s = {NOVICE_BEHIND} }}
x2 = {{ topic = "/novice/joint_states", field = "position", joint = "axis_{{axis}}" }}
f2 = {{ topic = "/novice/joint_states", field = "effort", joint = "axis_{{axis}}", scale = -1.0 }}
"""


def _ns(seconds):
    return np.round(np.asarray(seconds) * 1e9).astype(np.int64)


def _messages(csv_files):
    """(topic, type, record ns, stamp ns, fields) of every message, from the CSV logs."""
    expert, novice = (pl.read_csv(f) for f in csv_files)
    rows = _ns(expert["time_ms"].to_numpy() * 1e-3)
    sent2 = _ns(expert["rx_stamp_ms"].to_numpy() * 1e-3)
    sent1 = _ns(expert["echo_stamp_ms"].to_numpy() * 1e-3)
    x1 = expert["pos_x_mm"].to_numpy() * 1e-3
    f1 = expert["force_x"].to_numpy()
    x2_hat = expert["remote_x_mm"].to_numpy() * 1e-3
    out = []
    for i, ns in enumerate(rows):
        out.append(("/expert/pose", "geometry_msgs/msg/PoseStamped", ns, ns, x1[i]))
        out.append(("/expert/wrench", "geometry_msgs/msg/WrenchStamped", ns, ns, f1[i]))
        out.append(("/expert/remote", "geometry_msgs/msg/PointStamped", ns, sent2[i], x2_hat[i]))
        out.append(("/expert/echo", "geometry_msgs/msg/PointStamped", ns, sent1[i], 0.0))
    tn = _ns(novice["t_s"].to_numpy())
    x2, f2 = novice["pos_x_mm"].to_numpy() * 1e-3, novice["force_x"].to_numpy()
    novice_msgs = [
        ("/novice/joint_states", "sensor_msgs/msg/JointState", ns + 300_000, ns, (x2[i], f2[i]))
        for i, ns in enumerate(tn)
    ]
    return out, novice_msgs


def _rosbags_message(store, msgtype, stamp_ns, value, seq):
    T = store.types
    time = T["builtin_interfaces/msg/Time"](
        sec=int(stamp_ns // 10**9), nanosec=int(stamp_ns % 10**9)
    )
    extra = {"seq": seq} if "seq" in T["std_msgs/msg/Header"].__dataclass_fields__ else {}
    header = T["std_msgs/msg/Header"](**extra, stamp=time, frame_id="hman")

    def vec(name, x):
        return T[f"geometry_msgs/msg/{name}"](x=float(x), y=0.0, z=0.0)

    if msgtype.endswith("PoseStamped"):
        q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        return T[msgtype](
            header=header,
            pose=T["geometry_msgs/msg/Pose"](position=vec("Point", value), orientation=q),
        )
    if msgtype.endswith("WrenchStamped"):
        return T[msgtype](
            header=header,
            wrench=T["geometry_msgs/msg/Wrench"](
                force=vec("Vector3", value), torque=vec("Vector3", 0.0)
            ),
        )
    if msgtype.endswith("PointStamped"):
        return T[msgtype](header=header, point=vec("Point", value))
    return T[msgtype](
        header=header,
        name=["axis_x", "axis_y"],
        position=np.array([value[0], 0.0]),
        velocity=np.zeros(0),
        effort=np.array([value[1], 0.0]),
    )


def _write_rosbag(messages, dest, kind):
    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    writer = Writer1(dest) if kind == "ros1" else Writer2(dest, version=8)
    serialize = store.serialize_ros1 if kind == "ros1" else store.serialize_cdr
    with writer:
        connections = {}
        for i, (topic, msgtype, record_ns, stamp_ns, value) in enumerate(messages):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            msg = _rosbags_message(store, msgtype, stamp_ns, value, i)
            writer.write(connections[topic], int(record_ns), serialize(msg, msgtype))
    return dest


def _dict_message(msgtype, stamp, value):
    header = {"stamp": stamp, "frame_id": "hman"}
    if msgtype.endswith("PoseStamped"):
        return {
            "header": header,
            "pose": {
                "position": {"x": float(value), "y": 0.0, "z": 0.0},
                "orientation": {"w": 1.0},
            },
        }
    if msgtype.endswith("WrenchStamped"):
        return {
            "header": header,
            "wrench": {"force": {"x": float(value), "y": 0.0, "z": 0.0}, "torque": {}},
        }
    if msgtype.endswith("PointStamped"):
        return {"header": header, "point": {"x": float(value), "y": 0.0, "z": 0.0}}
    return {
        "header": header,
        "name": ["axis_x", "axis_y"],
        "position": [float(value[0]), 0.0],
        "velocity": [],
        "effort": [float(value[1]), 0.0],
    }


def _write_mcap(messages, dest, kind):
    """ROS 2 CDR (mcap_ros2's writer), or JSON with ROS 1 stamps (``secs``/``nsecs``)."""
    with open(dest, "wb") as fh:
        if kind == "mcap":
            writer = Ros2Writer(fh)
            schemas = {}
            for _, msgtype, *_ in messages:
                if msgtype not in schemas:
                    schemas[msgtype] = writer.register_msgdef(msgtype, MSGDEFS[msgtype])
            for topic, msgtype, record_ns, stamp_ns, value in messages:
                stamp = {"sec": int(stamp_ns // 10**9), "nanosec": int(stamp_ns % 10**9)}
                writer.write_message(
                    topic,
                    schemas[msgtype],
                    _dict_message(msgtype, stamp, value),
                    log_time=int(record_ns),
                    publish_time=int(record_ns),
                )
            writer.finish()
            return dest
        writer = JsonWriter(fh)
        writer.start()
        channels = {}
        for topic, msgtype, record_ns, stamp_ns, value in messages:
            if topic not in channels:
                channels[topic] = writer.register_channel(topic, "json", 0)
            stamp = {"secs": int(stamp_ns // 10**9), "nsecs": int(stamp_ns % 10**9)}
            writer.add_message(
                channels[topic],
                log_time=int(record_ns),
                publish_time=int(record_ns),
                data=json.dumps(_dict_message(msgtype, stamp, value)).encode(),
            )
        writer.finish()
    return dest


KINDS = {
    "db3": ("rosbag", ""),
    "ros1": ("rosbag", ".bag"),
    "mcap": ("mcap", ".mcap"),
    "json": ("mcap", ".mcap"),
}


def _ingest(files, mapping, fmt, dest):
    ingest_files(
        mapping,
        dest,
        IngestConfig(fmt),
        JobContext("test"),
        files=files,
        defaults=TrialDefaults(axis="x", delay_s=BASE_S, k0_nominal=60.0),
    )
    return pl.read_parquet(dest)


@pytest.fixture(scope="module")
def csv_trial(tmp_path_factory, exchange):  # noqa: F811 - the imported fixture
    folder = tmp_path_factory.mktemp("stamps")
    files = _write_logs(folder, exchange)
    table = _ingest(files, _mapping(folder, X2_HAT, STAMP2, STAMP1), "csv", folder / "csv.parquet")
    return folder, files, table


@pytest.mark.parametrize("kind", KINDS)
def test_ros_time_stamps_ingest_like_numeric_ones(csv_trial, kind, tmp_path):
    folder, csv_files, reference = csv_trial
    fmt, ext = KINDS[kind]
    expert, novice = _messages(csv_files)
    write = _write_rosbag if fmt == "rosbag" else _write_mcap
    files = [
        write(msgs, tmp_path / f"{role}{ext}", kind)
        for role, msgs in (("expert", expert), ("novice", novice))
    ]
    mapping = tmp_path / "map.toml"
    mapping.write_text(MAPPING)
    table = _ingest(files, mapping, fmt, tmp_path / "out.parquet")
    assert table.height == reference.height
    assert set(table["observer"]) == {"echo"}
    for column in COLUMNS:
        diff = np.abs(table[column].to_numpy() - reference[column].to_numpy())
        assert diff.max() < 1e-9, (column, diff.max())
    assert reference["delay_x2_hat_s"].std() > 0.01  # the stamps matter: jittered delays


def test_a_stamp_that_is_neither_a_number_nor_a_time(csv_trial, tmp_path):
    _, csv_files, _ = csv_trial
    expert, _ = _messages(csv_files)
    bag = tmp_path / "expert"
    _write_rosbag(expert, bag, "db3")
    doc = {
        "role": "expert",
        "format": "rosbag",
        "x1": {"topic": "/expert/pose", "field": "pose.position.x"},
        "f1": {"topic": "/expert/wrench", "field": "wrench.force.x"},
        "x2_hat": {"topic": "/expert/remote", "field": "point.x"},
        "x2_hat_sent": {"topic": "/expert/remote", "field": "header.frame_id"},
    }
    source = parse_mapping({"source": [doc]}, "m.toml").sources[0]
    with pytest.raises(InputError) as info:
        reader_for("rosbag")(bag, source)
    line = info.value.one_line()
    assert str(bag) in line and "x2_hat_sent.field" in line
    assert "neither a number nor a time (sec, nanosec)" in line and "'hman'" in line
    # a number in the stamp's unit still works: point.x read as milliseconds
    doc["x2_hat_sent"] = {
        "topic": "/expert/remote",
        "field": "point.x",
        "unit": "ms",
        "offset_s": 2.0,
    }
    source = parse_mapping({"source": [doc]}, "m.toml").sources[0]
    log = reader_for("rosbag")(bag, source)
    assert np.allclose(log["x2_hat_sent"].v, log["x2_hat"].v * 1e-3 + 2.0, rtol=0, atol=1e-15)
