"""The synth job: trials files, provenance, ground truth, reproducibility, errors."""

from __future__ import annotations

import io
import sys
import types
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq
import pytest

from dsest import tableio
from dsest.errors import InputError
from dsest.estimators.reference import reference
from dsest.ingest import schema
from dsest.ingest.synth.config import merge, validate
from dsest.ingest.synth.preset import hman
from dsest.ingest.synth.protocol import trial_specs
from dsest.jobs.context import JobContext
from dsest.jobs.synth import SYNTH_SCHEMA, iter_synth_trials, synth_file


def small(**over):
    data = {
        "duration_s": 4.0,
        "protocol": {
            "axes": ["x", "y"],
            "k0": [60.0],
            "delays_s": [0.0, 0.0805, 0.16],
            "repeats": 2,
        },
    }
    for key, value in over.items():
        data[key] = {**data.get(key, {}), **value} if isinstance(value, dict) else value
    return validate(merge(hman(), data))


def sig(table: pa.Table, name: str) -> np.ndarray:
    return schema.signal_array(table, name)


def test_writes_a_valid_trials_file_with_provenance(tmp_path: Path):
    config = small(seed=11)
    out = tmp_path / "trials.parquet"
    n = synth_file(config, out, JobContext("dsest ingest synth --seed 11"))
    assert n == 12
    source = tableio.open_source(out)
    schema.validate_schema(source.schema, str(out))
    assert source.schema.field("k0_true").type == pa.float64()
    assert source.num_row_groups == 12
    ids = []
    for table in source.iter_trials():
        schema.validate_trial(table, str(out))
        ids.append(schema.trial_id_of(table))
        assert table.num_rows == 4000
        np.testing.assert_allclose(sig(table, "t"), np.arange(4000) / 1000.0)
        assert np.isfinite(sig(table, "k0_true")).all()
    assert ids == sorted(ids) and len(set(ids)) == 12
    prov = source.provenance
    assert prov["schema"] == "trials"
    step = prov["steps"][-1]
    assert step["step"] == "ingest synth" and step["command"] == "dsest ingest synth --seed 11"
    assert step["config"]["seed"] == 11
    assert step["config"]["axis"]["y"]["m1"] == config.axis["y"].m1
    assert step["config"]["protocol"]["delays_s"] == [0.0, 0.0805, 0.16]


def test_trials_are_written_with_the_trials_encoding(tmp_path: Path):
    """zstd but on the forces, byte-stream-split times, dictionary-encoded constants."""
    out = tmp_path / "trials.parquet"
    synth_file(small(), out, JobContext("dsest ingest synth"))
    meta = pq.ParquetFile(out).metadata
    group = meta.row_group(0)
    chunks = {group.column(i).path_in_schema: group.column(i) for i in range(group.num_columns)}
    plain = set(schema.TRIALS_PARQUET.uncompressed)
    assert plain == {"f1", "f2"}
    assert {c.compression for n, c in chunks.items() if n not in plain} == {"ZSTD"}
    assert {chunks[n].compression for n in plain} == {"UNCOMPRESSED"}
    assert all("BYTE_STREAM_SPLIT" not in chunks[n].encodings for n in plain)
    for name in schema.TRIALS_PARQUET.byte_stream_split:
        assert "BYTE_STREAM_SPLIT" in chunks[name].encodings, name
    assert "BYTE_STREAM_SPLIT" not in chunks["x1"].encodings
    assert "RLE_DICTIONARY" in chunks["trial_id"].encodings
    assert chunks["x1"].total_compressed_size < 0.75 * chunks["x1"].total_uncompressed_size


def test_same_seed_same_samples_other_seed_other_samples(tmp_path: Path):
    a, b, c = (tmp_path / f"{x}.parquet" for x in "abc")
    synth_file(small(seed=3), a, JobContext("x"))
    synth_file(small(seed=3), b, JobContext("x"), jobs=2)
    synth_file(small(seed=4), c, JobContext("x"))
    ta, tb, tc = (pq.read_table(p) for p in (a, b, c))
    assert ta.equals(tb)
    assert not ta.column("f1").equals(tc.column("f1"))
    assert ta.column("trial_id").equals(tc.column("trial_id"))


