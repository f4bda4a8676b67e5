"""``dsest ingest csv|mat --drift``: a 200 ppm fast novice clock, corrected.

Each case emits the same trials twice, once with the novice's logger clock
200 ppm fast and once without (the drift-free twin), ingests both and compares:
the estimated drift within 5 ppm of 200, the estimates k_hat within 0.5 % of the
twin's. Two paths:

- cross-correlation (no packet stamps): trials of an independent dyad
  simulation (tests.ingest.logdata), logged CSV at 200 Hz with x2_hat, ingested
  with ``--delay auto``: uncorrected, the drift biases the estimated delay (by
  ρ T / 2) and so the shifted observer x1(t - 2δ);
- packet stamps: network trials of the simulator (5 % loss: held packets),
  logged with their stamps and echo: uncorrected, the drift bends the realised
  delays (and, at 500 Hz, makes packets arrive before they were sent).
"""

import re
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest import provenance
from dsest.cli.main import cli
from dsest.ingest.emit import emit_logs
from dsest.ingest.synth import config as synth_config
from dsest.ingest.synth.preset import hman
from dsest.jobs.context import JobContext
from dsest.jobs.synth import synth_file
from tests.ingest.logdata import dyad_trials

PPM = 200.0
K_REL = 0.005  # k_hat of the corrected trials vs the drift-free twin
PPM_ABS = 5.0  # the estimated drift vs the applied one


def _invoke(args):
    return CliRunner().invoke(cli, ["-q", *map(str, args)], catch_exceptions=False)


def _ok(args):
    result = _invoke(args)
    assert result.exit_code == 0, result.output
    return result


def _ingest(
    fmt, logs: Path, out: Path, *options, mapping="mapping.toml", manifest="manifest.csv"
) -> pl.DataFrame:
    _ok(
        [
            "ingest",
            fmt,
            "--manifest",
            logs / manifest,
            "--mapping",
            logs / mapping,
            *options,
            "-o",
            out,
        ]
    )
    return pl.read_parquet(out)


def _k_hat(trials: Path) -> pl.DataFrame:
    results = trials.with_name(trials.stem + "_results.parquet")
    _ok(["estimate", trials, "-o", results])
    return pl.read_parquet(results).select("trial_id", "method", "k_hat")


def _k_rel(a: Path, b: Path) -> float:
    j = _k_hat(a).join(_k_hat(b), on=["trial_id", "method"], suffix="_b")
    assert j.height > 0
    return float((j["k_hat_b"] / j["k_hat"] - 1).abs().max())


def _per_trial(df: pl.DataFrame, *columns) -> pl.DataFrame:
    return df.group_by("trial_id").agg(*(pl.col(c).first() for c in columns)).sort("trial_id")


# -- cross-correlation path -----------------------------------------------------------------


@pytest.fixture(scope="module")
def xcorr(tmp_path_factory):
    root = tmp_path_factory.mktemp("drift_xcorr")
    trials = dyad_trials(
        [("x", 60.0, 0.08), ("x", 120.0, 0.16), ("y", 60.0, 0.32), ("y", 120.0, 0.0)],
        duration_s=24.0,
        position_sd=1e-6,
        force_sd=0.01,
        seed=5,
    )
    emit_logs(trials, root / "twin", "csv", seed=9)
    emit_logs(trials, root / "drift", "csv", seed=9, novice_drift_ppm=PPM)
    return root


def test_cross_correlation_recovers_the_drift_and_the_estimates(xcorr):
    root = xcorr
    twin = root / "twin.parquet"
    _ingest("csv", root / "twin", twin, "--delay", "auto")
    fixed = _ingest(
        "csv", root / "drift", root / "auto.parquet", "--delay", "auto", "--drift", "auto"
    )
    per = _per_trial(fixed, "clock_drift_ppm", "delay_s", "delay_nominal_s")
    assert per.height == 4
    assert (per["clock_drift_ppm"] - PPM).abs().max() < PPM_ABS, per
    assert (per["delay_s"] - per["delay_nominal_s"]).abs().max() < 1e-4
    assert _k_rel(twin, root / "auto.parquet") < K_REL
    # the drift-free twin's own estimate is near 0
    free = _per_trial(
        _ingest("csv", root / "twin", root / "free.parquet", "--delay", "auto", "--drift", "auto"),
        "clock_drift_ppm",
    )
    assert free["clock_drift_ppm"].abs().max() < PPM_ABS
    # uncorrected, --delay auto is off by about rho T / 2, and the estimates move with it
    raw = _per_trial(
        _ingest("csv", root / "drift", root / "raw.parquet", "--delay", "auto"),
        "delay_s",
        "delay_nominal_s",
    )
    moving = raw.filter(pl.col("delay_nominal_s") > 0)  # (at 0 the lag, -2.4 ms, is cut at 0)
    bias = (moving["delay_nominal_s"] - moving["delay_s"]).to_numpy()
    assert bias.size == 3 and np.all(np.abs(bias - PPM * 1e-6 * 24.0 / 2) < 5e-4), raw
    assert "clock_drift_ppm" not in pl.read_parquet(root / "raw.parquet").columns
    assert _k_rel(twin, root / "raw.parquet") > 10 * _k_rel(twin, root / "auto.parquet")


