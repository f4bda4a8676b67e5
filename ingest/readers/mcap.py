"""MCAP recordings (ROS 2 bags, JSON loggers), read with the ``mcap`` library.

Messages are decoded by a small chain of decoder factories (the ``mcap``
package's :class:`~mcap.decoder.DecoderFactory` interface):

- :class:`JsonDecoderFactory`: ``message_encoding = "json"``;
- :class:`Ros2DecoderFactory`: ``cdr`` messages with a ``ros2msg`` schema embedded
  in the file, decoded by ``mcap-ros2-support`` (``geometry_msgs/msg/PoseStamped``,
  ``PointStamped``, ``WrenchStamped``, ``sensor_msgs/msg/JointState`` ... any type
  whose definition the recorder stored).

A channel is ``topic`` + dotted ``field`` path (``pose.position.x``,
``data[0]``); ``joint`` picks the element of ``field`` whose entry in the
message's ``name`` list is that joint (``sensor_msgs/msg/JointState``).
Timestamps are the record's ``log_time`` (default), its ``publish_time``, or a
message field such as ``header.stamp`` (a ``builtin_interfaces/msg/Time``, as
are the packet timestamps ``x2_hat_sent``/``x1_tilde_sent`` may be): the fields
are read by :mod:`dsest.ingest.readers.messages`, shared with the rosbag reader.

Speed: messages are read in file order, not log-time order, and sorted per
channel afterwards. For indexed (chunked) files the chunks are located, read
and decompressed (CRC-checked) by the ``mcap`` reader, and the message records
inside each chunk are split by :func:`split_chunk`, a tight loop over
the record headers that yields the same records as ``mcap``'s own
``iter_messages``, faster (``bench/bench_ingest.py``). JSON messages of a channel are parsed
in one ``json.loads`` call. Files without a chunk index are read with
``mcap``'s ``iter_messages(log_time_order=False)``.
"""

from __future__ import annotations

import contextlib
import io
import json
import struct
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Chunk, Schema
from mcap.stream_reader import get_chunk_data_stream

from dsest.errors import InputError, excerpt
from dsest.ingest.guards import name_list
from dsest.ingest.mapping import ChannelSpec, SourceSpec
from dsest.ingest.readers.base import Series
from dsest.ingest.readers.messages import TopicPart, decode_each, topic_series

__all__ = [
    "Decoder",
    "JsonDecoder",
    "JsonDecoderFactory",
    "Ros2DecoderFactory",
    "decoder_factories",
    "read",
    "split_chunk",
]

#: Errors of a damaged or truncated file, from the mcap library or its decompressors.
_CONTAINER_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    struct.error,
    EOFError,
    ValueError,
    OSError,
    KeyError,
    IndexError,
    RuntimeError,
)
try:  # pragma: no cover - both are dependencies of mcap; guard anyway
    import zstandard

    _CONTAINER_ERRORS += (zstandard.ZstdError,)
except ImportError:  # pragma: no cover
    pass


class Decoder:
    """Decodes one channel's messages: ``decoder(data)`` for one, ``decoder.many(datas)``."""

    def __init__(self, one: Callable[[bytes], Any]) -> None:
        self.one = one

    def __call__(self, data: bytes) -> Any:
        return self.one(data)

    def many(self, datas: Sequence[bytes]) -> list[Any]:
        return [self.one(d) for d in datas]


class JsonDecoder(Decoder):
    """JSON messages; :meth:`many` parses all of a channel's messages in one call."""

    def __init__(self) -> None:
        super().__init__(json.loads)

    def many(self, datas: Sequence[bytes]) -> list[Any]:
        try:
            decoded: list[Any] = json.loads(b"[" + b",".join(datas) + b"]")
            return decoded
        except (ValueError, UnicodeDecodeError):
            return super().many(datas)  # message by message, to find the bad one


