"""ROS bags for the tests, written with rosbags' own writers from emitted MCAP logs.

:func:`bag_logs` turns the MCAP logs that ``dsest.ingest.emit.emit_logs`` writes
(PoseStamped, WrenchStamped, PointStamped on the expert's topics, JointState on
the novice's) into rosbag2 folders (SQLite ``.db3`` or MCAP storage) or ROS 1
``.bag`` files holding the same messages: read with ``mcap_ros2``'s decoder,
rebuilt as rosbags messages, serialised with ``serialize_cdr`` / ``serialize_ros1``.
The recorder's receive time (the bag time) is the header stamp plus a random
latency of up to 25 ms, longer than the 10 ms between messages, so the stamps
are out of order in the bag; messages are also written in shuffled order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

#: Bag kinds: rosbag2 with SQLite storage (a folder), with MCAP storage, ROS 1.
KINDS = ("db3", "mcap2", "ros1")
LATENCY_NS = 25_000_000


def _store(kind: str):
    return get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)


def _message(store, schema: str, msg, seq: int):
    """The rosbags message of type ``schema`` with the fields of decoded ``msg``."""
    T = store.types
    stamp = T["builtin_interfaces/msg/Time"](
        sec=msg.header.stamp.sec, nanosec=msg.header.stamp.nanosec
    )
    header_type = T["std_msgs/msg/Header"]
    extra = {"seq": seq} if "seq" in header_type.__dataclass_fields__ else {}
    header = header_type(**extra, stamp=stamp, frame_id=msg.header.frame_id)

    def vec(name, v):
        return T[f"geometry_msgs/msg/{name}"](x=v.x, y=v.y, z=v.z)

    if schema == "geometry_msgs/msg/PoseStamped":
        q = msg.pose.orientation
        pose = T["geometry_msgs/msg/Pose"](
            position=vec("Point", msg.pose.position),
            orientation=T["geometry_msgs/msg/Quaternion"](x=q.x, y=q.y, z=q.z, w=q.w),
        )
        return T[schema](header=header, pose=pose)
    if schema == "geometry_msgs/msg/WrenchStamped":
        wrench = T["geometry_msgs/msg/Wrench"](
            force=vec("Vector3", msg.wrench.force), torque=vec("Vector3", msg.wrench.torque)
        )
        return T[schema](header=header, wrench=wrench)
    if schema == "geometry_msgs/msg/PointStamped":
        return T[schema](header=header, point=vec("Point", msg.point))
    assert schema == "sensor_msgs/msg/JointState", schema
    return T[schema](
        header=header,
        name=list(msg.name),
        position=np.asarray(msg.position, dtype=np.float64),
        velocity=np.asarray(msg.velocity, dtype=np.float64),
        effort=np.asarray(msg.effort, dtype=np.float64),
    )


def _records(source: Path) -> list[tuple[str, str, int, object]]:
    """(topic, type, stamp ns, decoded message) of every message of the MCAP ``source``."""
    out = []
    with open(source, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, _, msg in reader.iter_decoded_messages():
            stamp = msg.header.stamp
            out.append((channel.topic, schema.name, stamp.sec * 10**9 + stamp.nanosec, msg))
    return out


def write_bag(records: list, dest: Path, kind: str, rng: np.random.Generator) -> Path:
    """Write ``records`` (see :func:`_records`) as a bag of ``kind`` at ``dest``: bag time =
    stamp + a random latency, messages in shuffled order."""
    store = _store(kind)
    if kind == "ros1":
        writer = Writer1(dest)
        serialize = store.serialize_ros1
    else:
        plugin = StoragePlugin.SQLITE3 if kind == "db3" else StoragePlugin.MCAP
        writer = Writer2(dest, version=8, storage_plugin=plugin)
        serialize = store.serialize_cdr
    latency = rng.integers(0, LATENCY_NS, size=len(records))
    with writer:
        connections = {}
        for topic, schema, _, _ in records:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, schema, typestore=store)
        for j in rng.permutation(len(records)):
            topic, schema, stamp_ns, msg = records[j]
            data = serialize(_message(store, schema, msg, int(j)), schema)
            writer.write(connections[topic], stamp_ns + int(latency[j]), data)
    return dest


def mcap_to_bag(source: Path, dest: Path, kind: str, rng: np.random.Generator) -> Path:
    """Write the messages of the ROS 2 MCAP ``source`` as a bag of ``kind`` at ``dest``."""
    return write_bag(_records(source), dest, kind, rng)


def bag_name(mcap_name: str, kind: str) -> str:
    """The bag written for an emitted log: a folder for rosbag2, ``.bag`` for ROS 1."""
    stem = mcap_name.removesuffix(".mcap")
    return f"{stem}.bag" if kind == "ros1" else stem


def bag_logs(
    logs: Path, dest: Path, kinds: tuple[str, ...] = KINDS, seed: int = 0
) -> dict[str, Path]:
    """Every MCAP log of the emitted folder ``logs`` as a bag of each of ``kinds`` in
    ``dest/<kind>``, with the manifest (bags instead of the MCAP files) and the mapping
    (format ``rosbag``, the MCAP mapping's keys unchanged); returns each kind's manifest."""
    rng = np.random.default_rng(seed)
    manifest = pl.read_csv(logs / "manifest.csv")
    mapping = (logs / "mapping.toml").read_text()
    assert mapping.count('format = "mcap"') == 2
    out = {}
    for kind in kinds:
        (dest / kind).mkdir(parents=True)
        (dest / kind / "mapping.toml").write_text(
            mapping.replace('format = "mcap"', 'format = "rosbag"')
        )
        renamed = manifest.with_columns(
            pl.col(c).map_elements(lambda n, k=kind: bag_name(n, k), return_dtype=pl.String)
            for c in ("expert", "novice")
        )
        renamed.write_csv(dest / kind / "manifest.csv")
        out[kind] = dest / kind / "manifest.csv"
    for name in manifest["expert"].to_list() + manifest["novice"].to_list():
        records = _records(logs / name)
        for kind in kinds:
            write_bag(records, dest / kind / bag_name(name, kind), kind, rng)
    return out
