"""The packet network of the simulator (issue 6): delays, losses, reception, observers, columns."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pyarrow as pa
import pytest
from click.testing import CliRunner
from scipy import stats

from dsest import tableio
from dsest.cli.main import cli
from dsest.ingest.synth.channel import (
    packet_delays,
    packet_link,
    packet_losses,
    received_source,
)
from dsest.ingest.synth.options import config_from_options
from dsest.jobs.synth import iter_synth_trials

SIGNALS = ("t", "x1", "f1", "x2_hat", "x1_tilde", "x2", "f2", "k0_true")


def _digest(tables, columns=None) -> str:
    h = hashlib.sha256()
    for t in tables:
        for c in columns or t.column_names:
            col = t.column(c).to_numpy(zero_copy_only=False)
            h.update(c.encode())
            h.update(col.astype(str).tobytes() if col.dtype == object else col.tobytes())
    return h.hexdigest()


# -- the constant-delay special case ------------------------------------------------------------


def test_constant_delay_output_is_bit_for_bit_the_pre_network_simulator():
    # Digests of the simulator output before the network model and the schedules were
    # added (commit cc109d9), every column of every trial; fractional delay included.
    cfg = config_from_options(
        axes="x,y", k0="60,120", delays="0,0.0803,0.16", repeats=2, duration=3.0
    )
    assert (
        _digest(iter_synth_trials(cfg))
        == "09302a6d5825d86792ba1f4c1d39e889a37597e3284af92ccec2e722764c8b21"
    )
    cfg = config_from_options(axes="y", k0="60", delays="0.08", repeats=1, duration=2.0, rate=200.0)
    assert (
        _digest(iter_synth_trials(cfg))
        == "efa775a1813e3cad49eacd3e7ab70f6897e50a974c9e342481ad16be25c157e9"
    )


def test_network_without_jitter_or_loss_reproduces_the_constant_delay_trials_exactly():
    common = dict(axes="x,y", k0="60,120", delays="0,0.08,0.16,0.32", repeats=2, duration=4.0)
    const = list(iter_synth_trials(config_from_options(**common)))
    net = list(
        iter_synth_trials(
            config_from_options(
                **common, set_values=["network.enabled=true", "network.observers=['echo','shift']"]
            )
        )
    )
    assert len(net) == 2 * len(const)
    for i, a in enumerate(const):
        for b, observer in zip(net[2 * i : 2 * i + 2], ("echo", "shift"), strict=True):
            assert (
                b["trial_id"][0].as_py()
                == a["trial_id"][0].as_py().replace("-r", "-j000-l00-r") + f"-{observer}"
            )
            assert b["observer"][0].as_py() == observer
            for name in SIGNALS:  # bit for bit
                np.testing.assert_array_equal(
                    b[name].to_numpy(), a[name].to_numpy(), err_msg=f"{name} of {b['trial_id'][0]}"
                )


# -- the distributions --------------------------------------------------------------------------


def test_gaussian_delays_match_their_truncated_normal():
    rng = np.random.default_rng(1)
    n = 200_000
    for base, sd in ((0.16, 0.03), (0.01, 0.03), (0.0, 0.01)):
        d = packet_delays(rng, n, base, sd, "gaussian")
        assert d.min() >= 0
        a = (0.0 - base) / sd
        law = stats.truncnorm(a, np.inf, loc=base, scale=sd)
        se_mean = law.std() / math.sqrt(n)
        assert abs(d.mean() - law.mean()) < 4 * se_mean, (base, sd)
        # sd of the sample sd ~ sd / sqrt(2n) (a normal-ish law); 5 SE for the truncated ones
        assert abs(d.std() - law.std()) < 5 * law.std() / math.sqrt(2 * n), (base, sd)
    np.testing.assert_array_equal(packet_delays(rng, 5, 0.08, 0.0), np.full(5, 0.08))


def test_gamma_delays_have_the_configured_mean_sd_and_skew():
    rng = np.random.default_rng(2)
    n = 200_000
    for shape in (1.5, 2.0, 4.0):
        d = packet_delays(rng, n, 0.16, 0.03, "gamma", shape)
        assert abs(d.mean() - 0.16) < 4 * 0.03 / math.sqrt(n)
        assert abs(d.std() - 0.03) < 0.03 * 0.02
        assert abs(stats.skew(d) - 2 / math.sqrt(shape)) < 0.1  # a gamma's skewness
        assert d.min() >= 0.16 - 0.03 * math.sqrt(shape) - 1e-12  # the propagation floor


def _runs(lost: np.ndarray) -> np.ndarray:
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


@pytest.mark.parametrize("rate, burst", [(0.05, 4.0), (0.2, 4.0), (0.2, 10.0), (0.5, 2.0)])
def test_gilbert_elliott_bursts_have_the_configured_mean_length_and_rate(rate, burst):
    rng = np.random.default_rng(3)
    lost = packet_losses(rng, 400_000, rate, "gilbert-elliott", burst)
    runs = _runs(lost)
    # Burst lengths are geometric with mean L: sd sqrt(L (L - 1)).
    assert abs(runs.mean() - burst) < 4 * math.sqrt(burst * (burst - 1)) / math.sqrt(runs.size)
    assert abs(lost.mean() - rate) < 0.01
    assert runs.size > 1000


def test_independent_loss_has_the_rate_and_short_bursts():
    rng = np.random.default_rng(4)
    lost = packet_losses(rng, 400_000, 0.2, "independent")
    assert abs(lost.mean() - 0.2) < 4 * math.sqrt(0.2 * 0.8 / lost.size)
    assert abs(_runs(lost).mean() - 1 / 0.8) < 0.02  # geometric runs of mean 1 / (1 - p)
    assert not packet_losses(rng, 10, 0.0).any()


# -- reception ----------------------------------------------------------------------------------


def _brute_force(send, arrival, h, n_steps, policy):
    out = np.full(n_steps, -1)
    for j in range(n_steps):
        usable = [
            k
            for k in range(len(send))
            if math.isfinite(arrival[k]) and math.ceil(arrival[k] / h - 1e-6) <= j
        ]
        if not usable:
            continue
        if policy == "newest":
            out[j] = send[max(usable)]
        else:  # the last to arrive; ties: the newer one
            out[j] = send[max(usable, key=lambda k: (arrival[k], k))]
    return out


@pytest.mark.parametrize("policy", ["newest", "arrival"])
def test_received_source_against_a_brute_force_receiver(policy):
    rng = np.random.default_rng(5)
    h, n_steps = 1e-3, 300
    send = np.arange(0, n_steps, 3)
    arrival = send * h + packet_delays(rng, send.size, 0.02, 0.015)
    arrival[rng.random(send.size) < 0.2] = np.inf
    got = received_source(send, arrival, h, n_steps, policy)
    np.testing.assert_array_equal(got, _brute_force(send, arrival, h, n_steps, policy))
    assert (got <= np.arange(n_steps)).all()
    if policy == "newest":
        assert (np.diff(got) >= 0).all()  # never goes back to an older sample


def test_zero_jitter_link_is_a_whole_step_shift_held_between_packets():
    rng = np.random.default_rng(6)
    link = packet_link(rng, 100, 1e-3, 5, 0.012, 0.0, 0.0)
    j = np.arange(100)
    expected = np.where(j >= 12, ((j - 12) // 5) * 5, -1)
    np.testing.assert_array_equal(link.source, expected)


# -- the trials ---------------------------------------------------------------------------------


def _net_trials(*sets, **options):
    base = dict(axes="x", k0="60", delays="0.16", repeats=1, duration=6.0)
    base.update(options)
    cfg = config_from_options(**base, set_values=["network.observers=['echo','shift']", *sets])
    return cfg, list(iter_synth_trials(cfg))


def _np(table, name):
    return table[name].to_numpy(zero_copy_only=False).astype(np.float64)


def test_echo_x1_tilde_is_x1_at_the_true_round_trip_for_every_sample():
    cfg, (echo, shift) = _net_trials(
        "network.jitter_sd_s=0.03", "network.loss_rate=0.2", "network.loss_model='gilbert-elliott'"
    )
    rate = cfg.sample_rate_hz
    x1 = _np(echo, "x1")
    n = x1.size
    for table in (echo, shift):
        assert table["observer"][0].as_py() in ("echo", "shift")
        np.testing.assert_array_equal(_np(table, "x1"), x1)  # the same simulated trial
    # echo: x1_tilde(t) = x1(t - delay_x1_tilde_s), exactly, at every sample
    age = echo["delay_x1_tilde_s"].to_numpy(zero_copy_only=False)
    got = _np(echo, "x1_tilde")
    known = ~np.isnan(age.astype(np.float64))
    lag = np.rint(age[known].astype(np.float64) * rate).astype(int)
    np.testing.assert_array_equal(got[known], x1[np.flatnonzero(known) - lag])
    assert (got[~known] == 0).all() and known.mean() > 0.9
    # the round trip varies (jitter), it is never shorter than the one-way age of x2_hat
    age2 = _np(echo, "delay_x2_hat_s")
    both = known & ~np.isnan(age2)
    assert (age.astype(np.float64)[both] >= age2[both]).all()
    assert np.nanstd(age.astype(np.float64)) > 0.01
    # x2_hat(t) = x2(t - delay_x2_hat_s)
    x2 = _np(echo, "x2")
    ok = ~np.isnan(age2)
    np.testing.assert_array_equal(
        _np(echo, "x2_hat")[ok], x2[np.flatnonzero(ok) - np.rint(age2[ok] * rate).astype(int)]
    )
    # shift: the fixed base round trip
    np.testing.assert_array_equal(_np(shift, "delay_x1_tilde_s"), np.full(n, 0.32))
    np.testing.assert_array_equal(_np(shift, "x1_tilde")[320:], x1[: n - 320])
    # the fixed shift is wrong under jitter: newest-kept packets are younger than 2δ
    assert np.nanmean(age.astype(np.float64)) < 0.3


def test_packet_period_holds_the_last_value_between_packets():
    _, (echo, _) = _net_trials("network.packet_period_s=0.005")
    age = _np(echo, "delay_x2_hat_s")
    assert np.nanmin(age) == pytest.approx(0.16) and np.nanmax(age) == pytest.approx(0.164)
    # packets every 5 samples, 160 ms late: x2_hat holds x2(5m) over samples 160 + 5m .. + 4
    x2_hat, x2 = _np(echo, "x2_hat"), _np(echo, "x2")
    held = x2_hat[160:660].reshape(-1, 5)
    np.testing.assert_array_equal(held, np.repeat(x2[0:500:5, None], 5, axis=1))
    assert (np.diff(held[:, 0]) != 0).any()


def test_asymmetric_delays_pair_up_and_name_the_trial():
    cfg, tables = _net_trials("network.delay_12_s=[0.1]", "network.delay_21_s=[0.22]")
    echo, shift = tables
    assert echo["trial_id"][0].as_py() == "x-k060-d100+220-j000-l00-r00-echo"
    assert echo["delay_s"][0].as_py() == pytest.approx(0.16)
    assert (echo["delay_12_s"][0].as_py(), echo["delay_21_s"][0].as_py()) == (0.1, 0.22)
    np.testing.assert_allclose(_np(echo, "delay_x2_hat_s")[220:], 0.22)
    np.testing.assert_allclose(_np(echo, "delay_x1_tilde_s")[320:], 0.32)
    np.testing.assert_array_equal(_np(echo, "x1_tilde")[320:], _np(shift, "x1_tilde")[320:])


def test_network_streams_are_per_trial_and_paired_across_cells():
    sets = ("network.jitter_sd_s=[0, 0.01]", "network.loss_rate=[0, 0.05]")
    cfg, tables = _net_trials(*sets, repeats=2)
    by_id = {t["trial_id"][0].as_py(): t for t in tables}
    one = by_id["x-k060-d160-j010-l05-r01-echo"]
    _, alone = _net_trials("network.jitter_sd_s=0.01", "network.loss_rate=0.05", repeats=2)
    again = {t["trial_id"][0].as_py(): t for t in alone}["x-k060-d160-j010-l05-r01-echo"]
    assert one.equals(again)  # regenerated in another protocol: identical
    # paired design: the same realised plant across network cells
    assert _np(by_id["x-k060-d160-j000-l00-r01-echo"], "k0_true")[0] == _np(one, "k0_true")[0]


def test_network_trials_file_and_cli(tmp_path):
    out = tmp_path / "n.parquet"
    r = CliRunner().invoke(
        cli,
        [
            "ingest",
            "synth",
            "--protocol",
            "network",
            "--axes",
            "x",
            "--k0",
            "60",
            "--delays",
            "0.16",
            "--repeats",
            "1",
            "--duration",
            "2",
            "-q",
            "-o",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    source = tableio.open_source(out)
    assert source.num_row_groups == 18  # 3 jitters x 3 losses x 2 observers
    for name in ("delay_x2_hat_s", "delay_x1_tilde_s", "observer", "jitter_sd_s", "loss_rate"):
        assert name in source.schema.names
    assert source.schema.field("delay_x2_hat_s").type == pa.float64()
    config = source.provenance["steps"][0]["config"]["network"]
    assert config["jitter_sd_s"] == [0.0, 0.01, 0.03] and config["observers"] == ["echo", "shift"]
    bad = CliRunner().invoke(
        cli,
        ["ingest", "synth", "--set", "network.loss_rate=1.5", "-o", str(tmp_path / "b.parquet")],
    )
    assert bad.exit_code == 2 and "network.loss_rate" in bad.output
    assert not (tmp_path / "b.parquet").exists()