def test_a_known_drift_is_applied_as_given(xcorr):
    root = xcorr
    given = _ingest(
        "csv", root / "drift", root / "given.parquet", "--delay", "auto", "--drift", "200"
    )
    assert given["clock_drift_ppm"].unique().to_list() == [PPM]
    twin = root / "twin_given.parquet"
    _ingest("csv", root / "twin", twin, "--delay", "auto")
    assert _k_rel(twin, root / "given.parquet") < K_REL
    meta = provenance.decode(pq.read_schema(root / "given.parquet").metadata)
    assert meta["steps"][-1]["config"]["drift"] == "200"


def test_drift_none_is_the_default_and_zero_changes_no_sample(xcorr):
    root = xcorr
    default = _ingest("csv", root / "drift", root / "default.parquet")
    none = _ingest("csv", root / "drift", root / "none.parquet", "--drift", "none")
    zero = _ingest("csv", root / "drift", root / "zero.parquet", "--drift", "0")
    assert default.columns == none.columns and "clock_drift_ppm" not in none.columns
    assert default.equals(none)
    assert zero.columns == [*none.columns, "clock_drift_ppm"]
    assert zero.drop("clock_drift_ppm").equals(none)
    assert zero["clock_drift_ppm"].unique().to_list() == [0.0]


@pytest.mark.parametrize("value", ["fast", "1e9", "nan"])
def test_a_bad_drift_exits_2_naming_the_option(xcorr, tmp_path, value):
    out = tmp_path / "t.parquet"
    result = _invoke(
        [
            "ingest",
            "csv",
            "--manifest",
            xcorr / "drift" / "manifest.csv",
            "--mapping",
            xcorr / "drift" / "mapping.toml",
            "--drift",
            value,
            "-o",
            out,
        ]
    )
    assert result.exit_code == 2, result.output
    assert "--drift" in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_auto_drift_without_x2_hat_or_stamps_exits_2(xcorr, tmp_path):
    logs = xcorr / "drift"
    text = (logs / "mapping.toml").read_text()
    (logs / "derived.toml").write_text(
        "\n".join(line for line in text.splitlines() if not line.startswith("x2_hat"))
    )
    out = tmp_path / "t.parquet"
    result = _invoke(
        [
            "ingest",
            "csv",
            "--manifest",
            logs / "manifest.csv",
            "--mapping",
            logs / "derived.toml",
            "--drift",
            "auto",
            "-o",
            out,
        ]
    )
    assert result.exit_code == 2, result.output
    line = result.output.strip()
    assert "\n" not in line and line.startswith("error: --drift: auto needs")
    assert "derived.toml has no x2_hat" in line
    assert not out.exists()
    # the same trials with the drift given are fine
    _ok(
        [
            "ingest",
            "csv",
            "--manifest",
            logs / "manifest.csv",
            "--mapping",
            logs / "derived.toml",
            "--drift",
            "200",
            "-o",
            out,
        ]
    )


