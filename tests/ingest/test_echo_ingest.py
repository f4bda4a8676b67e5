"""Packet timestamps in hardware logs (issue 6, point 2): ``x2_hat_sent`` and
``x1_tilde_sent`` give the realised delays and the echo observer; without them
``x1_tilde`` is the fixed 2δ shift and the trial says so (``observer``).

The logs are built here from a known packet exchange: analytic motions
``x1(τ) = A sin(ωτ)``, ``x2(τ) = B sin(ωτ + φ)`` (defined for every τ, so the
robots were moving before the loggers started), packets every 2 ms in each
direction with jittered one-way delays from a seeded sequence, receivers that
hold the newest packet, and a novice that echoes, with each packet, the
expert stamp of the newest expert packet it holds. The expert logs at 200 Hz on
its own clock, the novice at 250 Hz on a clock 3.25 s behind.
"""

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest import provenance
from dsest.cli.main import cli
from dsest.errors import InputError
from dsest.ingest.mapping import parse_mapping

A, B, OMEGA, PHI = 0.05, 0.03, 0.9, 0.4
EXPERT_T0 = 1000.0  # expert clock reading at τ = 0 (s)
NOVICE_BEHIND = 3.25  # the novice clock reads this much less than the expert's (s)
PACKET_S = 0.002
BASE_S, JITTER_S = 0.08, 0.02  # one-way delay: base + jitter (truncated at 5 ms)
DURATION_S = 8.0
#: Largest error of linear interpolation of x1 between 200 Hz rows: A ω² h² / 8.
X1_INTERP = A * OMEGA**2 * 0.005**2 / 8 + 1e-10
X2_INTERP = B * OMEGA**2 * 0.004**2 / 8 + 1e-10


def x1_of(tau):
    return A * np.sin(OMEGA * tau)


def x2_of(tau):
    return B * np.sin(OMEGA * tau + PHI)


def _newest(send, arrive, at):
    """Send time of the newest packet arrived by each time in ``at`` (NaN: none yet)."""
    order = np.argsort(arrive, kind="stable")
    best = np.maximum.accumulate(send[order])
    i = np.searchsorted(arrive[order], at, side="right") - 1
    return np.where(i >= 0, best[np.maximum(i, 0)], np.nan)


@pytest.fixture(scope="module")
def exchange():
    """The known packet exchange, seen at the expert's 200 Hz log rows."""
    rng = np.random.default_rng(6)
    send = np.arange(-1.0, DURATION_S + 1.0, PACKET_S)

    def delays():
        return np.maximum(BASE_S + JITTER_S * rng.standard_normal(send.size), 0.005)

    d12, d21 = delays(), delays()
    echo = _newest(send, send + d12, send)  # expert stamp the novice holds when sending
    rows = np.arange(0.0, DURATION_S + 1e-9, 0.005)
    held = _newest(send, send + d21, rows)  # novice send time of the x2_hat held
    k = np.round((held - send[0]) / PACKET_S).astype(int)
    assert not np.isnan(held).any() and np.allclose(send[k], held)
    return {"rows": rows, "sent2": held, "sent1": echo[k]}


def _write_logs(folder, ex, *, with_x2_hat=True, name="t1"):
    rows = ex["rows"]
    expert = {
        "time_ms": (EXPERT_T0 + rows) * 1e3,
        "pos_x_mm": x1_of(rows) * 1e3,
        "force_x": 100.0 * (A * np.sin(OMEGA * rows) - x1_of(rows) * 0.9),
    }
    if with_x2_hat:
        expert["remote_x_mm"] = x2_of(ex["sent2"]) * 1e3
    expert["rx_stamp_ms"] = (EXPERT_T0 - NOVICE_BEHIND + ex["sent2"]) * 1e3
    expert["echo_stamp_ms"] = (EXPERT_T0 + ex["sent1"]) * 1e3
    tn = np.arange(0.0, DURATION_S + 0.5, 0.004)
    novice = {
        "t_s": EXPERT_T0 - NOVICE_BEHIND + tn,
        "pos_x_mm": x2_of(tn) * 1e3,
        "force_x": 60.0 * x2_of(tn),
    }
    paths = folder / f"{name}_expert.csv", folder / f"{name}_novice.csv"
    pl.DataFrame(expert).write_csv(paths[0])
    pl.DataFrame(novice).write_csv(paths[1])
    return paths


