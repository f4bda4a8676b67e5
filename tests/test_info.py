"""dsest.info: kinds told by columns, counts, conditions, units from the schema modules,
the provenance chain, and the text and JSON renderings."""

import hashlib
import io
import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dsest import provenance, tableio
from dsest.estimators import schema as results_schema
from dsest.estimators import tracks_schema
from dsest.ingest import schema as trials_schema
from dsest.jobs import info
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from tests.builders import trial, write_trials

SYNTH_STEP = provenance.step(
    "ingest synth",
    "dsest ingest synth --seed 7 -o trials.parquet",
    {
        "seed": 7,
        "preset": "h-man",
        "ideal": False,
        "jobs": 2,
        "duration_s": 1.5,
        "sample_rate_hz": 1000.0,
        "protocol": {
            "axes": ["x", "y"],
            "k0": [60.0, 120.0],
            "delays_s": [0.0, 0.08],
            "repeats": 2,
        },
        "network": {"enabled": False, "loss_rate": [0.0]},
        "noise": {"force_sd": 0.1 + 0.2},
        "solver": {"max_step_s": float("inf")},
    },
)

CONDITIONS = [("x", 60.0, 0.0), ("x", 60.0, 0.0), ("x", 60.0, 0.08), ("y", 120.0, 0.0)]


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def trials_file(tmp_path):
    tables = [
        trial(f"t{i}", axis=a, k0=k, delay_s=d, repeat=i, n=300)
        for i, (a, k, d) in enumerate(CONDITIONS)
    ]
    return write_trials(tmp_path / "trials.parquet", tables, steps=[SYNTH_STEP])


@pytest.fixture
def results_file(trials_file, tmp_path):
    out = tmp_path / "results.parquet"
    estimate_file(
        trials_file,
        out,
        EstimateConfig(),
        JobContext("dsest estimate trials.parquet -o r"),
    )
    return out


def describe(path) -> info.FileInfo:
    with tableio.open_source(path) as source:
        return info.describe(source)


def test_kind_is_told_by_columns():
    assert info.kind_of(trials_schema.NAMES) == ("trials", [])
    assert info.kind_of(results_schema.RESULT_NAMES) == ("results", [])
    assert info.kind_of(tracks_schema.TRACK_NAMES) == ("tracks", [])
    assert info.kind_of([*trials_schema.NAMES, "k0_true", "my_extra"]) == ("trials", [])


def test_results_without_newer_diagnostics_is_still_results():
    core = [*results_schema.KEY_COLUMNS, "method", "k_hat", "k_ref", "ape_pct", "n"]
    kind, notes = info.kind_of(core)
    assert kind == "results"
    extra = [c for c in results_schema.RESULT_NAMES if c not in core]
    assert (notes == []) == (extra == []) and all(c in notes[0] for c in extra)


def test_unknown_kind_names_the_closest_and_what_it_misses():
    kind, notes = info.kind_of(
        ["trial_id", "axis", "delay_s", "k0_nominal", "repeat", "t", "x1", "f1", "x2_hat"]
    )
    assert kind == "unknown" and "closest kind, trials" in notes[0]
    assert notes[0].endswith("x1_tilde, x2, f2")
    kind, notes = info.kind_of(["a", "b"])
    assert kind == "unknown" and "none of their columns" in notes[0]


def test_units_come_from_the_schema_modules():
    units = info.units_of("trials")
    for col in (*trials_schema.TRIALS_COLUMNS, *trials_schema.EXTRA_COLUMNS):
        assert units[col.name] == col.unit
    tracks = info.units_of("tracks")
    assert all(tracks[k] == v for k, v in tracks_schema.UNITS.items())
    results = info.units_of("results")
    assert results["delay_s"] == "s" and results["k0_nominal"] == "N/m"
    assert results["k_hat"] == "N/m" and results["ape_pct"] == "%"
    assert all(results[k] == v for k, v in results_schema.UNITS.items())


def test_damping_columns_of_kb_results_are_known_with_their_units():
    cols = {c.name: c for c in info.columns_of(results_schema.RESULTS_SCHEMA_KB, "results")}
    assert cols["b_hat"].known and cols["b_hat"].unit == "N·s/m"
    assert cols["b_ci_high"].known and cols["k_hat"].known
    assert info.kind_of(results_schema.RESULTS_SCHEMA.names) == ("results", [])  # k-only: no note
    extra = results_schema.RESULTS_SCHEMA.append(pa.field("b_whatever", pa.float64()))
    assert not {c.name: c for c in info.columns_of(extra, "results")}["b_whatever"].known


def test_trials_file(trials_file):
    got = describe(trials_file)
    assert (got.kind, got.format) == ("trials", "parquet")
    assert got.rows == 4 * 300 and got.trials == 4 and got.row_groups == 4
    assert got.sha256 == sha(trials_file)
    assert [(c.axis, c.k0_nominal, c.delay_s, c.trials) for c in got.conditions] == [
        ("x", 60.0, 0.0, 2),
        ("x", 60.0, 0.08, 1),
        ("y", 120.0, 0.0, 1),
    ]
    cols = {c.name: c for c in got.columns}
    assert list(cols) == pq.ParquetFile(trials_file).schema_arrow.names
    assert cols["x1"].unit == "m" and cols["f1"].unit == "N" and cols["t"].unit == "s"
    assert cols["trial_id"].type == "string"  # read as a dictionary, shown as its values
    assert cols["x2"].nullable and not cols["x1"].nullable
    assert cols["x1"].meaning == trials_schema.BY_NAME["x1"].meaning and cols["x1"].known
    assert got.methods == [] and got.provenance_schema == "trials"
    assert [s.step for s in got.steps] == ["ingest synth"] and got.notes == []


