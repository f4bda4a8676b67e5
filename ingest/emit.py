"""Hardware-style logs from simulated trials: the round trip synth -> logs -> ingest.

:func:`emit_logs` writes, per trial, an expert log and a novice log as a lab's
robots would: each on its own clock (an arbitrary reading at the trial start,
so the two clocks are offset) and with its own irregular sample instants, the
values interpolated from the simulated samples at those instants. It also
writes ``manifest.csv`` (one row per trial, with each trial's clock offset of
the novice relative to the expert) and ``mapping.toml`` that read them back::

    dsest ingest synth --duration 20 --emit-logs logs --log-format csv -o direct.parquet
    dsest ingest csv --manifest logs/manifest.csv --mapping logs/mapping.toml -o logs.parquet

What each format looks like:

- ``csv``: H-MAN-like MATLAB/.NET logger at about 200 Hz with irregular
  intervals (±20 %), time in ms since the logger started, positions in mm,
  the novice's force with the sensor's sign (mapping ``scale = -1``).
- ``mcap``: ROS 2 at 100 Hz with ±5 % timer jitter, written with
  ``mcap_ros2.writer``: expert ``geometry_msgs/msg/PoseStamped`` (x1),
  ``WrenchStamped`` (f1) and ``PointStamped`` (the received x2_hat), novice
  ``sensor_msgs/msg/JointState`` with joints ``axis_x``/``axis_y`` (x2 as
  position, f2 as effort); time from ``header.stamp`` (Unix epoch).
- ``mat``: HEBI-like 500 Hz export written with ``scipy.io.savemat``: the
  expert as a struct of vectors plus the received x2_hat as a timeseries struct
  (Time, Data); the novice as a Simulink "Structure With Time" scope.

The expert logs x1, f1 and the received x2_hat; x1_tilde is left to alignment
(x1 shifted by 2δ). Clocks and sample instants come from a random stream per
trial derived from ``seed`` and the trial id, so a trial's logs do not depend
on the other trials.

Network trials (the packet model: tables with ``delay_x2_hat_s``) are logged as
a packet-based controller does: at each expert row the packet it holds, i.e.
the received ``x2_hat`` with its send stamp ``x2_hat_sent`` (the novice's
clock) and, for the ``echo`` observer, the echo copy ``x1_tilde`` with its stamp
``x1_tilde_sent`` (the expert's own clock); the ``shift`` observer's logs have
no echo. Before the first packet arrived the stamps are those of the rest
(≤ 0 s trial time, where every position is 0). Trials of the two observers
need two mappings, so with both the ``shift`` ones go to ``manifest_shift.csv``
and ``mapping_shift.toml``; ``manifest.csv`` holds the others.

``novice_drift_ppm`` makes the novice's clock run fast by that many parts per
million (``t_n = (1 + ρ) t_e + c``, its stamps included), with the manifest's
offset right at the trial start: the test case of ``--drift``
(docs/clock-drift.md).
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from dsest import publish
from dsest.errors import ConfigError, name_os_error
from dsest.ingest import schema
from dsest.ingest.drift import MAX_DRIFT_PPM, PPM

LOG_FORMATS: tuple[str, ...] = ("csv", "mcap", "mat")
#: Nominal log rate (Hz) and relative timing irregularity per format.
LOG_RATE_HZ: dict[str, float] = {"csv": 200.0, "mcap": 100.0, "mat": 500.0}
JITTER: dict[str, float] = {"csv": 0.2, "mcap": 0.05, "mat": 0.01}
#: The ROS 2 clock of emitted MCAP logs starts near this Unix time (s).
EPOCH_S = 1_700_000_000.0


@dataclass(frozen=True)
class _Log:
    """One robot's log of one trial: clock readings (s) and values at the sample instants."""

    clock_s: np.ndarray
    values: dict[str, np.ndarray]