EXPERT = """
[[source]]
name = "expert"
role = "expert"
time = { column = "time_ms", unit = "ms" }
x1 = { column = "pos_{axis}_mm", scale = 0.001 }
f1 = { column = "force_{axis}" }
"""
NOVICE = f"""
[[source]]
name = "novice"
role = "novice"
time = {{ column = "t_s", unit = "s", offset_s = {NOVICE_BEHIND} }}
x2 = {{ column = "pos_{{axis}}_mm", scale = 0.001 }}
f2 = {{ column = "force_{{axis}}", scale = -1.0 }}
"""
X2_HAT = 'x2_hat = { column = "remote_{axis}_mm", scale = 0.001 }\n'
STAMP2 = 'x2_hat_sent = { column = "rx_stamp_ms" }\n'  # unit: the source's (ms)
STAMP1 = 'x1_tilde_sent = { column = "echo_stamp_ms", unit = "ms" }\n'


def _mapping(folder, *lines, novice=NOVICE, name="map.toml"):
    path = folder / name
    path.write_text(EXPERT + "".join(lines) + novice)
    return path


def _invoke(args):
    return CliRunner().invoke(cli, ["-q", *map(str, args)], catch_exceptions=False)


def _ingest(files, mapping, out, *extra):
    result = _invoke(
        [
            "ingest",
            "csv",
            *files,
            "--mapping",
            mapping,
            "--axis",
            "x",
            "--delay",
            BASE_S,
            "--k0",
            60,
            *extra,
            "-o",
            out,
        ]
    )
    assert result.exit_code == 0, result.output
    return pq.read_table(out)


def _bad(files, mapping, out, *, key, file):
    result = _invoke(
        ["ingest", "csv", *files, "--mapping", mapping, "--axis", "x", "--delay", BASE_S, "-o", out]
    )
    assert result.exit_code == 3, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output
    assert key in lines[0] and str(file) in lines[0], lines[0]
    assert not out.exists()
    return lines[0]


def _col(table, name):
    return table.column(name).to_numpy()


def test_stamps_give_the_known_delays_and_the_echo(tmp_path, exchange):
    files = _write_logs(tmp_path, exchange)
    table = _ingest(files, _mapping(tmp_path, X2_HAT, STAMP2, STAMP1), tmp_path / "o.parquet")
    n = table.num_rows
    assert n == exchange["rows"].size  # the 200 Hz grid is the rows
    assert set(table.column("observer").to_pylist()) == {"echo"}
    t = _col(table, "t")
    assert np.allclose(t, exchange["rows"], atol=1e-9)
    d2 = exchange["rows"] - exchange["sent2"]
    d1 = exchange["rows"] - exchange["sent1"]
    assert np.max(np.abs(_col(table, "delay_x2_hat_s") - d2)) < 1e-8
    assert np.max(np.abs(_col(table, "delay_x1_tilde_s") - d1)) < 1e-8
    assert d2.std() > 0.01  # the delays really jitter
    # x1_tilde is x1 at the echoed times (interpolated from the 200 Hz x1 log), zero
    # history where the echoed time is before the expert log starts
    x1_tilde = _col(table, "x1_tilde")
    inside = exchange["sent1"] >= 0
    assert inside.sum() > 0.9 * n and (~inside).sum() > 10
    assert np.max(np.abs(x1_tilde[inside] - x1_of(exchange["sent1"][inside]))) < X1_INTERP
    assert np.all(x1_tilde[~inside] == 0.0)
    # the fixed 2δ shift would be far off under this jitter: the test can tell them apart
    shift = x1_of(t - 2 * BASE_S)
    assert np.max(np.abs(x1_tilde[inside] - shift[inside])) > 1e-3
    prov = provenance.decode(pq.ParquetFile(tmp_path / "o.parquet").schema_arrow.metadata)
    config = prov["steps"][0]["config"]
    assert config["observer"] == "echo"
    assert config["x1_tilde"] == "x1 at the packet timestamps x1_tilde_sent"
    assert config["x2_hat"] == "logged x2_hat (packet timestamps: x2_hat_sent)"


