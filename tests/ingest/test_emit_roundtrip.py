"""The round trip synth -> hardware-style logs -> ingest, on a 16-trial protocol.

``dsest ingest synth --emit-logs DIR --log-format F`` writes the direct trials
file and the logs (separate expert/novice files on offset, jittered clocks,
resampled to the logger's rate); ``dsest ingest F`` reads them back through
the emitted manifest and mapping. The estimates of both must agree within the
error of resampling the 1 kHz simulation at the loggers' 100-500 Hz instants.
"""

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner

from dsest.cli.main import cli
from dsest.ingest.emit import emit_logs
from tests.ingest.logdata import dyad_trials

DURATION_S = 20.0
PROTOCOL = [
    "--axes",
    "x,y",
    "--k0",
    "60,120",
    "--delays",
    "0,80ms,160ms,320ms",
    "--repeats",
    "1",
    "--duration",
    str(DURATION_S),
    "--seed",
    "11",
]
#: Largest relative difference of k_hat (logs vs direct) allowed, per trial and method.
K_REL_TOL = 0.01


def _run(args):
    result = CliRunner().invoke(cli, ["-q", *map(str, args)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="module", params=["csv", "mcap", "mat"])
def roundtrip(request, tmp_path_factory):
    fmt = request.param
    root = tmp_path_factory.mktemp(f"rt_{fmt}")
    logs = root / "logs"
    _run(
        [
            "ingest",
            "synth",
            *PROTOCOL,
            "--emit-logs",
            logs,
            "--log-format",
            fmt,
            "-o",
            root / "direct.parquet",
        ]
    )
    _run(["estimate", root / "direct.parquet", "-o", root / "direct_results.parquet"])
    _run(
        [
            "ingest",
            fmt,
            "--manifest",
            logs / "manifest.csv",
            "--mapping",
            logs / "mapping.toml",
            "-o",
            root / "logs.parquet",
        ]
    )
    _run(["estimate", root / "logs.parquet", "-o", root / "logs_results.parquet"])
    return fmt, root


def _joined(root, name="logs_results.parquet"):
    direct = pl.read_parquet(root / "direct_results.parquet")
    logged = pl.read_parquet(root / name)
    return direct.join(logged, on=["trial_id", "method"], suffix="_log")


def test_emitted_files_manifest_and_clocks(roundtrip):
    fmt, root = roundtrip
    manifest = pl.read_csv(root / "logs" / "manifest.csv")
    assert manifest.height == 16
    assert manifest.columns == [
        "trial_id",
        "expert",
        "novice",
        "axis",
        "delay_s",
        "k0_nominal",
        "repeat",
        "novice_offset_s",
    ]
    assert sorted(manifest["delay_s"].unique()) == [0.0, 0.08, 0.16, 0.32]
    assert manifest["novice_offset_s"].abs().min() > 0  # each robot on its own clock
    for name in manifest["expert"].to_list() + manifest["novice"].to_list():
        assert (root / "logs" / name).stat().st_size > 0
        assert name.endswith("." + fmt)


def test_logged_trials_are_resampled_at_the_logger_rate(roundtrip):
    fmt, root = roundtrip
    trials = pl.read_parquet(root / "logs.parquet")
    rate = {"csv": 200.0, "mcap": 100.0, "mat": 500.0}[fmt]
    per = trials.group_by("trial_id").agg(
        pl.col("t").diff().median().alias("dt"), pl.col("t").max().alias("end"), pl.len()
    )
    assert per.height == 16
    assert np.allclose(per["dt"].to_numpy(), 1 / rate, rtol=0.02)
    assert (per["end"] > DURATION_S - 0.1).all()
    assert trials["delay_s"].to_list() == trials["delay_nominal_s"].to_list()


def test_estimates_match_the_direct_output(roundtrip):
    fmt, root = roundtrip
    j = _joined(root)
    assert j.height == 48
    rel = (j["k_hat_log"] / j["k_hat"] - 1).abs()
    assert rel.max() < K_REL_TOL, j.filter(rel == rel.max())
    ref = (j["k_ref_log"] / j["k_ref"] - 1).abs()
    assert ref.max() < K_REL_TOL
    # and the paper's effect survives the trip: NWLS beats naive at 320 ms on the logs too
    at320 = j.filter(pl.col("delay_s") == 0.32)
    med = at320.group_by("method").agg(pl.col("ape_pct_log").median())
    by = dict(zip(med["method"], med["ape_pct_log"], strict=True))
    assert by["nwls"] < by["naive"]


def test_delay_auto_recovers_delta_within_one_sample(roundtrip):
    fmt, root = roundtrip
    logs = root / "logs"
    out = root / "auto.parquet"
    _run(
        [
            "ingest",
            fmt,
            "--manifest",
            logs / "manifest.csv",
            "--mapping",
            logs / "mapping.toml",
            "--delay",
            "auto",
            "-o",
            out,
        ]
    )
    per = (
        pl.read_parquet(out)
        .group_by("trial_id")
        .agg(
            pl.col("delay_s").first(),
            pl.col("delay_nominal_s").first(),
            pl.col("t").diff().median().alias("dt"),
        )
    )
    err = ((per["delay_s"] - per["delay_nominal_s"]).abs() / per["dt"]).to_numpy()
    assert sorted(per["delay_nominal_s"].unique()) == [0.0, 0.08, 0.16, 0.32]
    assert err.max() < 1.0, per
    assert err.max() < 0.1  # in fact far better than one sample


def test_derived_x2_hat_uses_the_clock_offsets(roundtrip, tmp_path):
    """Without the logged x2_hat, alignment shifts the novice's x2 by delta: this only
    matches if each trial's novice clock offset from the manifest is applied."""
    fmt, root = roundtrip
    logs = root / "logs"
    text = (logs / "mapping.toml").read_text()
    mapping = tmp_path / "derived.toml"
    mapping.write_text(
        "\n".join(line for line in text.splitlines() if not line.startswith("x2_hat"))
    )
    manifest = pl.read_csv(logs / "manifest.csv").with_columns(
        (pl.lit(str(logs) + "/") + pl.col("expert")).alias("expert"),
        (pl.lit(str(logs) + "/") + pl.col("novice")).alias("novice"),
    )
    manifest.write_csv(tmp_path / "manifest.csv")
    _run(
        [
            "ingest",
            fmt,
            "--manifest",
            tmp_path / "manifest.csv",
            "--mapping",
            mapping,
            "-o",
            tmp_path / "derived.parquet",
        ]
    )
    _run(["estimate", tmp_path / "derived.parquet", "-o", root / "derived_results.parquet"])
    j = _joined(root, "derived_results.parquet")
    assert (j["k_hat_log"] / j["k_hat"] - 1).abs().max() < K_REL_TOL
    # without the offsets the novice's clock is hundreds of seconds off the expert's
    manifest.drop("novice_offset_s").write_csv(tmp_path / "no_offsets.csv")
    result = CliRunner().invoke(
        cli,
        [
            "-q",
            "ingest",
            fmt,
            "--manifest",
            str(tmp_path / "no_offsets.csv"),
            "--mapping",
            str(mapping),
            "-o",
            str(tmp_path / "wrong.parquet"),
        ],
    )
    assert result.exit_code == 3, result.output
    assert "check the clock offsets" in result.output and "trial '" in result.output
    assert not (tmp_path / "wrong.parquet").exists()


def test_emit_is_deterministic_per_trial(tmp_path):
    trials = dyad_trials([("x", 60.0, 0.08), ("y", 120.0, 0.16)], duration_s=3.0)
    a = emit_logs(trials, tmp_path / "a", "csv", seed=5)
    b = emit_logs(trials[1:], tmp_path / "b", "csv", seed=5)
    c = emit_logs(trials, tmp_path / "c", "csv", seed=6)
    name = "y-k120-d160-r01_expert.csv"
    assert (a.parent / name).read_bytes() == (b.parent / name).read_bytes()
    assert (a.parent / name).read_bytes() != (c.parent / name).read_bytes()
    assert a.name == "manifest.csv" and (a.parent / "mapping.toml").is_file()