def _rng(seed: int, trial_id: str) -> np.random.Generator:
    digest = hashlib.sha256(trial_id.encode()).digest()
    return np.random.default_rng([int(seed), int.from_bytes(digest[:8], "little")])


def _instants(rng: np.random.Generator, duration: float, fmt: str) -> np.ndarray:
    """Sample instants (s, simulation time) from 0 to ``duration`` for format ``fmt``."""
    period = 1.0 / LOG_RATE_HZ[fmt]
    n = int(np.floor(duration / period)) + 1
    if fmt == "csv":  # a free-running logger: irregular intervals that accumulate
        steps = period * (1.0 + rng.uniform(-JITTER[fmt], JITTER[fmt], size=n - 1))
        t = np.concatenate([[0.0], np.cumsum(steps)])
    else:  # a periodic timer with jitter around its ticks
        t = np.arange(n) * period
        t[1:] += period * rng.uniform(-JITTER[fmt], JITTER[fmt], size=n - 1)
    return t[t <= duration]


def _held(table: pa.Table, t: np.ndarray, instants: np.ndarray, name: str) -> np.ndarray:
    """What a controller holds at ``instants``: the value of the latest 1-kHz sample."""
    i = np.maximum(np.searchsorted(t, instants + 1e-9, side="right") - 1, 0)
    return schema.signal_array(table, name)[i]


def _sent(
    table: pa.Table, t: np.ndarray, instants: np.ndarray, age: str, base_s: float
) -> tuple[np.ndarray, bool]:
    """Send times (s, simulation time) of the packets held at ``instants`` from the age
    column ``age``; before the first arrival, the rest's (``min(t - base, 0)``). Also
    whether they never go backwards."""
    i = np.maximum(np.searchsorted(t, instants + 1e-9, side="right") - 1, 0)
    d = table.column(age).to_numpy(zero_copy_only=False).astype(np.float64)[i]
    sent = np.where(np.isnan(d), np.minimum(t[i] - base_s, 0.0), t[i] - d)
    return sent, bool(np.all(np.diff(sent) >= 0))


def is_network(table: pa.Table) -> bool:
    """Whether ``table`` is a trial of the packet network (it has the packet ages)."""
    return "delay_x2_hat_s" in table.column_names


def observer_of(table: pa.Table) -> str | None:
    """The observer (``echo`` or ``shift``) of a network trial, None for other trials."""
    if not is_network(table) or "observer" not in table.column_names:
        return None
    return str(table.column("observer")[0].as_py())


def _logs(
    table: pa.Table, rng: np.random.Generator, fmt: str, drift_ppm: float = 0.0
) -> tuple[_Log, _Log, float, bool]:
    """The expert and novice logs of one trial, the novice's clock offset (s) at the trial
    start and whether the packet stamps never go backwards. The novice's clock runs at
    ``1 + drift_ppm`` ppm of the expert's."""
    t = schema.signal_array(table, "t")
    t0 = t[0]
    t = t - t0
    duration = float(t[-1])

    def at(name: str, instants: np.ndarray) -> np.ndarray:
        return np.interp(instants, t, schema.signal_array(table, name))

    expert_at = _instants(rng, duration, fmt)
    novice_at = _instants(rng, duration, fmt)
    expert_clock0 = float(rng.uniform(100.0, 1000.0))
    novice_clock0 = float(rng.uniform(100.0, 1000.0))
    if fmt == "mcap":
        expert_clock0 += EPOCH_S
        novice_clock0 += EPOCH_S
    rate = 1.0 + drift_ppm * PPM

    values = {c: at(c, expert_at) for c in ("x1", "f1")}
    monotonic = True
    if is_network(table):
        values["x2_hat"] = _held(table, t, expert_at, "x2_hat")
        d12 = float(table.column("delay_12_s")[0].as_py())
        d21 = float(table.column("delay_21_s")[0].as_py())
        sent2, ordered = _sent(table, t, expert_at, "delay_x2_hat_s", d21)
        values["x2_hat_sent"] = novice_clock0 + rate * sent2
        monotonic &= ordered
        if observer_of(table) == "echo":
            values["x1_tilde"] = _held(table, t, expert_at, "x1_tilde")
            sent1, ordered = _sent(table, t, expert_at, "delay_x1_tilde_s", d12 + d21)
            values["x1_tilde_sent"] = expert_clock0 + sent1
            monotonic &= ordered
    else:
        values["x2_hat"] = at("x2_hat", expert_at)
    expert = _Log(expert_at + expert_clock0, values)
    novice = _Log(novice_clock0 + rate * novice_at, {c: at(c, novice_at) for c in ("x2", "f2")})
    return expert, novice, expert_clock0 - novice_clock0, monotonic