def test_x2_hat_from_the_novice_log_at_the_stamps(tmp_path, exchange):
    files = _write_logs(tmp_path, exchange, with_x2_hat=False)
    table = _ingest(files, _mapping(tmp_path, STAMP2), tmp_path / "o.parquet")
    sent2 = exchange["sent2"]
    inside = sent2 >= 0  # the novice log starts at τ = 0 (clock offset applied)
    assert np.max(np.abs(_col(table, "x2_hat")[inside] - x2_of(sent2[inside]))) < X2_INTERP
    assert np.all(_col(table, "x2_hat")[~inside] == 0.0)
    assert np.max(np.abs(_col(table, "delay_x2_hat_s") - (exchange["rows"] - sent2))) < 1e-8
    # no x1_tilde stamp: the fixed shift, reported as such, with its constant 2δ
    assert set(table.column("observer").to_pylist()) == {"shift"}
    assert np.all(_col(table, "delay_x1_tilde_s") == 2 * BASE_S)
    t = _col(table, "t")
    late = t > 2 * BASE_S
    assert np.max(np.abs(_col(table, "x1_tilde")[late] - x1_of(t - 2 * BASE_S)[late])) < X1_INTERP


def test_without_stamps_the_shift_observer(tmp_path, exchange):
    files = _write_logs(tmp_path, exchange)
    table = _ingest(files, _mapping(tmp_path, X2_HAT), tmp_path / "o.parquet")
    assert set(table.column("observer").to_pylist()) == {"shift"}
    assert "delay_x2_hat_s" not in table.column_names
    assert "delay_x1_tilde_s" not in table.column_names
    config = provenance.decode(pq.ParquetFile(tmp_path / "o.parquet").schema_arrow.metadata)[
        "steps"
    ][0]["config"]
    assert config["observer"] == "shift"
    assert config["x1_tilde"] == "x1 shifted by 2 delay_s (fixed shift)"


def test_a_logged_echo_is_the_echo_observer(tmp_path, exchange):
    files = _write_logs(tmp_path, exchange)
    frame = pl.read_csv(files[0])
    frame = frame.with_columns(echo_x_mm=x1_of(exchange["sent1"]) * 1e3)
    frame.write_csv(files[0])
    mapping = _mapping(
        tmp_path, X2_HAT, STAMP2, 'x1_tilde = { column = "echo_{axis}_mm", scale = 0.001 }\n'
    )
    table = _ingest(files, mapping, tmp_path / "o.parquet")
    assert set(table.column("observer").to_pylist()) == {"echo"}
    assert np.max(np.abs(_col(table, "x1_tilde") - x1_of(exchange["sent1"]))) < 1e-9
    # a logged echo without its stamp: the round trip is unknown (null), not made up
    assert table.column("delay_x1_tilde_s").null_count == table.num_rows
    assert table.column("delay_x2_hat_s").null_count == 0


def test_clock_offsets_apply_to_the_stamps(tmp_path, exchange):
    files = _write_logs(tmp_path, exchange)
    # x2_hat_sent is on the novice clock: the novice source's offset applies to it; one that
    # is 1 s too large would make every packet arrive before it was sent (an error)
    wrong = NOVICE.replace(f"offset_s = {NOVICE_BEHIND}", f"offset_s = {NOVICE_BEHIND + 1}")
    line = _bad(
        files,
        _mapping(tmp_path, X2_HAT, STAMP2, novice=wrong, name="wrong.toml"),
        tmp_path / "w.parquet",
        key="mapping key source 'expert'.x2_hat_sent",
        file=files[0],
    )
    assert "cannot arrive before it is sent" in line and "trial 't1_expert'" in line
    # the manifest's per-trial offset replaces the mapping's, for the stamps too
    manifest = tmp_path / "manifest.csv"
    pl.DataFrame(
        {
            "trial_id": ["a"],
            "expert": [files[0].name],
            "novice": [files[1].name],
            "axis": ["x"],
            "delay_s": [BASE_S],
            "novice_offset_s": [NOVICE_BEHIND],
        }
    ).write_csv(manifest)
    mapping = _mapping(tmp_path, X2_HAT, STAMP2, novice=wrong, name="wrong2.toml")
    result = _invoke(
        [
            "ingest",
            "csv",
            "--manifest",
            manifest,
            "--mapping",
            mapping,
            "-o",
            tmp_path / "m.parquet",
        ]
    )
    assert result.exit_code == 0, result.output
    table = pq.read_table(tmp_path / "m.parquet")
    d2 = exchange["rows"] - exchange["sent2"]
    assert np.max(np.abs(_col(table, "delay_x2_hat_s") - d2)) < 1e-8
    # an expert clock offset moves the expert's own stamps with its rows: same delays
    shifted = EXPERT.replace('unit = "ms" }', 'unit = "ms", offset_s = 7.5 }')
    path = tmp_path / "shifted.toml"
    path.write_text(
        shifted
        + X2_HAT
        + STAMP1
        + STAMP2
        + NOVICE.replace(f"offset_s = {NOVICE_BEHIND}", f"offset_s = {NOVICE_BEHIND + 7.5}")
    )
    table = _ingest(files, path, tmp_path / "s.parquet")
    assert (
        np.max(np.abs(_col(table, "delay_x1_tilde_s") - (exchange["rows"] - exchange["sent1"])))
        < 1e-8
    )
    assert np.max(np.abs(_col(table, "delay_x2_hat_s") - d2)) < 1e-8


