"""Mapping files (docs/hardware-logs.md): where each canonical channel lives in a hardware log.

A mapping is a TOML file with one ``[[source]]`` table per log file of a trial.
Each source has a ``role`` (``expert`` or ``novice``), a ``format`` (``csv``,
``mcap``, ``mat`` or ``rosbag``; default: the ``dsest ingest`` subcommand's), a ``time``
base and one inline table per channel it holds::

    [[source]]
    name = "expert"                                   # default: the role
    role = "expert"
    format = "csv"
    time = { column = "time_ms", unit = "ms" }        # unit s | ms | us | ns
    x1 = { column = "pos_{axis}_mm", scale = 0.001 }  # value * scale + offset -> SI
    f1 = { column = "force_{axis}" }
    x2_hat = { column = "remote_{axis}_mm", scale = 0.001 }   # optional

    [[source]]
    role = "novice"
    format = "mcap"
    time = { field = "header.stamp" }                 # default: the MCAP log time
    x2 = { topic = "/novice/joint_states", field = "position", joint = "axis_{axis}" }
    f2 = { topic = "/novice/joint_states", field = "effort", joint = "axis_{axis}" }

Expert sources may hold ``x1``, ``f1``, ``x2_hat`` (what the expert received)
and ``x1_tilde`` (a logged round-trip echo); novice sources ``x2`` and ``f2``.
Expert sources may also hold packet timestamps (:data:`STAMPS`), one per row:
``x2_hat_sent``, the novice's send time of the ``x2_hat`` sample held at that
row (on the novice's clock), and ``x1_tilde_sent``, the expert's own time at
which the echoed x1 sample was taken (on the expert's clock); in MCAP and
ROS bags a stamp may be a ROS time field (``builtin_interfaces/msg/Time``, ROS 1
``time``), which is seconds whatever its ``unit``::

    x2_hat_sent = { column = "rx_stamp_ms", unit = "ms" }            # clock: the novice's
    x1_tilde_sent = { column = "echo_stamp_ms", unit = "ms" }        # clock: this source's
    x2_hat_sent = { topic = "/expert/remote_point", field = "header.stamp" }   # rosbag, mcap

A stamp table has the format's location keys, ``unit`` (default: the source's
time unit), ``offset_s`` (s, added after the unit), ``clock`` (the name of the
source whose clock offset applies; default: the novice source holding ``x2``
(else ``f2``) for ``x2_hat_sent``, this source for ``x1_tilde_sent``) and
``monotonic`` (default true: the stamps may not go backwards, as with a
receiver that keeps the newest packet).
``x1`` and ``f1`` are required, and so is ``x2_hat`` or ``x2`` (from which
alignment derives ``x2_hat``). A position or force channel whose log values are integers
(millimetres, counts) is read only with an explicit ``scale``
(:meth:`ChannelSpec.integer_problem`). ``{axis}`` in any name is replaced by the
trial's axis (``x`` or ``y``). Every key is checked: an unknown key, a wrong
type or a channel mapped twice is an :class:`InputError` naming the key and
the mapping file.
"""

from __future__ import annotations

import string
import tomllib
from collections.abc import Mapping as MappingABC
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from dsest.errors import InputError, excerpt
from dsest.ingest.guards import clip

FORMATS: tuple[str, ...] = ("csv", "mcap", "mat", "rosbag")
#: Formats of decoded messages: channels are ``topic`` + ``field`` (+ ``joint``).
MESSAGE_FORMATS: tuple[str, ...] = ("mcap", "rosbag")
#: Formats whose log may be a folder (a rosbag2 bag: metadata.yaml and storage files).
FOLDER_FORMATS: tuple[str, ...] = ("rosbag",)
ROLES: tuple[str, ...] = ("expert", "novice")
#: Canonical channels each role may hold.
ROLE_CHANNELS: dict[str, tuple[str, ...]] = {
    "expert": ("x1", "f1", "x2_hat", "x1_tilde", "x2_hat_sent", "x1_tilde_sent"),
    "novice": ("x2", "f2"),
}
#: Packet timestamps (s once read) -> the received channel whose samples they stamp.
STAMPS: dict[str, str] = {"x2_hat_sent": "x2_hat", "x1_tilde_sent": "x1_tilde"}
CHANNELS: tuple[str, ...] = ROLE_CHANNELS["expert"] + ROLE_CHANNELS["novice"]
#: Seconds per time unit.
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: Record times of a message, per format (ns): MCAP keeps both; a bag keeps one, the
#: time the recorder received the message, called ``log_time`` as in MCAP.
RECORD_TIMES: dict[str, tuple[str, ...]] = {"mcap": ("log_time", "publish_time"),
                                            "rosbag": ("log_time",)}

