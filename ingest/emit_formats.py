"""The writers of emitted logs, one per format, each with the mapping that reads its files
back (:mod:`dsest.ingest.emit` samples the logs and calls them): CSV (an H-MAN-like
logger), MCAP (ROS 2 messages) and MATLAB v5 (a HEBI-like export and a Simulink scope).
Every file is written atomically.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dsest import publish
from dsest.errors import name_os_error

__all__ = [
    "CSV_MAPPING",
    "MAPPINGS",
    "MAT_MAPPING",
    "MCAP_MAPPING",
    "MCAP_PACKET_X2_HAT",
    "ROS2_MSGDEFS",
    "STAMP_LINES",
    "Log",
    "atomic",
    "write_csv",
    "write_csv_frame",
    "write_mat",
    "write_mcap",
]


@dataclass(frozen=True)
class Log:
    """One robot's log of one trial: clock readings (s) and values at the sample instants."""

    clock_s: np.ndarray
    values: dict[str, np.ndarray]


def write_csv_frame(frame: Any, tmp: str) -> None:
    """Write the polars DataFrame ``frame`` as CSV to ``tmp``."""
    frame.write_csv(tmp)


def atomic(path: Path, write: Callable[[str], None]) -> None:
    """Write ``path`` atomically with ``write(tmp)``; an OSError names the file."""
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


def write_csv(folder: Path, tid: str, axis: str, expert: Log, novice: Log) -> tuple[str, str]:
    """Write trial ``tid``'s expert and novice logs as CSV files in ``folder``; their names."""
    import polars as pl  # start-up time: polars only when CSV logs are written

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
        atomic(folder / name, functools.partial(write_csv_frame, frame))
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


def write_mcap(
    folder: Path, tid: str, axis: str, expert: Log, novice: Log, rng: np.random.Generator
) -> tuple[str, str]:
    """Write trial ``tid``'s expert and novice logs as MCAP files (ROS 2 messages, CDR) in
    ``folder``; their names."""
    from mcap_ros2.writer import Writer  # start-up time: only when MCAP logs are written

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
            writer.finish()  # type: ignore[no-untyped-call]  # mcap_ros2 leaves it unannotated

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
            writer.finish()  # type: ignore[no-untyped-call]  # mcap_ros2 leaves it unannotated

    atomic(folder / names[0], write_expert)
    atomic(folder / names[1], write_novice)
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


def write_mat(folder: Path, tid: str, axis: str, expert: Log, novice: Log) -> tuple[str, str]:
    """Write trial ``tid``'s expert and novice logs as MATLAB v5 files in ``folder``; their
    names."""
    from scipy.io import savemat  # start-up time: scipy.io only when .mat logs are written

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
    atomic(folder / names[0], lambda tmp: savemat(tmp, expert_vars, format="5"))
    atomic(folder / names[1], lambda tmp: savemat(tmp, novice_vars, format="5"))
    return names


MAPPINGS = {"csv": CSV_MAPPING, "mcap": MCAP_MAPPING, "mat": MAT_MAPPING}
#: Where the mappings of network trials put the packet stamps and the echo (``{axis}``
#: stays for the mapping; ``{monotonic}`` is filled in).
STAMP_LINES: dict[str, tuple[str, str]] = {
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
MCAP_PACKET_X2_HAT = (
    'x2_hat = { topic = "/expert/remote_packet", field = "position.{axis}" }   # the packet held\n'
)
