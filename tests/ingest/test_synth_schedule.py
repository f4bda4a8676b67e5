"""k0 schedules in ``dsest ingest synth``: config, ids, the plant's k0(t), k0_true, tracking."""

from __future__ import annotations

import numpy as np
import pyarrow.compute as pc
import pytest
from click.testing import CliRunner

from dsest import tableio
from dsest.cli.main import cli
from dsest.errors import ConfigError
from dsest.estimators.tracking_metrics import changes
from dsest.ingest.synth.options import config_from_options
from dsest.jobs.synth import iter_synth_trials


def _np(table, name):
    return table[name].to_numpy(zero_copy_only=False)


def test_step_schedule_file_and_track_settles(tmp_path):
    trials = tmp_path / "s.parquet"
    r = CliRunner().invoke(
        cli,
        [
            "ingest",
            "synth",
            "--k0",
            "60>120@30",
            "--delays",
            "0.16",
            "--axes",
            "x",
            "--repeats",
            "1",
            "-q",
            "-o",
            str(trials),
        ],
    )
    assert r.exit_code == 0, r.output
    table = tableio.open_source(trials).read_all()
    assert set(table["trial_id"].to_pylist()) == {"x-k060to120at30-d160-r00"}
    assert table["k0_nominal"][0].as_py() == 60.0  # the schedule's initial value
    assert set(table["k0_schedule"].to_pylist()) == {"60>120@30"}
    t, k0 = _np(table, "t"), _np(table, "k0_true")
    scale = k0[0] / 60.0  # the trial's realised spread, applied to the whole schedule
    assert 0.9 < scale < 1.1
    np.testing.assert_array_equal(k0[t < 30.0], 60.0 * scale)
    np.testing.assert_array_equal(k0[t >= 30.0], 120.0 * scale)
    tracks = tmp_path / "tracks.parquet"
    r = CliRunner().invoke(
        cli, ["track", str(trials), "--methods", "nwls", "-q", "-o", str(tracks)]
    )
    assert r.exit_code == 0, r.output
    track = tableio.open_source(tracks).read_all()
    track = track.filter(pc.equal(track["method"], "nwls"))
    (change,) = changes(_np(track, "t"), _np(track, "k_hat"), _np(track, "k0_true"))
    assert change.t_s == pytest.approx(30.0, abs=0.01)
    assert change.settling_s is not None and change.settling_s < 20.0


def test_schedule_drives_the_novice_force_and_constant_trials_are_unchanged():
    cfg = config_from_options(
        axes="x", k0="60,60>120@1:2", delays="0.08", repeats=1, duration=3.0, ideal=True
    )
    const, ramp = list(iter_synth_trials(cfg))
    assert ramp["trial_id"][0].as_py() == "x-k060to120at1-2-d080-r00"
    assert const["k0_schedule"].null_count == const.num_rows
    t = _np(ramp, "t")
    np.testing.assert_allclose(_np(ramp, "k0_true"), np.interp(t, [1, 2], [60, 120]), rtol=1e-12)
    np.testing.assert_array_equal(_np(ramp, "f2"), -_np(ramp, "k0_true") * _np(ramp, "x2"))
    # a constant trial stepped in a batch with a schedule is bit for bit the one run alone
    alone = list(
        iter_synth_trials(
            config_from_options(
                axes="x", k0="60", delays="0.08", repeats=1, duration=3.0, ideal=True
            )
        )
    )[0]
    for name in ("x1", "f1", "x2_hat", "x1_tilde", "x2", "f2", "k0_true"):
        np.testing.assert_array_equal(_np(const, name), _np(alone, name))
    # and the ramp moved the plant: the trajectories part once k0 changes
    assert np.array_equal(_np(ramp, "x2")[t < 1.0], _np(const, "x2")[t < 1.0])
    assert not np.array_equal(_np(ramp, "x2")[t > 2.0], _np(const, "x2")[t > 2.0])


def test_every_level_of_a_schedule_is_checked_for_stability(tmp_path):
    # With b = 12 N·s/m at 320 ms the dyad is stable at k0 = 300 N/m, unstable at 60.
    args = [
        "ingest",
        "synth",
        "--axes",
        "x",
        "--delays",
        "0.32",
        "--repeats",
        "1",
        "--duration",
        "2",
        "--set",
        "axis.x.b1=12",
        "--set",
        "axis.x.b2=12",
    ]
    ok = CliRunner().invoke(cli, [*args, "--k0", "300", "-q", "-o", str(tmp_path / "a.parquet")])
    assert ok.exit_code == 0, ok.output
    out = tmp_path / "b.parquet"
    bad = CliRunner().invoke(cli, [*args, "--k0", "300>60@1", "-o", str(out)])
    assert bad.exit_code == 3
    assert "k0 = 60 N/m" in bad.output and "axis x" in bad.output
    assert not out.exists()


def test_schedules_in_the_config_and_bad_ones_name_the_key():
    cfg = config_from_options(set_values=['protocol.k0=[60, "60>120@30"]'])
    assert cfg.protocol.k0 == (60.0, "60>120@30")
    assert cfg.to_dict()["protocol"]["k0"] == [60.0, "60>120@30"]
    cfg = config_from_options(k0="60, 60>120@30>80@40:50")
    assert cfg.protocol.k0 == (60.0, "60>120@30>80@40:50")
    with pytest.raises(ConfigError, match="^k0: ") as info:  # the parameter; the CLI shows --k0
        config_from_options(k0="60>abc")
    assert info.value.key == "k0"
    with pytest.raises(ConfigError, match="^protocol.k0: "):
        config_from_options(set_values=['protocol.k0=["60>120@30>60@20"]'])