#: Keys of a channel's inline table, per format (besides ``scale`` and ``offset``).
CHANNEL_KEYS: dict[str, tuple[str, ...]] = {
    "csv": ("column",),
    "mcap": ("topic", "field", "joint"),
    "mat": ("variable", "index", "signal"),
    "rosbag": ("topic", "field", "joint"),
}
#: Keys of a source's ``time`` table, per format (besides ``unit`` and ``offset_s``).
TIME_KEYS: dict[str, tuple[str, ...]] = {
    "csv": ("column",),
    "mcap": ("field", "record"),
    "mat": ("variable", "index"),
    "rosbag": ("field", "record"),
}
#: Source keys specific to a format.
SOURCE_OPTIONS: dict[str, tuple[str, ...]] = {
    "csv": ("delimiter", "comment", "skip_rows"),
    "mcap": (),
    "mat": (),
    "rosbag": (),
}
_COMMON_SOURCE_KEYS = ("name", "role", "format", "time")
#: Source names that would clash with manifest columns.
RESERVED_NAMES = ("trial_id", "axis", "delay_s", "k0_nominal", "repeat", "start_s", "end_s")


@dataclass(frozen=True)
class TimeSpec:
    """A source's time base: where the timestamps are and how to turn them into seconds.

    ``seconds = raw * TIME_UNITS[unit] + offset_s``; ``offset_s`` moves the
    source's clock onto the expert clock (a manifest column can override it per
    trial). For MCAP and ROS bags, ``field`` names a message field (a
    ``builtin_interfaces/msg/Time`` or ROS 1 ``time``, in seconds whatever ``unit``
    says, or a number in ``unit``); without it the record's time in nanoseconds is
    used: MCAP's ``log_time`` (or ``publish_time``), a bag's receive time.
    """

    unit: str = "s"
    offset_s: float = 0.0
    column: str | None = None
    field: str | None = None
    record: str = "log_time"
    variable: str | None = None
    index: int | None = None
    key: str = "time"

    @property
    def seconds_per_unit(self) -> float:
        return TIME_UNITS[self.unit]

    def for_axis(self, axis: str) -> TimeSpec:
        """The spec with ``{axis}`` replaced in its names."""
        return replace(self, **_substituted(self, ("column", "field", "variable"), axis))