class JsonDecoderFactory(DecoderFactory):
    """Decoder factory for ``message_encoding = "json"`` (any schema or none)."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Decoder | None:
        return JsonDecoder() if message_encoding == "json" else None


class Ros2DecoderFactory(DecoderFactory):
    """Decoder factory for ROS 2 CDR messages, from the ``ros2msg`` schema in the file."""

    def __init__(self) -> None:
        # start-up time: the ROS 2 message parser only when a reader is made
        from mcap_ros2.decoder import DecoderFactory as Ros2Factory

        self._factory = Ros2Factory()

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Decoder | None:
        one = self._factory.decoder_for(message_encoding, schema)
        return None if one is None else Decoder(one)


def decoder_factories() -> tuple[DecoderFactory, ...]:
    """The decoder factories tried in turn for each channel."""
    return (JsonDecoderFactory(), Ros2DecoderFactory())


@dataclass
class _Raw:
    """The undecoded messages of one MCAP channel, in file order."""

    channel: Channel
    schema: Schema | None
    log_time: list[int] = field(default_factory=list)
    publish_time: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)


_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_MESSAGE = int(Opcode.MESSAGE)


def split_chunk(buf: bytes, raws: dict[int, _Raw]) -> int:
    """Append the message records of a decompressed chunk to ``raws`` (by channel id).

    Records of channels not in ``raws`` and non-message records are skipped.
    Returns the number of message records seen. Raises :class:`ValueError` for a
    record that runs past the end of the chunk.
    """
    pos, end, seen = 0, len(buf), 0
    head, message = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    while pos < end:
        if end - pos < 9:
            raise ValueError(f"truncated record header at chunk offset {pos}")
        opcode, length = head(buf, pos)
        stop = pos + 9 + length
        if stop > end:
            raise ValueError(f"record at chunk offset {pos} runs past the end of the chunk")
        if opcode == _MESSAGE:
            if length < 22:
                raise ValueError(f"message record at chunk offset {pos} is too short")
            seen += 1
            _, _, cid, _seq, log_time, publish_time = message(buf, pos)
            raw = raws.get(cid)
            if raw is not None:
                raw.log_time.append(log_time)
                raw.publish_time.append(publish_time)
                raw.data.append(buf[pos + 31 : stop])
        pos = stop
    return seen


def _collect_indexed(fh: IO[bytes], reader: SeekingReader, topics: set[str]) -> dict[int, _Raw]:
    summary = reader.get_summary()
    assert summary is not None
    raws: dict[int, _Raw] = {}
    for cid, channel in summary.channels.items():
        if channel.topic in topics:
            schema = summary.schemas.get(channel.schema_id) if channel.schema_id else None
            raws[cid] = _Raw(channel, schema)
    wanted = set(raws)
    for index in summary.chunk_indexes:
        if index.message_index_offsets and not wanted & set(index.message_index_offsets):
            continue
        fh.seek(index.chunk_start_offset)
        opcode, _length = _RECORD_HEAD.unpack(fh.read(9))
        if opcode != Opcode.CHUNK:
            raise ValueError(f"expected a chunk record at offset {index.chunk_start_offset}")
        chunk = Chunk.read(ReadDataStream(fh))
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        split_chunk(stream.read(size), raws)
    return raws


def _collect_streaming(fh: IO[bytes], topics: set[str]) -> dict[int, _Raw]:
    raws: dict[int, _Raw] = {}
    fh.seek(0)
    reader = NonSeekingReader(fh, validate_crcs=True)
    for schema, channel, message in reader.iter_messages(topics=list(topics), log_time_order=False):
        raw = raws.get(channel.id)
        if raw is None:
            raw = raws[channel.id] = _Raw(channel, schema)
        raw.log_time.append(message.log_time)
        raw.publish_time.append(message.publish_time)
        raw.data.append(message.data)
    return raws


def _all_topics(fh: IO[bytes], reader: SeekingReader) -> list[str]:
    summary = reader.get_summary()
    if summary is not None:
        return sorted({c.topic for c in summary.channels.values()})
    fh.seek(0)
    return sorted({c.topic for _, c, _ in NonSeekingReader(fh).iter_messages(log_time_order=False)})


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Swallow what a decoder prints (mcap-ros2-support's message-definition parser prints
    a line to stderr before it raises): dsest reports the error itself, in one line."""
    sink = io.StringIO()
    with contextlib.redirect_stderr(sink), contextlib.redirect_stdout(sink):
        yield