def _write_csv_frame(frame: Any, tmp: str) -> None:
    frame.write_csv(tmp)


def _atomic(path: Path, write: Callable[[str], None]) -> None:
    with publish.atomic_file(path) as tmp:
        try:
            write(str(tmp))
        except OSError as exc:  # a full disk: the error names the log, not "os error 28"
            name_os_error(exc, path)
            raise


# -- CSV ---------------------------------------------------------------------------------

CSV_MAPPING = """\
# Written by dsest's emit_logs: H-MAN-like CSV logs, one expert and one novice file per trial.
# Each logger has its own clock; manifest.csv gives each trial's novice_offset_s.

[[source]]
name = "expert"
role = "expert"
format = "csv"
time = { column = "time_ms", unit = "ms" }
x1 = { column = "pos_{axis}_mm", scale = 0.001 }
f1 = { column = "force_{axis}_N" }
x2_hat = { column = "remote_pos_{axis}_mm", scale = 0.001 }
{network}

[[source]]
name = "novice"
role = "novice"
format = "csv"
time = { column = "time_ms", unit = "ms" }
x2 = { column = "pos_{axis}_mm", scale = 0.001 }
f2 = { column = "sensor_force_{axis}_N", scale = -1.0 }    # the sensor's sign
"""


def _write_csv(folder: Path, tid: str, axis: str, expert: _Log, novice: _Log) -> tuple[str, str]:
    import polars as pl

    names = (f"{tid}_expert.csv", f"{tid}_novice.csv")
    # a logger's resolution: 1 us in time, 10 nm in position, 10 uN in force
    v = expert.values
    columns = {
        "time_ms": np.round(expert.clock_s * 1e3, 3),
        f"pos_{axis}_mm": np.round(v["x1"] * 1e3, 5),
        f"force_{axis}_N": np.round(v["f1"], 5),
        f"remote_pos_{axis}_mm": np.round(v["x2_hat"] * 1e3, 5),
    }
    if "x2_hat_sent" in v:
        columns["remote_sent_ms"] = np.round(v["x2_hat_sent"] * 1e3, 3)
    if "x1_tilde" in v:
        columns[f"echo_pos_{axis}_mm"] = np.round(v["x1_tilde"] * 1e3, 5)
        columns["echo_sent_ms"] = np.round(v["x1_tilde_sent"] * 1e3, 3)
    frames = (
        pl.DataFrame(columns),
        pl.DataFrame(
            {
                "time_ms": np.round(novice.clock_s * 1e3, 3),
                f"pos_{axis}_mm": np.round(novice.values["x2"] * 1e3, 5),
                f"sensor_force_{axis}_N": np.round(-novice.values["f2"], 5),
            }
        ),
    )
    for name, frame in zip(names, frames, strict=True):
        _atomic(folder / name, functools.partial(_write_csv_frame, frame))
    return names


# -- MCAP (ROS 2) ------------------------------------------------------------------------