@dataclass(frozen=True)
class ChannelSpec:
    """Where one canonical channel lives in a source, and its conversion to SI units.

    ``si = raw * scale + offset``. ``key`` is the mapping key, used in messages
    (e.g. ``source 'novice': x2``).
    """

    name: str
    key: str
    scale: float = 1.0
    offset: float = 0.0
    column: str | None = None
    topic: str | None = None
    field: str | None = None
    joint: str | None = None
    variable: str | None = None
    index: int | None = None
    signal: int | str | None = None
    #: Packet timestamps only (:data:`STAMPS`): the time unit (``scale`` is its seconds),
    #: the source whose clock offset applies, and whether the stamps must not go back.
    unit: str | None = None
    clock: str | None = None
    monotonic: bool = True
    #: Whether the mapping gives ``scale`` (an integer log column is converted only then).
    scaled: bool = False

    @property
    def is_stamp(self) -> bool:
        return self.name in STAMPS

    @property
    def location(self) -> str:
        """Where the channel is in its log, for messages (``column 'pos_x_mm'``)."""
        if self.column is not None:
            return f"column {self.column!r}"
        if self.variable is not None:
            return f"variable {self.variable!r}"
        joint = f" of joint {self.joint!r}" if self.joint else ""
        return f"topic {self.topic!r} field {self.field!r}{joint}"

    def integer_problem(self) -> str | None:
        """Why the channel's log values cannot be read when they are integers, or None when
        they can: a position or force held as integers (millimetres, encoder or ADC counts,
        most likely) is converted to SI units only with an explicit ``scale`` (a packet
        timestamp is a time, converted by its unit)."""
        if self.is_stamp or self.scaled:
            return None
        position = self.name not in ("f1", "f2")
        unit = "metres" if position else "newtons"
        likely = "millimetres or encoder counts" if position else "ADC counts or millinewtons"
        per = ("0.001 for millimetres, the metres per count for an encoder" if position
               else "0.001 for millinewtons, the newtons per count for an ADC")
        return (f"mapping key {self.key}: {self.location} holds integers ({likely}, most "
                f"likely), not float {unit}; say how to convert them: add scale = ... to "
                f"{self.key} ({per}; scale = 1 if they are {unit})")

    def for_axis(self, axis: str) -> ChannelSpec:
        """The spec with ``{axis}`` replaced in its names."""
        return replace(self, **_substituted(
            self, ("column", "topic", "field", "joint", "variable", "signal"), axis))

    def to_si(self, values):
        """Raw values (array) to SI units: ``values * scale + offset``."""
        if self.scale != 1.0:
            values = values * self.scale
        if self.offset != 0.0:
            values = values + self.offset
        return values


@dataclass(frozen=True)
class SourceSpec:
    """One log file of a trial: its role, format, time base and channels."""

    index: int
    name: str
    role: str
    format: str
    time: TimeSpec | None
    channels: dict[str, ChannelSpec]
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return f"source {self.name!r}"

    def log_exists(self, path: Path) -> bool:
        """Whether ``path`` exists as this source's log: a file, or a folder for the
        formats whose logs are folders (:data:`FOLDER_FORMATS`)."""
        return path.is_file() or (self.format in FOLDER_FORMATS and path.is_dir())

    def for_axis(self, axis: str) -> SourceSpec:
        """The source with ``{axis}`` replaced in every name."""
        return replace(
            self,
            time=None if self.time is None else self.time.for_axis(axis),
            channels={k: c.for_axis(axis) for k, c in self.channels.items()},
        )


@dataclass(frozen=True)
class LogMapping:
    """A parsed, validated mapping file."""

    path: str
    sources: tuple[SourceSpec, ...]
    document: dict[str, Any]

    def source(self, name: str) -> SourceSpec:
        for s in self.sources:
            if s.name == name:
                return s
        raise KeyError(name)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sources)

    def channel_source(self, channel: str) -> SourceSpec | None:
        """The source that holds ``channel``, or None when it is not logged."""
        for s in self.sources:
            if channel in s.channels:
                return s
        return None

    def has(self, channel: str) -> bool:
        return self.channel_source(channel) is not None


def _substituted(spec: Any, names: tuple[str, ...], axis: str) -> dict[str, Any]:
    out = {}
    for name in names:
        value = getattr(spec, name)
        if isinstance(value, str) and "{" in value:
            out[name] = value.replace("{axis}", axis)
    return out