def test_one_trial_regenerated_alone_is_identical():
    config = small(seed=5)
    specs = trial_specs(config)
    everything = {schema.trial_id_of(t): t for t in iter_synth_trials(config)}
    target = specs[7]
    (alone,) = iter_synth_trials(config, specs=[target])
    assert alone.equals(everything[target.trial_id])


def test_samples_do_not_depend_on_the_rest_of_the_protocol():
    narrow = small(seed=6, protocol={"k0": [60.0]})
    wide = small(seed=6, protocol={"k0": [60.0, 1500.0]})  # ids padded to 4 digits
    a = next(iter_synth_trials(narrow))
    b = next(t for t in iter_synth_trials(wide) if schema.trial_id_of(t) == "x-k0060-d000-r00")
    assert schema.trial_id_of(a) == "x-k060-d000-r00"
    assert a.drop_columns(["trial_id"]).equals(b.drop_columns(["trial_id"]))


def test_channel_signals_are_the_delayed_sensor_samples():
    config = small(protocol={"delays_s": [0.08]})
    for table in iter_synth_trials(config):
        x1, x2, x2h, x1t = (sig(table, c) for c in ("x1", "x2", "x2_hat", "x1_tilde"))
        # 80 ms = 80 samples: x2_hat = x2 shifted by 80, x1_tilde = x1 shifted by 160,
        # zero before t = 0
        np.testing.assert_array_equal(x2h[80:], x2[:-80])
        np.testing.assert_array_equal(x1t[160:], x1[:-160])
        assert not x2h[:80].any() and not x1t[:160].any()


def test_fractional_delay_interpolates_the_history():
    config = small(ideal=True, protocol={"delays_s": [0.0805], "axes": ["x"], "repeats": 1})
    (table,) = iter_synth_trials(config)
    x2, x2h = sig(table, "x2"), sig(table, "x2_hat")
    np.testing.assert_allclose(x2h[81:], 0.5 * (x2[1:-80] + x2[:-81]), rtol=0, atol=1e-15)


def test_ideal_trials_are_the_exact_model():
    config = small(ideal=True)
    for table in iter_synth_trials(config):
        k0 = table.column("k0_nominal")[0].as_py()
        t, x1, f1, x2, f2 = (sig(table, c) for c in ("t", "x1", "f1", "x2", "f2"))
        assert np.all(sig(table, "k0_true") == k0)
        np.testing.assert_allclose(f2, -k0 * x2, rtol=0, atol=1e-15)
        np.testing.assert_allclose(f1, 120.0 * (0.05 * np.sin(0.518 * t) - x1), rtol=0, atol=1e-12)
        # no quantisation: positions are not on a 10 µm grid
        assert np.abs(x2 / 1e-5 - np.rint(x2 / 1e-5)).max() > 0.1
        assert abs(reference(f2, x2) - k0) < 1e-9


def test_noisy_trials_have_sensor_noise_and_true_stiffness():
    config = small()
    res = config.noise.encoder_resolution_m
    for table in iter_synth_trials(config):
        x1, x2, f2 = sig(table, "x1"), sig(table, "x2"), sig(table, "f2")
        k_true = sig(table, "k0_true")[0]
        assert k_true != table.column("k0_nominal")[0].as_py()
        # encoder quantisation: whole multiples of the resolution
        np.testing.assert_allclose(x1 / res, np.rint(x1 / res), atol=1e-6)
        np.testing.assert_allclose(x2 / res, np.rint(x2 / res), atol=1e-6)
        # force noise of the configured size around the spring force
        resid = f2 + k_true * x2
        assert 0.5 * config.noise.force_sd < resid.std() < 1.5 * config.noise.force_sd + 0.01
        # the reference fit recovers the realised stiffness, not the nominal one
        assert abs(reference(f2, x2) - k_true) / k_true < 0.01