_SEP = "=" * 80
_HEADER = f"""{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id"""
_POINT = f"""{_SEP}
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z"""
_VECTOR3 = f"""{_SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z"""
#: ROS 2 message definitions as rosbag2 stores them (the type, then its dependencies).
ROS2_MSGDEFS: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped": f"""std_msgs/Header header
Pose pose
{_HEADER}
{_SEP}
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
{_POINT}
{_SEP}
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
""",
    "geometry_msgs/msg/WrenchStamped": f"""std_msgs/Header header
Wrench wrench
{_HEADER}
{_SEP}
MSG: geometry_msgs/Wrench
Vector3 force
Vector3 torque
{_VECTOR3}
""",
    "geometry_msgs/msg/PointStamped": f"""std_msgs/Header header
Point point
{_HEADER}
{_POINT}
""",
    "dsest_msgs/msg/Packet": f"""std_msgs/Header header
geometry_msgs/Point position
float64 sent
{_HEADER}
{_SEP}
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
""",
    "sensor_msgs/msg/JointState": f"""std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
{_HEADER}
""",
}

MCAP_MAPPING = """\
# Written by dsest's emit_logs: ROS 2 MCAP recordings, one per robot and trial.
# Each robot stamps messages with its own clock; manifest.csv gives each trial's
# novice_offset_s.

[[source]]
name = "expert"
role = "expert"
format = "mcap"
time = { field = "header.stamp" }
x1 = { topic = "/expert/pose", field = "pose.position.{axis}" }
f1 = { topic = "/expert/wrench", field = "wrench.force.{axis}" }
x2_hat = { topic = "/expert/remote_point", field = "point.{axis}" }
{network}