class _Checker:
    """Type checks that raise an InputError naming the mapping key and file."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, key: str, problem: str) -> InputError:
        return InputError(f"mapping key {clip(key, 120)}: {problem}", file=self.file)

    def table(self, value: Any, key: str) -> dict[str, Any]:
        if not isinstance(value, MappingABC):
            raise self.fail(key, f"must be a table, got {_kind(value)}")
        return dict(value)

    def string(self, value: Any, key: str, placeholders: bool = True) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"must be a non-empty string, got {_kind(value)}")
        self._placeholders(value, key, placeholders)
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"must be a number, got {_kind(value)}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise self.fail(key, "must be finite")
        return value

    def integer(self, value: Any, key: str, minimum: int = 0) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {_kind(value)}")
        if value < minimum:
            raise self.fail(key, f"must be >= {minimum}, got {value}")
        return value

    def choice(self, value: Any, key: str, choices: tuple[str, ...]) -> str:
        if value not in choices:
            raise self.fail(key, f"is {excerpt(str(value))}; expected one of {', '.join(choices)}")
        return value

    def known(self, table: dict[str, Any], key: str, allowed: tuple[str, ...]) -> None:
        for k in table:
            if k not in allowed:
                raise self.fail(f"{key}.{k}" if key else k,
                                f"unknown key; expected one of {', '.join(allowed)}")

    def _placeholders(self, value: str, key: str, allowed: bool) -> None:
        try:
            fields = [f for _, f, _, _ in string.Formatter().parse(value) if f is not None]
        except ValueError as exc:
            raise self.fail(key, f"bad braces in {excerpt(str(value))}: {exc}") from exc
        bad = [f for f in fields if f != "axis" or not allowed]
        if bad:
            what = "only {axis} is" if allowed else "no placeholder is"
            shown = excerpt(str(value))
            raise self.fail(key, f"unknown placeholder {{{clip(str(bad[0]))}}} in {shown}; "
                                 f"{what} allowed")


def _kind(value: Any) -> str:
    if isinstance(value, MappingABC):
        return "a table"
    if isinstance(value, list):
        return "an array"
    return f"{type(value).__name__} {excerpt(repr(value))}"


def load_mapping(path: str | Path, default_format: str | None = None) -> LogMapping:
    """Read and validate a mapping file; ``default_format`` applies to sources without one.

    Raises :class:`InputError` (naming the file and the key) for a file that is
    missing, not TOML, or does not follow the mapping schema.
    """
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise InputError("no such mapping file", file=name)
    try:
        with open(path, "rb") as fh:
            document = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", file=name) from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"not a UTF-8 text file: {exc}", file=name) from exc
    return parse_mapping(document, name, default_format)


def parse_mapping(document: dict[str, Any], file: str,
                  default_format: str | None = None) -> LogMapping:
    """Validate a mapping already parsed from TOML (see :func:`load_mapping`)."""
    check = _Checker(file)
    check.known(document, "", ("source",))
    sources_doc = document.get("source")
    if sources_doc is None:
        raise check.fail("source", "missing: add one [[source]] table per log file")
    if not isinstance(sources_doc, list) or not sources_doc:
        raise check.fail("source", "must be an array of tables ([[source]])")
    sources: list[SourceSpec] = []
    for i, entry in enumerate(sources_doc):
        sources.append(_parse_source(check, i, entry, default_format))
    names = [s.name for s in sources]
    for s in sources:
        if names.count(s.name) > 1:
            raise check.fail(f"source {s.name!r}.name",
                             "two sources share this name; give each [[source]] a unique "
                             "name (the manifest column of its file)")
    owner: dict[str, str] = {}
    for s in sources:
        for ch in s.channels:
            if ch in owner:
                raise check.fail(f"{s.key}.{ch}",
                                 f"channel {ch} is already mapped in source {owner[ch]!r}")
            owner[ch] = s.name
    for required in ("x1", "f1"):
        if required not in owner:
            raise check.fail(required, "missing: the expert's position x1 and force f1 are "
                                       "required")
    if "x2_hat" not in owner and "x2" not in owner:
        raise check.fail("x2_hat", "missing: map the received novice position x2_hat, or the "
                                   "novice's own x2 to derive it from")
    sources = [_resolve_clocks(check, s, sources, owner) for s in sources]
    return LogMapping(file, tuple(sources), document)


def _resolve_clocks(check: _Checker, source: SourceSpec, sources: list[SourceSpec],
                    owner: dict[str, str]) -> SourceSpec:
    """Fill in (and check) the ``clock`` of each packet timestamp of ``source``."""
    changed = {}
    for name, spec in source.channels.items():
        if not spec.is_stamp:
            continue
        if spec.clock is not None:
            if all(s.name != spec.clock for s in sources):
                raise check.fail(f"{spec.key}.clock", f"no source is named {spec.clock!r} "
                                 f"(sources: {', '.join(s.name for s in sources)})")
            continue
        if name == "x2_hat_sent":  # the novice's send time: the novice's clock
            clock = owner.get("x2", owner.get("f2"))
        else:  # the expert's own time, echoed back: this source's clock
            clock = source.name
        changed[name] = replace(spec, clock=clock)
    if not changed:
        return source
    return replace(source, channels={**source.channels, **changed})


def _parse_source(check: _Checker, i: int, entry: Any, default_format: str | None
                  ) -> SourceSpec:
    where = f"source #{i + 1}"
    entry = check.table(entry, where)
    role = entry.get("role")
    if role is None:
        raise check.fail(f"{where}.role", f"missing; expected one of {', '.join(ROLES)}")
    role = check.choice(role, f"{where}.role", ROLES)
    name = check.string(entry.get("name", role), f"{where}.name", placeholders=False)
    if name in RESERVED_NAMES or name.endswith("_offset_s"):
        raise check.fail(f"{where}.name", f"{name!r} is reserved (a manifest column)")
    key = f"source {name!r}"
    fmt = entry.get("format", default_format)
    if fmt is None:
        raise check.fail(f"{key}.format", f"missing; expected one of {', '.join(FORMATS)}")
    fmt = check.choice(fmt, f"{key}.format", FORMATS)
    allowed = _COMMON_SOURCE_KEYS + SOURCE_OPTIONS[fmt] + CHANNELS
    check.known(entry, key, allowed)
    for k in entry:
        if k in CHANNELS and k not in ROLE_CHANNELS[role]:
            other = "novice" if role == "expert" else "expert"
            raise check.fail(f"{key}.{k}", f"{k} is a {other} channel; it cannot be in "
                                           f"an {role} source")
    options: dict[str, Any] = {}
    if "delimiter" in entry:
        delim = entry["delimiter"]
        if not isinstance(delim, str) or len(delim) != 1:
            raise check.fail(f"{key}.delimiter", "must be one character")
        options["delimiter"] = delim
    if "comment" in entry:
        options["comment"] = check.string(entry["comment"], f"{key}.comment",
                                          placeholders=False)
    if "skip_rows" in entry:
        options["skip_rows"] = check.integer(entry["skip_rows"], f"{key}.skip_rows")
    time = _parse_time(check, key, fmt, entry.get("time"))
    channels: dict[str, ChannelSpec] = {}
    for ch in ROLE_CHANNELS[role]:
        if ch in entry:
            if ch in STAMPS:
                unit = time.unit if time is not None else "s"
                channels[ch] = _parse_stamp(check, key, fmt, ch, entry[ch], unit)
            else:
                channels[ch] = _parse_channel(check, key, fmt, ch, entry[ch])
    if not channels:
        raise check.fail(key, f"maps no channel; an {role} source holds some of "
                              f"{', '.join(ROLE_CHANNELS[role])}")
    if fmt == "csv" and time is None:
        raise check.fail(f"{key}.time", "missing; a CSV source needs time = { column = ... }")
    return SourceSpec(i, name, role, fmt, time, channels, options)


def _parse_time(check: _Checker, key: str, fmt: str, value: Any) -> TimeSpec | None:
    if value is None:
        return TimeSpec(key=f"{key}.time") if fmt in MESSAGE_FORMATS else None
    tkey = f"{key}.time"
    value = check.table(value, tkey)
    check.known(value, tkey, TIME_KEYS[fmt] + ("unit", "offset_s"))
    spec: dict[str, Any] = {"key": tkey}
    if "unit" in value:
        spec["unit"] = check.choice(value["unit"], f"{tkey}.unit", tuple(TIME_UNITS))
    if "offset_s" in value:
        spec["offset_s"] = check.number(value["offset_s"], f"{tkey}.offset_s")
    if fmt == "csv":
        if "column" not in value:
            raise check.fail(f"{tkey}.column", "missing: the CSV column holding the time")
        spec["column"] = check.string(value["column"], f"{tkey}.column")
    elif fmt in MESSAGE_FORMATS:
        if "field" in value and "record" in value:
            raise check.fail(tkey, "give either field (a message field) or record "
                                   "(log_time/publish_time), not both")
        if "field" in value:
            spec["field"] = check.string(value["field"], f"{tkey}.field")
        if "record" in value:
            spec["record"] = check.choice(value["record"], f"{tkey}.record",
                                          RECORD_TIMES[fmt])
            if "unit" in value and value["unit"] != "ns":
                raise check.fail(f"{tkey}.unit", "record times are nanoseconds; leave "
                                                 "unit out")
    else:
        # Without a variable, every channel must carry its own time (timeseries, scope).
        if "variable" in value:
            spec["variable"] = check.string(value["variable"], f"{tkey}.variable")
        if "index" in value:
            spec["index"] = check.integer(value["index"], f"{tkey}.index")
    return TimeSpec(**spec)


#: Keys of a packet timestamp's table (besides the format's location keys).
STAMP_KEYS: tuple[str, ...] = ("unit", "offset_s", "clock", "monotonic")


def _parse_stamp(check: _Checker, key: str, fmt: str, name: str, value: Any,
                 default_unit: str) -> ChannelSpec:
    """A packet timestamp: located like a channel, converted like a time (``raw * unit +
    offset_s`` seconds, then the ``clock`` source's clock offset, added by the job)."""
    ckey = f"{key}.{name}"
    table = check.table(value, ckey)
    check.known(table, ckey, CHANNEL_KEYS[fmt] + STAMP_KEYS)
    location = {k: v for k, v in table.items() if k not in STAMP_KEYS}
    spec = _parse_channel(check, key, fmt, name, location)
    unit = default_unit
    if "unit" in table:
        unit = check.choice(table["unit"], f"{ckey}.unit", tuple(TIME_UNITS))
    offset = check.number(table["offset_s"], f"{ckey}.offset_s") if "offset_s" in table else 0.0
    clock = None
    if "clock" in table:
        clock = check.string(table["clock"], f"{ckey}.clock", placeholders=False)
    monotonic = table.get("monotonic", True)
    if not isinstance(monotonic, bool):
        raise check.fail(f"{ckey}.monotonic", f"must be true or false, got {_kind(monotonic)}")
    return replace(spec, scale=TIME_UNITS[unit], offset=offset, unit=unit, clock=clock,
                   monotonic=monotonic)


def _parse_channel(check: _Checker, key: str, fmt: str, name: str, value: Any) -> ChannelSpec:
    ckey = f"{key}.{name}"
    value = check.table(value, ckey)
    check.known(value, ckey, CHANNEL_KEYS[fmt] + ("scale", "offset"))
    spec: dict[str, Any] = {"name": name, "key": ckey}
    if "scale" in value:
        spec["scale"] = check.number(value["scale"], f"{ckey}.scale")
        spec["scaled"] = True
        if spec["scale"] == 0:
            raise check.fail(f"{ckey}.scale", "must not be 0")
    if "offset" in value:
        spec["offset"] = check.number(value["offset"], f"{ckey}.offset")
    if fmt == "csv":
        if "column" not in value:
            raise check.fail(f"{ckey}.column", "missing: the CSV column holding this channel")
        spec["column"] = check.string(value["column"], f"{ckey}.column")
    elif fmt in MESSAGE_FORMATS:
        for k in ("topic", "field"):
            if k not in value:
                what = "MCAP" if fmt == "mcap" else "bag"
                raise check.fail(f"{ckey}.{k}", f"missing: the {what} {k} holding this channel")
            spec[k] = check.string(value[k], f"{ckey}.{k}")
        if "joint" in value:
            spec["joint"] = check.string(value["joint"], f"{ckey}.joint")
    else:
        if "variable" not in value:
            raise check.fail(f"{ckey}.variable", "missing: the .mat variable holding this "
                                                 "channel")
        spec["variable"] = check.string(value["variable"], f"{ckey}.variable")
        if "index" in value:
            spec["index"] = check.integer(value["index"], f"{ckey}.index")
        if "signal" in value:
            sig = value["signal"]
            if isinstance(sig, str):
                spec["signal"] = check.string(sig, f"{ckey}.signal")
            else:
                spec["signal"] = check.integer(sig, f"{ckey}.signal", minimum=1)
    return ChannelSpec(**spec)