def _schema_text(raw: _Raw) -> str:
    """The channel's schema for messages: ``no schema`` or its name and encoding."""
    if raw.schema is None:
        return "no schema"
    return f"schema {excerpt(raw.schema.name)} ({excerpt(raw.schema.encoding)})"


def _decoder_for(raw: _Raw, factories: Sequence[DecoderFactory], file: str) -> Any:
    """The first factory's decoder for ``raw``'s channel (None: no factory decodes it).

    A schema that a factory cannot parse (bytes that are not UTF-8, text that is not
    a message definition) is an :class:`InputError` naming the topic and the schema.
    """
    for factory in factories:
        try:
            with _quiet():
                decoder = factory.decoder_for(raw.channel.message_encoding, raw.schema)
        except Exception as exc:  # any parser failure is a bad schema
            raise InputError(
                f"topic {excerpt(raw.channel.topic)}: {_schema_text(raw)} is not a valid "
                f"message definition for {excerpt(raw.channel.message_encoding)} "
                f"messages ({type(exc).__name__}: {excerpt(str(exc))})",
                file=file,
            ) from exc
        if decoder is not None:
            return decoder
    return None


def _decode(raw: _Raw, factories: Sequence[DecoderFactory], file: str) -> list[Any]:
    decoder = _decoder_for(raw, factories, file)
    topic = raw.channel.topic
    if decoder is None:
        raise InputError(
            f"topic {topic!r}: no decoder for message encoding "
            f"{excerpt(raw.channel.message_encoding)} with {_schema_text(raw)}; dsest reads json "
            "and ROS 2 cdr (ros2msg schema) messages",
            file=file,
        )
    many = getattr(decoder, "many", None)
    try:
        with _quiet():
            return many(raw.data) if many is not None else [decoder(d) for d in raw.data]
    except Exception:  # locate the first message that does not decode
        pass

    def decode_quietly(data: bytes) -> Any:
        with _quiet():
            return decoder(data)

    return decode_each(
        decode_quietly,
        raw.data,
        topic=topic,
        order="file order",
        what=raw.channel.message_encoding,
        file=file,
    )


def read(
    path: Path, source: SourceSpec, *, factories: Sequence[DecoderFactory] | None = None
) -> dict[str, Series]:
    """Read the channels of ``source`` from the MCAP file ``path`` (see module docstring)."""
    path = Path(path)
    file = str(path)
    if not path.is_file():
        raise InputError("no such file", file=path)
    factories = decoder_factories() if factories is None else factories
    by_topic: dict[str, list[ChannelSpec]] = {}
    for spec in source.channels.values():
        assert spec.topic is not None
        by_topic.setdefault(spec.topic, []).append(spec)
    with open(path, "rb") as fh:
        try:
            reader = SeekingReader(fh, validate_crcs=True)
            summary = reader.get_summary()
            if summary is not None and summary.chunk_indexes:
                raws = _collect_indexed(fh, reader, set(by_topic))
            else:
                raws = _collect_streaming(fh, set(by_topic))
        except _CONTAINER_ERRORS as exc:
            raise InputError(
                f"not a readable MCAP file ({type(exc).__name__}: "
                f"{excerpt(str(exc))}); a recording that was cut short can be "
                "repaired with 'mcap recover'",
                file=path,
            ) from exc
        present = {r.channel.topic for r in raws.values()}
        for topic, specs in by_topic.items():
            if topic not in present:
                try:
                    topics = name_list(_all_topics(fh, reader)) or "none"
                except _CONTAINER_ERRORS:  # pragma: no cover - the file read above
                    topics = "?"
                raise InputError(
                    f"mapping key {specs[0].key}.topic: no messages on topic "
                    f"{topic!r} in the file (topics: {topics})",
                    file=path,
                )
    out: dict[str, Series] = {}
    assert source.time is not None
    record = source.time.record
    for topic, specs in by_topic.items():
        parts = [
            TopicPart(
                _decode(raw, factories, file),
                raw.log_time if record == "log_time" else raw.publish_time,
            )
            for raw in raws.values()
            if raw.channel.topic == topic
        ]
        out.update(topic_series(source, topic, specs, parts, file))
    return out