[[source]]
name = "novice"
role = "novice"
format = "mcap"
time = { field = "header.stamp" }
x2 = { topic = "/novice/joint_states", field = "position", joint = "axis_{axis}" }
f2 = { topic = "/novice/joint_states", field = "effort", joint = "axis_{axis}" }
"""


def _stamp(seconds: float) -> tuple[dict[str, int], int]:
    ns = int(round(seconds * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, ns


def _vec(axis: str, value: float) -> dict[str, float]:
    v = {"x": 0.0, "y": 0.0, "z": 0.0}
    v[axis] = float(value)
    return v


def _write_mcap(
    folder: Path, tid: str, axis: str, expert: _Log, novice: _Log, rng: np.random.Generator
) -> tuple[str, str]:
    from mcap_ros2.writer import Writer

    names = (f"{tid}_expert.mcap", f"{tid}_novice.mcap")

    def write_expert(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            writer = Writer(fh)
            pose = writer.register_msgdef(
                "geometry_msgs/msg/PoseStamped", ROS2_MSGDEFS["geometry_msgs/msg/PoseStamped"]
            )
            wrench = writer.register_msgdef(
                "geometry_msgs/msg/WrenchStamped", ROS2_MSGDEFS["geometry_msgs/msg/WrenchStamped"]
            )
            v = expert.values
            packets = "x2_hat_sent" in v  # a network trial: the held packets with stamps
            kind = "dsest_msgs/msg/Packet" if packets else "geometry_msgs/msg/PointStamped"
            point = writer.register_msgdef(kind, ROS2_MSGDEFS[kind])
            latency = rng.uniform(2e-4, 2e-3, size=(expert.clock_s.size, 3))
            echo_latency = (
                rng.uniform(2e-4, 2e-3, size=expert.clock_s.size) if "x1_tilde" in v else None
            )
            x1, f1, x2h = (v[c] for c in ("x1", "f1", "x2_hat"))
            zero = _vec("z", 0.0)
            for i, clock in enumerate(expert.clock_s):
                stamp, ns = _stamp(clock)
                header = {"stamp": stamp, "frame_id": "hman_base"}
                writer.write_message(
                    "/expert/pose",
                    pose,
                    {
                        "header": header,
                        "pose": {"position": _vec(axis, x1[i]), "orientation": {"w": 1.0}},
                    },
                    log_time=ns + int(latency[i, 0] * 1e9),
                    publish_time=ns,
                )
                writer.write_message(
                    "/expert/wrench",
                    wrench,
                    {"header": header, "wrench": {"force": _vec(axis, f1[i]), "torque": zero}},
                    log_time=ns + int(latency[i, 1] * 1e9),
                    publish_time=ns,
                )
                if packets:
                    writer.write_message(
                        "/expert/remote_packet",
                        point,
                        {
                            "header": header,
                            "position": _vec(axis, x2h[i]),
                            "sent": float(v["x2_hat_sent"][i]),
                        },
                        log_time=ns + int(latency[i, 2] * 1e9),
                        publish_time=ns,
                    )
                else:
                    writer.write_message(
                        "/expert/remote_point",
                        point,
                        {"header": header, "point": _vec(axis, x2h[i])},
                        log_time=ns + int(latency[i, 2] * 1e9),
                        publish_time=ns,
                    )
                if echo_latency is not None:
                    writer.write_message(
                        "/expert/echo_packet",
                        point,
                        {
                            "header": header,
                            "position": _vec(axis, v["x1_tilde"][i]),
                            "sent": float(v["x1_tilde_sent"][i]),
                        },
                        log_time=ns + int(echo_latency[i] * 1e9),
                        publish_time=ns,
                    )
            writer.finish()

    def write_novice(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            writer = Writer(fh)
            joints = writer.register_msgdef(
                "sensor_msgs/msg/JointState", ROS2_MSGDEFS["sensor_msgs/msg/JointState"]
            )
            latency = rng.uniform(2e-4, 2e-3, size=novice.clock_s.size)
            x2, f2 = novice.values["x2"], novice.values["f2"]
            k = 0 if axis == "x" else 1
            for i, clock in enumerate(novice.clock_s):
                stamp, ns = _stamp(clock)
                position, effort = [0.0, 0.0], [0.0, 0.0]
                position[k], effort[k] = float(x2[i]), float(f2[i])
                writer.write_message(
                    "/novice/joint_states",
                    joints,
                    {
                        "header": {"stamp": stamp, "frame_id": ""},
                        "name": ["axis_x", "axis_y"],
                        "position": position,
                        "velocity": [],
                        "effort": effort,
                    },
                    log_time=ns + int(latency[i] * 1e9),
                    publish_time=ns,
                )
            writer.finish()

    _atomic(folder / names[0], write_expert)
    _atomic(folder / names[1], write_novice)
    return names


# -- MATLAB ------------------------------------------------------------------------------

MAT_MAPPING = """\
# Written by dsest's emit_logs: MATLAB v5 .mat exports, one per robot and trial.
# The expert file holds a struct of vectors and a timeseries struct (Time, Data);
# the novice file a Simulink "Structure With Time" scope. manifest.csv gives each
# trial's novice_offset_s.

[[source]]
name = "expert"
role = "expert"
format = "mat"
time = { variable = "expert.time", unit = "s" }
x1 = { variable = "expert.pos_{axis}" }
f1 = { variable = "expert.force_{axis}" }
x2_hat = { variable = "received_{axis}" }      # a timeseries struct: its own Time
{network}

