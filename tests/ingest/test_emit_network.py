"""Network trials through hardware-style logs and back: synth -> logs -> ingest.

The simulator's packet network (jitter, loss, newest-kept packets, the echo and
shift observers) is logged as a packet-based controller does: at every expert row
the packet it holds, with its send stamp (novice clock) and, for the echo
observer, the echo copy with its stamp (expert clock). Read back through the
emitted manifests and mappings, the trials must be the simulator's again: the
same observer, the realised delays of the packets, and the estimates.
"""

import tomllib

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner

from dsest.cli.main import cli
from dsest.errors import ConfigError
from dsest.ingest.emit import emit_logs
from dsest.ingest.synth import config as synth_config
from dsest.ingest.synth.preset import hman
from dsest.jobs.context import JobContext
from dsest.jobs.synth import synth_file

#: k_hat of the logs vs the simulator's trials (the 1 kHz simulation resampled at the
#: loggers' 100-500 Hz rows, as in the constant-delay round trip).
K_REL_TOL = 0.01
LOG_PERIOD_S = {"csv": 0.005, "mcap": 0.01, "mat": 0.002}


def _config(duration_s=20.0, delays=(0.08, 0.32), jitter=(0.0, 0.01), **network):
    return synth_config.validate(
        synth_config.merge(
            hman(),
            {
                "duration_s": duration_s,
                "seed": 8,
                "protocol": {"axes": ["x"], "k0": [60.0], "delays_s": list(delays), "repeats": 1},
                "network": {
                    "jitter_sd_s": list(jitter),
                    "loss_rate": [0.05],
                    "observers": ["echo", "shift"],
                    **network,
                },
            },
        )
    )