def test_unstable_configuration_raises_naming_the_condition_and_writes_nothing(tmp_path: Path):
    out = tmp_path / "trials.parquet"
    out.write_bytes(b"good old file")
    config = small(axis={"y": {"b1": 3.0, "b2": 3.0}}, protocol={"delays_s": [0.0, 0.32]})
    with pytest.raises(InputError) as info:
        synth_file(config, out, JobContext("x"))
    text = str(info.value)
    assert "axis y" in text and "k0 = 60 N/m" in text and "delay 320 ms" in text
    assert "damping" in text and "coupling" in text and "axis.y.b1" in text
    assert out.read_bytes() == b"good old file"
    assert [p.name for p in tmp_path.iterdir()] == ["trials.parquet"]


def test_runtime_divergence_is_an_input_error_too(monkeypatch):
    # bypass the linear pre-check: the stepper's own guard must still stop it
    import dsest.ingest.synth.simulator as sim

    monkeypatch.setattr(sim, "check_stability", lambda c, s: None)
    config = small(
        duration_s=60.0,
        axis={"x": {"b1": 2.0, "b2": 2.0}},
        protocol={"axes": ["x"], "delays_s": [0.32], "repeats": 1},
    )
    with pytest.raises(InputError, match="axis x.*delay 320 ms.*left"):
        list(iter_synth_trials(config))


def test_arrow_stream_to_stdout():
    buffer = io.BytesIO()
    n = synth_file(
        small(protocol={"axes": ["x"], "delays_s": [0.0]}),
        "-",
        JobContext("x", stdout=buffer),
    )
    assert n == 2
    table = ipc.open_stream(buffer.getvalue()).read_all()
    assert table.schema.remove_metadata().equals(SYNTH_SCHEMA)
    assert table.num_rows == 8000


def test_progress_counts_trials(tmp_path: Path):
    seen = []
    synth_file(
        small(),
        tmp_path / "t.parquet",
        JobContext("x", progress=lambda done, total, label="": seen.append((done, total))),
    )
    assert seen[0] == (0, 12) and seen[-1] == (12, 12)
    assert [d for d, _ in seen] == list(range(13))


def test_emit_logs_receives_the_same_tables(tmp_path: Path, monkeypatch):
    received = []

    def emit_logs(trials, folder, log_format, seed):
        for table in trials:
            received.append(table)
        folder.mkdir(parents=True, exist_ok=True)
        manifest = folder / "manifest.csv"
        manifest.write_text(f"{log_format},{seed}\n")
        return manifest

    fake = types.ModuleType("dsest.ingest.emit")
    fake.emit_logs = emit_logs
    monkeypatch.setitem(sys.modules, "dsest.ingest.emit", fake)
    out = tmp_path / "t.parquet"
    config = small(seed=9)
    n = synth_file(config, out, JobContext("x"), logs_dir=tmp_path / "logs", log_format="mcap")
    assert n == len(received) == 12
    written = list(tableio.open_source(out).iter_trials())
    for a, b in zip(written, received, strict=True):
        assert a.select(b.column_names).cast(b.schema).equals(b)
    assert (tmp_path / "logs" / "manifest.csv").read_text() == "mcap,9\n"


def test_failing_emitter_leaves_no_trials_file(tmp_path: Path, monkeypatch):
    def emit_logs(trials, folder, log_format, seed):
        next(iter(trials))
        raise InputError("disk full", file=str(folder))

    fake = types.ModuleType("dsest.ingest.emit")
    fake.emit_logs = emit_logs
    monkeypatch.setitem(sys.modules, "dsest.ingest.emit", fake)
    with pytest.raises(InputError):
        synth_file(small(), tmp_path / "t.parquet", JobContext("x"), logs_dir=tmp_path / "logs")
    assert not (tmp_path / "t.parquet").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_paper_protocol_writes_160_valid_trials(tmp_path: Path):
    out = tmp_path / "paper.parquet"
    assert synth_file(hman(), out, JobContext("dsest ingest synth")) == 160
    source = tableio.open_source(out)
    assert source.num_row_groups == 160
    count = 0
    for table in source.iter_trials():
        schema.validate_trial(table, str(out))
        assert table.num_rows == 60000
        count += 1
    assert count == 160
    assert pq.ParquetFile(out).metadata.num_rows == 9_600_000
