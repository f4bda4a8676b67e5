"""The kb estimators and the velocity index on the simulator's human limbs (``--protocol limb``).

Against the simulator's ground truth (``k0_true``, ``b_true``), which the estimators never
see: the limb preset with its reflex off at 160 ms recovers k within 5 % and b within 15 %
(medians of 10 repeats) once the robots' own dynamics are removed, and the velocity index
tells the spastic limb from the non-spastic one trial by trial.
"""

import numpy as np
import pytest
from click.testing import CliRunner

from dsest.cli.main import cli
from dsest.estimators.driver import estimate_trial
from dsest.estimators.velocity import velocity_bins, velocity_index
from dsest.jobs.estimate import OPTIONAL, REQUIRED, robot_dynamics, trial_from_table
from dsest.tableio import open_source

pytestmark = pytest.mark.slow


def _trials(path, *args):
    result = CliRunner().invoke(
        cli,
        ["ingest", "synth", "--protocol", "limb", "--delays", "0.16", *args, "-o", str(path), "-q"],
    )
    assert result.exit_code == 0, result.output
    source = open_source(path)
    columns = [*REQUIRED, *(c for c in OPTIONAL if c in source.schema.names), "b_true"]
    out = []
    for table in source.iter_trials(columns):
        out.append(
            (trial_from_table(table, str(path)), float(np.mean(table.column("b_true").to_numpy())))
        )
    return out


@pytest.fixture(scope="module")
def sine_trials(tmp_path_factory):
    return _trials(
        tmp_path_factory.mktemp("limb") / "sine.parquet",
        "--set",
        'protocol.limbs=["non-spastic"]',
        "--set",
        'expert.profile=["sine"]',
    )


def test_kb_nwls_recovers_the_limb_with_the_robots_removed(sine_trials):
    robot = dict(robot_dynamics("h-man"))["x"]
    k_err, b_err, b_raw, k_only = [], [], [], []
    for trial, b_true in sine_trials:
        assert trial.repeat is not None and trial.k0_true is not None
        row = estimate_trial(trial, methods=("nwls",), model="kb", robot=robot)[0]
        k_err.append(row["k_hat"] / trial.k0_true - 1)
        b_err.append(row["b_hat"] / b_true - 1)
        assert row["b_ref"] == pytest.approx(b_true, rel=0.02)
        raw = estimate_trial(trial, methods=("nwls",), model="kb")[0]
        b_raw.append(raw["b_hat"])
        k_only.append(estimate_trial(trial, methods=("nwls",))[0]["k_hat"] / trial.k0_true - 1)
    assert len(k_err) == 10
    assert abs(np.median(k_err)) < 0.05 and abs(np.median(b_err)) < 0.15
    # without the robots' dynamics b_hat is mostly theirs (20 N·s/m each, and friction)
    assert np.median(b_raw) > 4 * 10.0
    assert abs(np.median(k_only)) < 0.05


def test_the_velocity_index_separates_reflex_on_from_reflex_off(tmp_path):
    trials = _trials(
        tmp_path / "ramps.parquet", "--repeats", "3", "--set", 'expert.profile=["ramps"]'
    )
    robot = dict(robot_dynamics("h-man"))["x"]
    on, off = [], []
    for trial, _ in trials:
        row = velocity_index(trial, methods=("nwls",), robot=robot)[0]
        (off if "non-spastic" in trial.trial_id else on).append(row)
    assert len(on) == len(off) == 3
    assert min(r["vdi_ci_low"] for r in on) > max(r["vdi_ci_high"] for r in off)
    assert all(r["vdi_ci_low"] > 0 for r in on)
    assert all(r["vdi_ci_low"] < 0.01 for r in off)
    # the resistance in bins of stretch velocity: the same at rest, far higher when fast
    edges = [0.001, 0.02, 0.05, 0.1]
    top = {}
    for trial, _ in trials:
        rows = velocity_bins(trial, methods=("nwls",), bins=edges, robot=robot)
        top.setdefault("non-spastic" in trial.trial_id, []).append(
            (rows[0]["k_hat"], rows[-1]["k_hat"])
        )
    slow_on, fast_on = np.median(top[False], axis=0)
    slow_off, fast_off = np.median(top[True], axis=0)
    assert slow_on == pytest.approx(slow_off, rel=0.05)
    assert fast_on > 2 * fast_off