def test_a_large_drift_is_warned_about(tmp_path):
    trials = dyad_trials([("x", 60.0, 0.08)], duration_s=16.0, position_sd=1e-6, seed=2)
    emit_logs(trials, tmp_path / "logs", "csv", seed=3, novice_drift_ppm=400.0)
    result = CliRunner().invoke(
        cli,
        [
            "ingest",
            "csv",
            "--manifest",
            str(tmp_path / "logs" / "manifest.csv"),
            "--mapping",
            str(tmp_path / "logs" / "mapping.toml"),
            "--drift",
            "auto",
            "-o",
            str(tmp_path / "t.parquet"),
        ],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    found = re.search(
        r"warning: trial 'x-k060-d080-r00': the novice's clock drifts "
        r"([+-][0-9.]+) ppm .*cross-correlation",
        result.output,
    )
    assert found is not None, result.output
    assert abs(float(found[1]) - 400.0) < PPM_ABS
    quiet = _invoke(
        [
            "ingest",
            "csv",
            "--manifest",
            tmp_path / "logs" / "manifest.csv",
            "--mapping",
            tmp_path / "logs" / "mapping.toml",
            "--drift",
            "400",
            "-o",
            tmp_path / "g.parquet",
        ]
    )
    assert "drifts" not in quiet.output  # a given drift is not warned about


# -- packet-stamp path ----------------------------------------------------------------------


def _network_config(duration_s=20.0):
    return synth_config.validate(
        synth_config.merge(
            hman(),
            {
                "duration_s": duration_s,
                "seed": 4,
                "protocol": {
                    "axes": ["x", "y"],
                    "k0": [60.0, 120.0],
                    "delays_s": [0.0, 0.08, 0.32],
                    "repeats": 1,
                },
                "network": {"loss_rate": [0.05], "observers": ["echo", "shift"]},
            },
        )
    )


@pytest.fixture(scope="module")
def stamped(tmp_path_factory):
    root = tmp_path_factory.mktemp("drift_stamps")
    config = _network_config()
    for name, ppm in (("twin", 0.0), ("drift", PPM)):
        synth_file(
            config,
            root / f"{name}_direct.parquet",
            JobContext("test"),
            logs_dir=root / name,
            log_format="csv",
            log_drift_ppm=ppm,
        )
    return root


@pytest.mark.parametrize(
    "manifest,mapping",
    [("manifest.csv", "mapping.toml"), ("manifest_shift.csv", "mapping_shift.toml")],
)
def test_packet_stamps_recover_the_drift_and_the_estimates(stamped, manifest, mapping):
    root = stamped
    names = {"manifest": manifest, "mapping": mapping}
    twin = _ingest("csv", root / "twin", root / "twin.parquet", **names)
    fixed = _ingest("csv", root / "drift", root / "auto.parquet", "--drift", "auto", **names)
    per = _per_trial(fixed, "clock_drift_ppm", "observer")
    observer = "shift" if "shift" in manifest else "echo"
    assert per.height == 12 and per["observer"].unique().to_list() == [observer]
    assert (per["clock_drift_ppm"] - PPM).abs().max() < PPM_ABS, per
    assert _k_rel(root / "twin.parquet", root / "auto.parquet") < K_REL
    # the realised delays are the twin's again; uncorrected they grow by rho t
    raw = _ingest("csv", root / "drift", root / "raw.parquet", **names)

    def mean_delay(df):
        return _per_trial(
            df.group_by("trial_id").agg(pl.col("delay_x2_hat_s").mean()), "delay_x2_hat_s"
        )["delay_x2_hat_s"].to_numpy()

    assert np.abs(mean_delay(fixed) - mean_delay(twin)).max() < 1e-4
    assert np.all(np.abs(mean_delay(twin) - mean_delay(raw) - PPM * 1e-6 * 10.0) < 3e-4)


def test_uncorrected_drift_breaks_the_stamps_at_500_hz(tmp_path):
    """At 500 Hz (the .mat logger) a packet cannot seem to arrive more than one 2 ms grid
    step before it was sent; 200 ppm over 20 s at zero delay exceed it."""
    config = synth_config.validate(
        synth_config.merge(
            hman(),
            {
                "duration_s": 20.0,
                "seed": 4,
                "protocol": {"axes": ["x"], "k0": [60.0], "delays_s": [0.0], "repeats": 1},
                "network": {"loss_rate": [0.05]},
            },
        )
    )
    synth_file(
        config,
        tmp_path / "direct.parquet",
        JobContext("test"),
        logs_dir=tmp_path / "logs",
        log_format="mat",
        log_drift_ppm=PPM,
    )
    out = tmp_path / "t.parquet"
    args = [
        "ingest",
        "mat",
        "--manifest",
        tmp_path / "logs" / "manifest.csv",
        "--mapping",
        tmp_path / "logs" / "mapping.toml",
        "-o",
        out,
    ]
    result = _invoke(args)
    assert result.exit_code == 3 and "cannot arrive before it is sent" in result.output
    assert not out.exists()
    _ok([*args, "--drift", "auto"])
    assert abs(pl.read_parquet(out)["clock_drift_ppm"][0] - PPM) < PPM_ABS


def test_trials_cut_from_longer_logs_are_estimated_in_their_window(xcorr, tmp_path):
    """Two windows of each 24 s log: each is estimated (and referenced) on its own span."""
    logs = xcorr / "drift"
    manifest = pl.read_csv(logs / "manifest.csv")
    rows = []
    for row in manifest.iter_rows(named=True):
        t0 = pl.read_csv(logs / row["expert"])["time_ms"][0] / 1e3
        for part, (a, b) in enumerate(((1.0, 17.0), (7.0, 23.0))):
            rows.append(
                {
                    **row,
                    "trial_id": f"{row['trial_id']}-w{part}",
                    "expert": str(logs / row["expert"]),
                    "novice": str(logs / row["novice"]),
                    # the offset at the window's start: the drift accumulated until then
                    "novice_offset_s": row["novice_offset_s"] - PPM * 1e-6 * a,
                    "start_s": t0 + a,
                    "end_s": t0 + b,
                }
            )
    pl.DataFrame(rows).write_csv(tmp_path / "windows.csv")
    out = tmp_path / "w.parquet"
    _ok(
        [
            "ingest",
            "csv",
            "--manifest",
            tmp_path / "windows.csv",
            "--mapping",
            logs / "mapping.toml",
            "--delay",
            "auto",
            "--drift",
            "auto",
            "-o",
            out,
        ]
    )
    per = _per_trial(pl.read_parquet(out), "clock_drift_ppm", "delay_s", "delay_nominal_s")
    assert per.height == 8
    assert (per["clock_drift_ppm"] - PPM).abs().max() < PPM_ABS, per
    assert (per["delay_s"] - per["delay_nominal_s"]).abs().max() < 2e-4, per
    assert pl.read_parquet(out).group_by("trial_id").agg(pl.col("t").max())["t"].max() < 16.01