[[source]]
name = "novice"
role = "novice"
format = "mat"
time = { unit = "s" }
x2 = { variable = "novice_scope", signal = "position" }
f2 = { variable = "novice_scope", signal = "force" }
"""


def _write_mat(folder: Path, tid: str, axis: str, expert: _Log, novice: _Log) -> tuple[str, str]:
    from scipy.io import savemat

    names = (f"{tid}_expert.mat", f"{tid}_novice.mat")
    col = np.ascontiguousarray
    v = expert.values
    struct = {
        "time": col(expert.clock_s[:, None]),
        f"pos_{axis}": col(v["x1"][:, None]),
        f"force_{axis}": col(v["f1"][:, None]),
    }
    if "x2_hat_sent" in v:
        struct["remote_sent"] = col(v["x2_hat_sent"][:, None])
    if "x1_tilde" in v:
        struct[f"echo_{axis}"] = col(v["x1_tilde"][:, None])
        struct["echo_sent"] = col(v["x1_tilde_sent"][:, None])
    expert_vars = {
        "expert": struct,
        f"received_{axis}": {
            "Time": col(expert.clock_s[:, None]),
            "Data": col(v["x2_hat"][:, None]),
        },
    }
    signals = np.empty(
        (1, 2), dtype=[("values", object), ("label", object), ("dimensions", object)]
    )
    signals[0, 0] = (col(novice.values["x2"][:, None]), "position", 1.0)
    signals[0, 1] = (col(novice.values["f2"][:, None]), "force", 1.0)
    novice_vars = {
        "novice_scope": {
            "time": col(novice.clock_s[:, None]),
            "signals": signals,
            "blockName": "novice/Scope",
        }
    }
    _atomic(folder / names[0], lambda tmp: savemat(tmp, expert_vars, format="5"))
    _atomic(folder / names[1], lambda tmp: savemat(tmp, novice_vars, format="5"))
    return names


_MAPPINGS = {"csv": CSV_MAPPING, "mcap": MCAP_MAPPING, "mat": MAT_MAPPING}
#: Where the mappings of network trials put the packet stamps and the echo (``{axis}``
#: stays for the mapping; ``{monotonic}`` is filled in).
_STAMP_LINES: dict[str, tuple[str, str]] = {
    "csv": (
        'x2_hat_sent = { column = "remote_sent_ms", unit = "ms"{monotonic} }'
        "   # the novice's clock\n",
        'x1_tilde = { column = "echo_pos_{axis}_mm", scale = 0.001 }   # the echo copy\n'
        'x1_tilde_sent = { column = "echo_sent_ms", unit = "ms"{monotonic} }'
        "   # the expert's own clock\n",
    ),
    "mcap": (
        'x2_hat_sent = { topic = "/expert/remote_packet", field = "sent", unit = "s"'
        "{monotonic} }   # the novice's clock\n",
        'x1_tilde = { topic = "/expert/echo_packet", field = "position.{axis}" }'
        "   # the echo copy\n"
        'x1_tilde_sent = { topic = "/expert/echo_packet", field = "sent", unit = "s"'
        "{monotonic} }   # the expert's own clock\n",
    ),
    "mat": (
        'x2_hat_sent = { variable = "expert.remote_sent", unit = "s"{monotonic} }'
        "   # the novice's clock\n",
        'x1_tilde = { variable = "expert.echo_{axis}" }   # the echo copy\n'
        'x1_tilde_sent = { variable = "expert.echo_sent", unit = "s"{monotonic} }'
        "   # the expert's own clock\n",
    ),
}
_MCAP_PACKET_X2_HAT = (
    'x2_hat = { topic = "/expert/remote_packet", field = "position.{axis}" }   # the packet held\n'
)


def mapping_text(
    log_format: str, network: bool = False, echo: bool = False, monotonic: bool = True
) -> str:
    """The mapping of emitted logs in ``log_format``: with ``network``, the packet stamps
    (``monotonic = false`` unless ``monotonic``) and, with ``echo``, the echo copy."""
    text = _MAPPINGS[log_format]
    if not network:
        return text.replace("{network}\n", "")
    lines = _STAMP_LINES[log_format]
    extra = (lines[0] + (lines[1] if echo else "")).replace(
        "{monotonic}", "" if monotonic else ", monotonic = false"
    )
    if log_format == "mcap":
        start = text.index("x2_hat = ")
        text = text[:start] + _MCAP_PACKET_X2_HAT + text[text.index("\n", start) + 1 :]
    return text.replace("{network}\n", extra)


def emit_logs(
    trials: Iterable[pa.Table],
    folder: Path,
    log_format: str,
    seed: int,
    *,
    novice_drift_ppm: float = 0.0,
) -> Path:
    """Write hardware-style logs of ``trials`` into ``folder``; return the manifest's path.

    ``trials`` are trials-schema tables (with ``x2`` and ``f2``; network trials
    with their packet ages and observer); ``log_format`` is ``csv``, ``mcap`` or
    ``mat``; ``seed`` fixes the clocks and sample instants; the novice's clock
    runs ``novice_drift_ppm`` ppm fast (0: no drift). Writes
    ``<trial_id>_expert.<ext>`` and ``<trial_id>_novice.<ext>`` per trial, then
    ``mapping.toml`` and, last, ``manifest.csv`` (so a complete manifest means
    complete logs); with network trials of both observers, the ``shift`` ones
    are listed in ``manifest_shift.csv`` with ``mapping_shift.toml``. Every file
    is written atomically.
    """
    import polars as pl

    if log_format not in LOG_FORMATS:
        raise ConfigError(
            f"must be one of {', '.join(LOG_FORMATS)}, got {log_format!r}", key="log_format"
        )
    if not (np.isfinite(novice_drift_ppm) and abs(novice_drift_ppm) <= MAX_DRIFT_PPM):
        raise ConfigError(
            f"must be a finite drift of at most ±{MAX_DRIFT_PPM:g} ppm, got {novice_drift_ppm!r}",
            key="novice_drift_ppm",
        )
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError("exists and is not a folder", key=str(folder))
    folder.mkdir(parents=True, exist_ok=True)
    rows: dict[str | None, list[dict]] = {}
    monotonic = True
    for table in trials:
        tid = schema.trial_id_of(table)
        for name in ("x2", "f2"):
            if not schema.has_signal(table, name):
                raise ValueError(f"trial {tid!r} has no {name}; logs need the novice's own sensors")
        axis = str(table.column("axis")[0].as_py())
        rng = _rng(seed, tid)
        expert, novice, offset, ordered = _logs(table, rng, log_format, novice_drift_ppm)
        monotonic &= ordered
        if log_format == "csv":
            files = _write_csv(folder, tid, axis, expert, novice)
        elif log_format == "mcap":
            files = _write_mcap(folder, tid, axis, expert, novice, rng)
        else:
            files = _write_mat(folder, tid, axis, expert, novice)
        rows.setdefault(observer_of(table), []).append(
            {
                "trial_id": tid,
                "expert": files[0],
                "novice": files[1],
                "axis": axis,
                "delay_s": float(table.column("delay_s")[0].as_py()),
                "k0_nominal": table.column("k0_nominal")[0].as_py(),
                "repeat": table.column("repeat")[0].as_py(),
                "novice_offset_s": f"{offset:.9f}",  # ns, without 9 decimals on other numbers
            }
        )
    groups = list(rows) or [None]
    main = "echo" if "echo" in groups else groups[0]
    for observer in sorted(groups, key=lambda g: g == main):  # the main manifest last
        suffix = "" if observer == main else f"_{observer}"
        text = mapping_text(
            log_format, network=observer is not None, echo=observer == "echo", monotonic=monotonic
        )

        def write_mapping(tmp: str, text: str = text) -> None:
            Path(tmp).write_text(text, encoding="utf-8")

        frame = pl.DataFrame(
            rows.get(observer, []),
            schema={
                "trial_id": pl.String,
                "expert": pl.String,
                "novice": pl.String,
                "axis": pl.String,
                "delay_s": pl.Float64,
                "k0_nominal": pl.Float64,
                "repeat": pl.Int64,
                "novice_offset_s": pl.String,
            },
        )
        _atomic(folder / f"mapping{suffix}.toml", write_mapping)
        _atomic(folder / f"manifest{suffix}.csv", functools.partial(_write_csv_frame, frame))
    return folder / "manifest.csv"
