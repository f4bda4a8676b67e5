"""ROS bags: rosbag2 folders (``metadata.yaml`` + ``.db3`` or ``.mcap`` storage) and ROS 1
``.bag`` files, read with the ``rosbags`` library (optional extra ``dsest[rosbag]``).

``rosbags`` reads and decodes bags without a ROS installation, from the message
definitions the recorder stored in the bag (ROS 1 bags, rosbag2 from Iron on).
Bags without them (rosbag2 ``.db3`` from Humble and older) are decoded with the
standard ROS 2 Humble types (``geometry_msgs``, ``sensor_msgs``, ``std_msgs`` ...).

What ``path`` may be:

- a rosbag2 folder (with ``metadata.yaml``; every storage file it lists is read),
  or its ``metadata.yaml``;
- one rosbag2 storage file, ``.db3`` (SQLite) or ``.mcap``;
- a ROS 1 bag, ``.bag``.

The mapping keys are those of MCAP (:mod:`dsest.ingest.readers.messages`):
``topic``, ``field`` and ``joint`` per channel; the time base is the bag's
receive time of each message (``record = "log_time"``, the default) or a message
field such as ``header.stamp`` (``builtin_interfaces/msg/Time``; ROS 1 ``time``
decodes to the same type). Messages are read in the bag's time order; samples
are sorted by the chosen time base per topic, so header stamps that arrive out
of order are put in order.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dsest.errors import ConfigError, InputError, excerpt
from dsest.ingest.guards import name_list
from dsest.ingest.mapping import ChannelSpec, SourceSpec
from dsest.ingest.readers.base import Series
from dsest.ingest.readers.messages import TopicPart, decode_each, topic_series

__all__ = [
    "INSTALL_HINT",
    "ROS1_MAGIC",
    "STORAGE_SUFFIXES",
    "read",
]

#: The one line shown when the optional dependency is missing.
INSTALL_HINT = "reading ROS bags needs the rosbags library: pip install 'dsest[rosbag]'"
#: The first bytes of a ROS 1 bag (format 2.0, the only one rosbag has written since 2010).
ROS1_MAGIC = b"#ROSBAG V2.0\n"
#: Suffixes of rosbag2 storage files.
STORAGE_SUFFIXES: tuple[str, ...] = (".db3", ".mcap")


def _rosbags() -> Any:
    """The ``rosbags`` modules used here, or a :class:`ConfigError` saying how to install them."""
    try:
        from rosbags import highlevel, typesys  # an optional extra: dsest[rosbag]
    except ImportError as exc:
        raise ConfigError(INSTALL_HINT) from exc
    return highlevel, typesys


def _bag(path: Path) -> tuple[Path, bool, Path]:
    """What to open for ``path``: (bag path, is ROS 2, file to name in errors)."""
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InputError(
                "is a folder without metadata.yaml, so not a rosbag2 folder", file=path
            )
        storages = sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES)
        return path, True, storages[0] if len(storages) == 1 else path
    if not path.is_file():
        raise InputError("no such file or folder", file=path)
    if path.name == "metadata.yaml":
        return _bag(path.parent)
    with open(path, "rb") as fh:
        head = fh.read(len(ROS1_MAGIC))
    if path.suffix == ".bag":
        if head != ROS1_MAGIC:
            raise InputError(
                f"not a ROS 1 bag: it does not start with {ROS1_MAGIC!r} "
                f"(starts with {excerpt(head)})",
                file=path,
            )
        return path, False, path
    if path.suffix in STORAGE_SUFFIXES:
        return path, True, path
    if head == ROS1_MAGIC:
        raise InputError("is a ROS 1 bag without the .bag extension; rename it to *.bag", file=path)
    raise InputError(
        "not a ROS bag: give a rosbag2 folder (with metadata.yaml), a .db3 or "
        ".mcap storage file, or a ROS 1 .bag file",
        file=path,
    )


def _container_errors(highlevel: Any) -> tuple[type[BaseException], ...]:
    """Errors of a damaged or truncated bag, from rosbags, SQLite or the decompressors."""
    # an optional extra (dsest[rosbag]), present once _rosbags() has returned
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    return (
        highlevel.AnyReaderError,
        Reader1Error,
        Reader2Error,
        sqlite3.Error,
        struct.error,
        EOFError,
        OSError,
        KeyError,
        IndexError,
        ValueError,
        RuntimeError,
    )


def _decode(reader: Any, connection: Any, data: Sequence[bytes], file: Path) -> list[Any]:
    """The messages of one connection, decoded; a message that does not decode is an
    :class:`InputError` naming its topic and number."""
    msgtype = connection.msgtype
    if msgtype not in reader.typestore.fielddefs:
        raise InputError(
            f"topic {connection.topic!r}: message type {excerpt(msgtype)} is not "
            "defined in the bag and is not a standard ROS 2 Humble type; record "
            "with a rosbag2 that stores message definitions (Iron or later)",
            file=file,
        )
    deserialize = reader.deserialize
    return decode_each(
        lambda raw: deserialize(raw, msgtype),
        data,
        topic=connection.topic,
        order="bag order",
        what=excerpt(msgtype),
        file=file,
    )


def read(path: Path, source: SourceSpec) -> dict[str, Series]:
    """Read the channels of ``source`` from the ROS bag ``path`` (see module docstring).

    Raises :class:`ConfigError` when ``rosbags`` is not installed, :class:`InputError`
    (naming the file) for a bag that is missing, damaged or lacks a mapped topic or field.
    """
    highlevel, typesys = _rosbags()
    path = Path(path)
    bag, ros2, named = _bag(path)
    store = typesys.Stores.ROS2_HUMBLE if ros2 else typesys.Stores.ROS1_NOETIC
    by_topic: dict[str, list[ChannelSpec]] = {}
    for spec in source.channels.values():
        assert spec.topic is not None
        by_topic.setdefault(spec.topic, []).append(spec)
    kind = "rosbag2 bag" if ros2 else "ROS 1 bag"
    errors = _container_errors(highlevel)
    # bag times and raw messages per connection id (connections are not hashable)
    raw: dict[int, tuple[list[int], list[bytes]]] = {}
    try:
        with highlevel.AnyReader([bag], default_typestore=typesys.get_typestore(store)) as reader:
            present = {c.topic for c in reader.connections}
            for topic, specs in by_topic.items():
                if topic not in present:
                    raise InputError(
                        f"mapping key {specs[0].key}.topic: no messages on topic "
                        f"{topic!r} in the bag (topics: "
                        f"{name_list(sorted(present)) or 'none'})",
                        file=path,
                    )
            wanted = [c for c in reader.connections if c.topic in by_topic]
            raw = {c.id: ([], []) for c in wanted}
            for connection, timestamp, data in reader.messages(connections=wanted):
                times, datas = raw[connection.id]
                times.append(timestamp)
                datas.append(bytes(data))
            parts: dict[str, list[TopicPart]] = {t: [] for t in by_topic}
            for connection in wanted:
                times, datas = raw[connection.id]
                parts[connection.topic].append(
                    TopicPart(_decode(reader, connection, datas, path), times)
                )
    except InputError:
        raise
    except errors as exc:
        raise InputError(
            f"not a readable {kind} ({type(exc).__name__}: {excerpt(str(exc), 120)})", file=named
        ) from exc
    out: dict[str, Series] = {}
    for topic, specs in by_topic.items():
        out.update(topic_series(source, topic, specs, parts[topic], str(path), "bag order"))
    return out
