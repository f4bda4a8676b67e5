"""Mapping keys v1, v2, a2 (logged derivatives), units = linear | rotary and select (#24)."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest import provenance
from dsest.cli.main import cli
from dsest.errors import InputError
from dsest.ingest import schema, units
from dsest.ingest.mapping import load_mapping

MAPPING = """
{top}
[[source]]
role = "expert"
format = "csv"
time = {{ column = "time_ms", unit = "ms" }}
x1 = {{ column = "pos_mm", scale = 0.001 }}
f1 = {{ column = "force_N" }}
v1 = {{ column = "vel_mm_s", scale = 0.001 }}

[[source]]
role = "novice"
format = "csv"
time = {{ column = "time_ms", unit = "ms" }}
x2 = {{ column = "pos_mm", scale = 0.001 }}
f2 = {{ column = "force_N" }}
v2 = {{ column = "vel_mm_s", scale = 0.001 }}
a2 = {{ column = "acc", scale = 1.0 }}
"""


def _mapping(tmp_path, top="", body=MAPPING):
    path = tmp_path / "map.toml"
    path.write_text(body.format(top=top))
    return path


def _logs(tmp_path, n=2000, rate=1000.0):
    t_ms = np.arange(n) * 1000.0 / rate
    w = 2 * np.pi * 0.5
    x = 20.0 * np.sin(w * t_ms / 1000.0)  # mm
    v = 20.0 * w * np.cos(w * t_ms / 1000.0)  # mm/s
    a = -0.02 * w * w * np.sin(w * t_ms / 1000.0)  # m/s²
    pl.DataFrame({"time_ms": t_ms, "pos_mm": x, "force_N": 0.1 * x, "vel_mm_s": v}).write_csv(
        tmp_path / "expert.csv"
    )
    pl.DataFrame(
        {"time_ms": t_ms, "pos_mm": x, "force_N": -0.06 * x, "vel_mm_s": v, "acc": a}
    ).write_csv(tmp_path / "novice.csv")
    return t_ms / 1000.0, v / 1000.0, a


def _ingest(tmp_path, mapping, *extra):
    out = tmp_path / "trials.parquet"
    args = ["-q", "ingest", "csv", str(tmp_path / "expert.csv"), str(tmp_path / "novice.csv")]
    args += ["--mapping", str(mapping), "--axis", "x", "--delay", "0", "-o", str(out), *extra]
    result = CliRunner().invoke(cli, args)
    return result, out


def test_derivative_keys_parse_by_role(tmp_path):
    mapping = load_mapping(_mapping(tmp_path))
    assert mapping.has("v1") and mapping.has("v2") and mapping.has("a2")
    assert mapping.channel_source("v1").role == "expert"
    assert mapping.channel_source("v2").channels["v2"].scale == 0.001
    assert mapping.units == "linear" and mapping.select is None


def test_a_novice_derivative_in_the_expert_source_is_refused(tmp_path):
    body = MAPPING.replace(
        'v1 = {{ column = "vel_mm_s", scale = 0.001 }}', 'v2 = {{ column = "v" }}'
    )
    body = body.replace('v2 = {{ column = "vel_mm_s", scale = 0.001 }}\n', "")
    with pytest.raises(InputError, match=r"source 'expert'.v2: v2 is a novice channel"):
        load_mapping(_mapping(tmp_path, body=body))


def test_units_and_select_are_read_and_checked(tmp_path):
    mapping = load_mapping(_mapping(tmp_path, 'units = "rotary"\nselect = "x2 > 0"'))
    assert (mapping.units, mapping.select) == ("rotary", "x2 > 0")
    with pytest.raises(InputError, match=r"mapping key units: is 'angular'; expected one of"):
        load_mapping(_mapping(tmp_path, 'units = "angular"'))
    with pytest.raises(InputError, match=r"mapping key sellect: unknown key"):
        load_mapping(_mapping(tmp_path, 'sellect = "x2 > 0"'))


def test_an_integer_velocity_needs_a_scale(tmp_path):
    mapping = load_mapping(_mapping(tmp_path, body=MAPPING.replace(", scale = 1.0", "")))
    problem = mapping.channel_source("a2").channels["a2"].integer_problem()
    assert problem is not None and "metres per second²" in problem and "a2" in problem


def test_logged_derivatives_become_trials_columns_in_si(tmp_path):
    t, v, a = _logs(tmp_path)
    result, out = _ingest(tmp_path, _mapping(tmp_path))
    assert result.exit_code == 0, result.output
    table = pq.read_table(out)
    for name in ("v1", "v2", "a2"):
        assert name in table.column_names
        assert table.schema.field(name).type == schema.EXTRAS_BY_NAME[name].type
    got = table.column("v2").to_numpy()
    np.testing.assert_allclose(got, np.interp(table.column("t").to_numpy(), t - t[0], v), atol=1e-9)
    np.testing.assert_allclose(table.column("a2").to_numpy()[:5], a[:5], atol=1e-9)
    assert "select" not in table.column_names
    prov = provenance.decode(table.schema.metadata)
    assert units.unit_system(prov) == "linear"
    assert schema.trial_selection(table) is None


def test_without_derivative_keys_there_are_no_derivative_columns(tmp_path):
    _logs(tmp_path)
    body = "\n".join(line for line in MAPPING.splitlines() if line[:2] not in ("v1", "v2", "a2"))
    result, out = _ingest(tmp_path, _mapping(tmp_path, body=body))
    assert result.exit_code == 0, result.output
    names = pq.read_table(out).column_names
    assert not {"v1", "v2", "a2", "select"} & set(names)


def test_rotary_units_are_in_the_provenance_and_in_results(tmp_path):
    _logs(tmp_path)
    result, out = _ingest(tmp_path, _mapping(tmp_path, 'units = "rotary"'))
    assert result.exit_code == 0, result.output
    prov = provenance.decode(pq.read_table(out).schema.metadata)
    assert prov["steps"][-1]["config"][units.UNITS_KEY] == "rotary"
    assert units.unit_system(prov) == "rotary"
    res = tmp_path / "results.parquet"
    done = CliRunner().invoke(cli, ["-q", "estimate", str(out), "-o", str(res)])
    assert done.exit_code == 0, done.output
    assert units.unit_system(provenance.decode(pq.read_table(res).schema.metadata)) == "rotary"
    info = CliRunner().invoke(cli, ["info", "--json", str(out), str(res)])
    assert info.exit_code == 0, info.output
    files = json.loads(info.output)["files"]
    shown = [{c["name"]: c["unit"] for c in f["columns"]} for f in files]
    assert (shown[0]["x2"], shown[0]["f2"]) == ("rad", "N·m")
    assert shown[1]["k_hat"] == "N·m/rad"


def test_a_mapping_select_is_stored_per_trial(tmp_path):
    _logs(tmp_path)
    result, out = _ingest(tmp_path, _mapping(tmp_path, 'select = "abs(f2) > 0.05 N"'))
    assert result.exit_code == 0, result.output
    table = pq.read_table(out)
    assert schema.trial_selection(table) == "abs(f2) > 0.05 N"


def test_a_bad_select_exits_2_naming_key_and_position(tmp_path):
    _logs(tmp_path)
    result, out = _ingest(tmp_path, _mapping(tmp_path, 'select = "x2 > 3 deg"'))
    assert result.exit_code == 2, result.output
    assert "select" in result.output and "position" in result.output
    assert "map.toml" in result.output
    assert not out.exists()


def test_a_manifest_select_overrides_the_mapping_and_is_checked(tmp_path):
    _logs(tmp_path)
    mapping = _mapping(tmp_path, 'select = "x2 > 0"')
    rows = "trial_id,expert,novice,axis,delay_s,select\n"
    rows += "a,expert.csv,novice.csv,x,0,x2 < 0\nb,expert.csv,novice.csv,x,0,\n"
    manifest = tmp_path / "manifest.csv"
    manifest.write_text(rows)
    out = tmp_path / "trials.parquet"
    args = ["-q", "ingest", "csv", "--manifest", str(manifest), "--mapping", str(mapping)]
    result = CliRunner().invoke(cli, [*args, "-o", str(out)])
    assert result.exit_code == 0, result.output
    table = pq.read_table(out)
    by_trial = {
        tid: schema.trial_selection(table.filter(pc.equal(table.column("trial_id"), tid)))
        for tid in ("a", "b")
    }
    assert by_trial == {"a": "x2 < 0", "b": "x2 > 0"}
    manifest.write_text(
        "trial_id,expert,novice,axis,delay_s,select\na,expert.csv,novice.csv,x,0,x2 >\n"
    )
    bad = CliRunner().invoke(cli, [*args, "-o", str(tmp_path / "bad.parquet")])
    assert bad.exit_code == 2, bad.output
    assert "select" in bad.output and "'a'" in bad.output and "position" in bad.output


def test_units_of_each_system():
    linear, rotary = schema.units_of("linear"), schema.units_of("rotary")
    assert (linear["x2"], linear["f2"], linear["k"], linear["b"]) == ("m", "N", "N/m", "N·s/m")
    assert (rotary["x2"], rotary["f2"], rotary["k"], rotary["b"]) == (
        "rad",
        "N·m",
        "N·m/rad",
        "N·m·s/rad",
    )
    assert (rotary["v2"], rotary["a2"], rotary["t"]) == ("rad/s", "rad/s²", "s")
    assert set(linear) == set(rotary)
    with pytest.raises(ValueError, match="unknown unit system"):
        schema.units_of("angular")


def test_unit_system_reads_the_latest_step():
    assert schema.unit_system is units.unit_system  # the schema module gives it too
    assert units.unit_system(None) == "linear"
    prov = {"steps": [{"config": {"units": "rotary"}}, {"config": {"model": "kb"}}]}
    assert units.unit_system(prov) == "rotary"
    assert units.unit_system(json.loads(json.dumps({"steps": "x"}))) == "linear"