def test_results_file_shows_the_chain_back_to_the_seed(trials_file, results_file):
    got = describe(results_file)
    assert got.kind == "results" and got.trials == 4 and got.rows == 12
    assert got.methods == ["naive", "ols", "nwls"]
    assert sum(c.trials for c in got.conditions) == 4
    synth, est = got.steps
    assert synth.step == "ingest synth" and synth.config["seed"] == 7
    assert list(synth.key_settings)[0] == "seed"
    assert est.step == "estimate" and est.command.startswith("dsest estimate")
    assert est.inputs == [{"path": str(trials_file), "sha256": sha(trials_file)}]
    assert est.key_settings == {"methods": ["naive", "ols", "nwls"], "eps_m": 1e-4}
    assert {c.name: c.unit for c in got.columns}["k0_nominal"] == "N/m"


def test_stream_gives_the_same_description(results_file):
    with tableio.open_source(results_file) as source:
        table = source.read_all()
        meta = source.metadata
    buffer = io.BytesIO()
    with tableio.TableSink("-", table.schema, meta, stdout=buffer) as sink:
        sink.write(table)
    data = buffer.getvalue()
    with tableio.open_source("-", stdin=io.BytesIO(data)) as source:
        got = info.describe(source)
    ref = describe(results_file)
    assert got.format == "arrow_stream" and got.row_groups is None
    assert got.sha256 == hashlib.sha256(data).hexdigest()
    assert (got.kind, got.rows, got.trials, got.conditions, got.steps) == (
        ref.kind,
        ref.rows,
        ref.trials,
        ref.conditions,
        ref.steps,
    )


def test_key_settings():
    synth = info.key_settings("ingest synth", SYNTH_STEP["config"])
    assert list(synth)[:2] == ["seed", "preset"]
    assert synth["protocol.k0"] == [60.0, 120.0] and synth["network.enabled"] is False
    assert "jobs" not in synth and "noise.force_sd" not in synth
    other = info.key_settings(
        "ingest csv",
        {"jobs": 2, "max_gap_s": 0.1, "seed": 3, "mapping": {"a": 1}, "trials": [{"id": 1}]},
    )
    assert other == {"seed": 3, "max_gap_s": 0.1}


def test_no_or_bad_provenance_is_a_note_not_an_error(tmp_path):
    table = trial("t0", n=50)
    plain = tmp_path / "plain.parquet"
    pq.write_table(table, plain)
    got = describe(plain)
    assert got.kind == "trials" and got.steps == [] and "no provenance" in got.notes[0]
    bad = tmp_path / "bad.parquet"
    pq.write_table(table.replace_schema_metadata({b"dsest": b"{not json"}), bad)
    assert "not a JSON object" in describe(bad).notes[0]
    odd = tmp_path / "odd.parquet"
    doc = {"schema": "results", "steps": [{"step": "estimate"}, "junk"]}
    pq.write_table(table.replace_schema_metadata({b"dsest": json.dumps(doc).encode()}), odd)
    got = describe(odd)
    assert [s.step for s in got.steps] == ["estimate"] and got.steps[0].inputs == []
    assert any("step 2" in n for n in got.notes)
    assert any("calls it a results file" in n for n in got.notes)


def test_table_without_trial_ids(tmp_path):
    path = tmp_path / "other.parquet"
    pq.write_table(pa.table({"a": [1, 2, 3]}), path)
    got = describe(path)
    assert got.kind == "unknown" and got.rows == 3 and got.trials is None
    assert got.conditions == [] and not got.columns[0].known


def test_text(results_file):
    got = describe(results_file)
    text = info.format_text(got)
    assert text.splitlines()[0] == f"{results_file}: results, Parquet"
    assert "12 rows, 4 trials, 1 row group" in text
    assert "axis  k0_nominal (N/m)  delay_s (s)  trials" in text
    assert "1. ingest synth" in text and "2. estimate" in text
    assert "seed 7" in text and "dsest ingest synth --seed 7" in text
    assert f"sha256 {got.steps[1].inputs[0]['sha256']}" in text
    assert "noise.force_sd" not in text
    assert max(len(line) for line in text.splitlines() if "sha256" not in line) <= 100
    full = info.format_text(got, verbose=1)
    assert "noise.force_sd = 0.30000000000000004" in full  # exactly what the file holds
    assert "protocol.delays_s = [0, 0.08]" in full and "jobs = 2" in full


def test_json_is_strict_and_complete(results_file, tmp_path):
    plain = tmp_path / "p.parquet"
    pq.write_table(pa.table({"trial_id": ["a"], "k0_nominal": [float("nan")]}), plain)
    doc = info.to_json([describe(results_file), describe(plain)])
    back = json.loads(json.dumps(doc, allow_nan=False))
    first = back["files"][0]
    assert first["kind"] == "results" and first["steps"][0]["config"]["seed"] == 7
    assert first["steps"][0]["config"]["noise"]["force_sd"] == 0.1 + 0.2
    assert first["steps"][0]["config"]["solver"]["max_step_s"] == "inf"
    assert back["files"][1]["conditions"][0]["k0_nominal"] is None