def _run(args):
    result = CliRunner().invoke(cli, ["-q", *map(str, args)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result


def _roundtrip(root, fmt, config):
    logs = root / "logs"
    synth_file(config, root / "direct.parquet", JobContext("test"), logs_dir=logs, log_format=fmt)
    for suffix in ("", "_shift"):
        _run(
            [
                "ingest",
                fmt,
                "--manifest",
                logs / f"manifest{suffix}.csv",
                "--mapping",
                logs / f"mapping{suffix}.toml",
                "-o",
                root / f"logs{suffix}.parquet",
            ]
        )
    direct = pl.read_parquet(root / "direct.parquet")
    logged = pl.concat(
        [pl.read_parquet(root / "logs.parquet"), pl.read_parquet(root / "logs_shift.parquet")],
        how="diagonal_relaxed",
    )
    return direct, logged


def _k_hat(root, name):
    _run(["estimate", root / f"{name}.parquet", "-o", root / f"{name}_results.parquet"])
    return pl.read_parquet(root / f"{name}_results.parquet")


@pytest.fixture(scope="module")
def csv_trip(tmp_path_factory):
    root = tmp_path_factory.mktemp("net_csv")
    return root, *_roundtrip(root, "csv", _config())


def test_one_manifest_and_mapping_per_observer(csv_trip):
    root, direct, _ = csv_trip
    logs = root / "logs"
    echo = pl.read_csv(logs / "manifest.csv")
    shift = pl.read_csv(logs / "manifest_shift.csv")
    ids = sorted(direct["trial_id"].unique().to_list())
    assert len(ids) == 8
    assert sorted(echo["trial_id"]) == [i for i in ids if i.endswith("-echo")]
    assert sorted(shift["trial_id"]) == [i for i in ids if i.endswith("-shift")]
    sources = {
        name: {s["name"]: s for s in tomllib.loads((logs / name).read_text())["source"]}
        for name in ("mapping.toml", "mapping_shift.toml")
    }
    assert {"x2_hat", "x2_hat_sent", "x1_tilde", "x1_tilde_sent"} <= set(
        sources["mapping.toml"]["expert"]
    )
    assert "x2_hat_sent" in sources["mapping_shift.toml"]["expert"]
    assert "x1_tilde" not in sources["mapping_shift.toml"]["expert"]
    assert "x1_tilde_sent" not in sources["mapping_shift.toml"]["expert"]
    header = (logs / echo["expert"][0]).read_text().splitlines()[0].split(",")
    assert header == [
        "time_ms",
        "pos_x_mm",
        "force_x_N",
        "remote_pos_x_mm",
        "remote_sent_ms",
        "echo_pos_x_mm",
        "echo_sent_ms",
    ]


def test_the_observer_and_the_packet_delays_come_back(csv_trip):
    _, direct, logged = csv_trip

    def per(df):
        return (
            df.group_by("trial_id")
            .agg(
                pl.col("observer").first(),
                pl.col("delay_s").first(),
                pl.col("delay_x2_hat_s").mean().alias("age2"),
                pl.col("delay_x1_tilde_s").mean().alias("age1"),
                pl.col("delay_x1_tilde_s").std().alias("age1_sd"),
            )
            .sort("trial_id")
        )

    a, b = per(direct), per(logged)
    assert a["trial_id"].to_list() == b["trial_id"].to_list()
    assert a["observer"].to_list() == b["observer"].to_list()
    assert b["observer"].to_list() == [i.rsplit("-", 1)[1] for i in b["trial_id"]]
    shift = b.filter(pl.col("observer") == "shift")
    assert np.allclose(shift["age1"], 2 * shift["delay_s"]) and shift["age1_sd"].max() < 1e-12
    echo = b.filter((pl.col("observer") == "echo") & pl.col("trial_id").str.contains("j010"))
    assert echo["age1_sd"].min() > 1e-3  # the echo's round trips vary with the jitter


def _ages_match(direct, logged, trial_id, period_s):
    """The realised delays of a re-ingested trial, at its grid times, are the simulator's
    of the 1 kHz sample the packet was held at plus the time since (a logger's row holds
    the latest packet): checked on average and in the median, not per sample, since the
    stamps are interpolated from the irregular rows (``period_s`` apart) onto the grid
    across their jumps."""
    a = direct.filter(pl.col("trial_id") == trial_id)
    b = logged.filter(pl.col("trial_id") == trial_id)
    ta, tb = a["t"].to_numpy(), b["t"].to_numpy()
    i = np.floor(tb * 1000 + 1e-9).astype(int)
    for column in ("delay_x2_hat_s", "delay_x1_tilde_s"):
        expected = a[column].to_numpy()[i] + (tb - ta[i])
        known = ~np.isnan(expected)  # (the simulator has none before the first packet)
        diff = b[column].to_numpy()[known] - expected[known]
        assert known.mean() > 0.95
        assert abs(diff.mean()) < 5e-4, (trial_id, column, diff.mean())
        assert np.median(np.abs(diff)) < period_s / 2, (trial_id, column)


def test_the_realised_delays_are_the_packets(csv_trip):
    _, direct, logged = csv_trip
    echo = sorted(i for i in logged["trial_id"].unique() if i.endswith("-echo"))
    assert len(echo) == 4
    for trial_id in echo:
        _ages_match(direct, logged, trial_id, LOG_PERIOD_S["csv"])


def test_estimates_match_the_simulated_trials(csv_trip):
    root, _, _ = csv_trip
    direct = _k_hat(root, "direct")
    logged = pl.concat([_k_hat(root, "logs"), _k_hat(root, "logs_shift")])
    j = direct.join(logged, on=["trial_id", "method"], suffix="_log")
    assert j.height == 24
    rel = (j["k_hat_log"] / j["k_hat"] - 1).abs()
    assert rel.max() < K_REL_TOL, j.filter(rel == rel.max())
    # the echo and shift trials of a jittery network differ, and the logs keep the difference
    jit = j.filter(pl.col("trial_id").str.contains("d320-j010") & (pl.col("method") == "ols"))
    by = dict(zip(jit["trial_id"], zip(jit["k_hat"], jit["k_hat_log"], strict=True), strict=True))
    (echo, echo_log), (shift, shift_log) = (by[i] for i in sorted(by))
    assert abs(echo - shift) > 5 * max(abs(echo_log - echo), abs(shift_log - shift))


def test_a_receiver_that_keeps_the_last_arrival_gets_non_monotonic_stamps(tmp_path):
    config = _config(duration_s=10.0, delays=(0.08,), jitter=(0.01,), out_of_order="arrival")
    direct, logged = _roundtrip(tmp_path, "csv", config)
    text = (tmp_path / "logs" / "mapping.toml").read_text()
    assert text.count("monotonic = false") == 2
    assert sorted(logged["trial_id"].unique()) == sorted(direct["trial_id"].unique())


@pytest.mark.parametrize("fmt", ["mcap", "mat"])
def test_mcap_and_mat_logs_round_trip(tmp_path, fmt):
    config = _config(duration_s=12.0, delays=(0.16,), jitter=(0.01,))
    direct, logged = _roundtrip(tmp_path, fmt, config)
    assert sorted(logged["observer"].unique()) == ["echo", "shift"]
    dt = logged.group_by("trial_id").agg(pl.col("t").diff().median())["t"].to_numpy()
    assert np.allclose(dt, LOG_PERIOD_S[fmt], rtol=0.02)
    _ages_match(direct, logged, "x-k060-d160-j010-l05-r00-echo", LOG_PERIOD_S[fmt])
    j = _k_hat(tmp_path, "direct").join(
        pl.concat([_k_hat(tmp_path, "logs"), _k_hat(tmp_path, "logs_shift")]),
        on=["trial_id", "method"],
        suffix="_log",
    )
    assert j.height == 6
    assert (j["k_hat_log"] / j["k_hat"] - 1).abs().max() < K_REL_TOL


@pytest.mark.parametrize("ppm", [float("nan"), 2e4])
def test_a_bad_clock_drift_for_the_logs_names_the_parameter(tmp_path, ppm):
    with pytest.raises(ConfigError) as err:
        emit_logs([], tmp_path / "logs", "csv", 0, novice_drift_ppm=ppm)
    assert err.value.key == "novice_drift_ppm" and not (tmp_path / "logs").exists()