def test_clock_key_and_no_novice_source(tmp_path, exchange):
    files = _write_logs(tmp_path, exchange)
    # no novice log: the stamp's own offset_s puts the novice clock on the expert's
    stamp = f'x2_hat_sent = {{ column = "rx_stamp_ms", offset_s = {NOVICE_BEHIND} }}\n'
    table = _ingest(files[:1], _mapping(tmp_path, X2_HAT, stamp, novice=""), tmp_path / "o.parquet")
    d2 = exchange["rows"] - exchange["sent2"]
    assert np.max(np.abs(_col(table, "delay_x2_hat_s") - d2)) < 1e-8
    m = parse_mapping(
        {
            "source": [
                {
                    "role": "expert",
                    "format": "csv",
                    "time": {"column": "t", "unit": "ms"},
                    "x1": {"column": "a"},
                    "f1": {"column": "b"},
                    "x2_hat": {"column": "c"},
                    "x2_hat_sent": {"column": "d"},
                    "x1_tilde_sent": {"column": "e", "unit": "us"},
                },
                {
                    "role": "novice",
                    "name": "nov",
                    "format": "csv",
                    "time": {"column": "t"},
                    "f2": {"column": "f"},
                },
            ]
        },
        "m.toml",
    )
    expert = m.source("expert")
    assert expert.channels["x2_hat_sent"].clock == "nov"  # the novice clock (f2's file)
    assert expert.channels["x2_hat_sent"].scale == 1e-3  # the source's time unit
    assert expert.channels["x1_tilde_sent"].clock == "expert"
    assert expert.channels["x1_tilde_sent"].scale == 1e-6


@pytest.mark.parametrize(
    "entry, key, problem",
    [
        ({"column": "d", "scale": 2.0}, "x2_hat_sent.scale", "unknown key"),
        ({"column": "d", "clock": "robot"}, "x2_hat_sent.clock", "no source is named 'robot'"),
        ({"column": "d", "unit": "min"}, "x2_hat_sent.unit", "expected one of s, ms, us, ns"),
        ({"column": "d", "monotonic": "yes"}, "x2_hat_sent.monotonic", "must be true or false"),
        ({"column": "d", "offset_s": "1"}, "x2_hat_sent.offset_s", "must be a number"),
    ],
)
def test_bad_stamp_keys_name_key_and_mapping(entry, key, problem):
    doc = {
        "source": [
            {
                "role": "expert",
                "format": "csv",
                "time": {"column": "t"},
                "x1": {"column": "a"},
                "f1": {"column": "b"},
                "x2_hat": {"column": "c"},
                "x2_hat_sent": entry,
            }
        ]
    }
    with pytest.raises(InputError) as err:
        parse_mapping(doc, "map.toml")
    assert err.value.file == "map.toml"
    assert f"mapping key source 'expert'.{key}" in str(err.value)
    assert problem in str(err.value)


def test_malformed_stamps_exit_3_naming_key_and_file(tmp_path, exchange):
    files = _write_logs(tmp_path, exchange)
    mapping = _mapping(tmp_path, X2_HAT, STAMP2, STAMP1)
    good = pl.read_csv(files[0])
    # text in a stamp column
    text = good.with_columns(pl.col("echo_stamp_ms").cast(pl.String))
    text = text.with_columns(
        pl.when(pl.int_range(pl.len()) == 30)
        .then(pl.lit("late"))
        .otherwise(pl.col("echo_stamp_ms"))
        .alias("echo_stamp_ms")
    )
    text.write_csv(files[0])
    line = _bad(
        files,
        mapping,
        tmp_path / "a.parquet",
        key="mapping key source 'expert'.x1_tilde_sent",
        file=files[0],
    )
    assert "'late'" in line and "data row 31" in line
    # stamps that go backwards
    stamps = good["rx_stamp_ms"].to_numpy().copy()
    stamps[100] = stamps[98] - 50.0
    good.with_columns(rx_stamp_ms=stamps).write_csv(files[0])
    line = _bad(
        files,
        mapping,
        tmp_path / "b.parquet",
        key="mapping key source 'expert'.x2_hat_sent",
        file=files[0],
    )
    assert "go backwards" in line and "sample 101" in line
    # ... which a receiver keeping the last arrival may do
    unordered = _mapping(
        tmp_path,
        X2_HAT,
        STAMP2.replace("}", ", monotonic = false }"),
        STAMP1,
        name="unordered.toml",
    )
    table = _ingest(files, unordered, tmp_path / "u.parquet")
    assert _col(table, "delay_x2_hat_s")[100] == pytest.approx(
        exchange["rows"][100] - exchange["sent2"][98] + 0.05, abs=1e-8
    )
    # a missing stamp column
    good.drop("echo_stamp_ms").write_csv(files[0])
    line = _bad(
        files,
        mapping,
        tmp_path / "c.parquet",
        key="mapping key source 'expert'.x1_tilde_sent.column",
        file=files[0],
    )
    assert "no column 'echo_stamp_ms'" in line
    # an empty stamp cell
    good.with_columns(
        pl.when(pl.int_range(pl.len()) == 7)
        .then(None)
        .otherwise(pl.col("rx_stamp_ms"))
        .alias("rx_stamp_ms")
    ).write_csv(files[0])
    line = _bad(
        files,
        mapping,
        tmp_path / "d.parquet",
        key="mapping key source 'expert'.x2_hat_sent",
        file=files[0],
    )
    assert "empty at data row 8" in line


def test_mcap_stamps_as_integer_nanoseconds(tmp_path, exchange):
    """An MCAP (JSON) expert recording with integer-nanosecond stamp fields, log times
    on the expert clock, no novice log: the same delays and echo as from CSV."""
    import json

    from mcap.writer import Writer

    rows = exchange["rows"]
    path = tmp_path / "expert.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        channel = w.register_channel("/expert/state", "json", 0)
        for i, tau in enumerate(rows):
            ns = int(round((EXPERT_T0 + tau) * 1e9))
            w.add_message(
                channel,
                log_time=ns,
                publish_time=ns,
                data=json.dumps(
                    {
                        "x": float(x1_of(tau)),
                        "f": float(np.cos(tau)),
                        "remote": float(x2_of(exchange["sent2"][i])),
                        "remote_sent_ns": int(
                            round((EXPERT_T0 - NOVICE_BEHIND + exchange["sent2"][i]) * 1e9)
                        ),
                        "echo_sent_ns": int(round((EXPERT_T0 + exchange["sent1"][i]) * 1e9)),
                    }
                ).encode(),
            )
        w.finish()
    mapping = tmp_path / "map.toml"
    mapping.write_text(f"""
[[source]]
role = "expert"
x1 = {{ topic = "/expert/state", field = "x" }}
f1 = {{ topic = "/expert/state", field = "f" }}
x2_hat = {{ topic = "/expert/state", field = "remote" }}
x2_hat_sent = {{ topic = "/expert/state", field = "remote_sent_ns", unit = "ns", \
offset_s = {NOVICE_BEHIND} }}
x1_tilde_sent = {{ topic = "/expert/state", field = "echo_sent_ns", unit = "ns" }}
""")
    out = tmp_path / "o.parquet"
    result = _invoke(
        ["ingest", "mcap", path, "--mapping", mapping, "--axis", "x", "--delay", BASE_S, "-o", out]
    )
    assert result.exit_code == 0, result.output
    table = pq.read_table(out)
    assert set(table.column("observer").to_pylist()) == {"echo"}
    assert np.max(np.abs(_col(table, "delay_x2_hat_s") - (rows - exchange["sent2"]))) < 1e-8
    assert np.max(np.abs(_col(table, "delay_x1_tilde_s") - (rows - exchange["sent1"]))) < 1e-8
    inside = exchange["sent1"] >= 0
    assert (
        np.max(np.abs(_col(table, "x1_tilde")[inside] - x1_of(exchange["sent1"][inside])))
        < X1_INTERP
    )
