"""The report of simulated limb trials: the velocity section (figures, tables, separation
paired by repeat), computed as the results were estimated; and none for other trials."""

import csv
from collections import defaultdict

import polars as pl
import pytest

from dsest import tableio
from dsest.ingest.synth.options import config_from_options
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file, robot_dynamics
from dsest.jobs.report import ReportConfig, report_dir
from dsest.jobs.report_config import (
    BINS_CSV,
    BINS_SUMMARY_CSV,
    INDEX_HTML,
    RESISTANCE,
    SEPARATION_CSV,
    SUMMARY_MD,
    VDI_CSV,
    VDI_FIGURE,
)
from dsest.jobs.run import default_estimate_config, run_dir, simulated_robots
from dsest.reports import velocity_claims as vc

#: Ramps and reaches, 0 and 160 ms, 2 repeats of 30 s at 250 Hz: 16 trials in a few seconds.
SMALL = dict(
    protocol="limb",
    repeats=2,
    duration=30.0,
    rate=250.0,
    delays="0,160ms",
    set_values=['expert.profile=["ramps", "human"]'],
)
VELOCITY = {
    VDI_CSV,
    BINS_CSV,
    BINS_SUMMARY_CSV,
    SEPARATION_CSV,
    f"{RESISTANCE}.png",
    f"{RESISTANCE}.pdf",
    f"{VDI_FIGURE}.png",
    f"{VDI_FIGURE}.pdf",
}


@pytest.fixture(scope="module")
def limb_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("limb") / "run"
    run = run_dir(
        config_from_options(**SMALL),
        out,
        JobContext("test"),
        report_config=ReportConfig(dpi=60),
    )
    return out, run


def _rows(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_the_velocity_section_is_written_for_limb_trials(limb_run):
    out, run = limb_run
    assert run.n_trials == 16
    assert VELOCITY <= set(run.report.files) and all((out / f).stat().st_size for f in VELOCITY)
    page = (out / INDEX_HTML).read_text(encoding="utf-8")
    assert 'id="velocity"' in page and "Resistance against stretch velocity" in page
    assert "Velocity-dependence index per trial" in page and SEPARATION_CSV in page
    md = (out / SUMMARY_MD).read_text(encoding="utf-8")
    assert md.count("## Limb trials: velocity dependence") == 1
    assert f"]({RESISTANCE}.png)" in md and f"]({VDI_FIGURE}.png)" in md
    index = pl.read_csv(out / VDI_CSV)
    assert list(index.columns) == list(vc.INDEX_TYPES)
    assert index.height == 16 * 4  # naive, ols, nwls and the reference per trial
    assert set(index["limb"]) == {"spastic", "non-spastic"}
    assert set(index["profile"]) == {"ramps", "human"}
    bins = pl.read_csv(out / BINS_CSV)
    assert bins.height == 16 * 4 * 5 and list(bins.columns) == list(vc.BIN_TYPES)
    trials = pl.read_csv(out / "trials.csv")
    assert {"limb", "profile"} <= set(trials.columns)
    ids = trials.filter(pl.col("limb") == "spastic")["trial_id"].to_list()
    assert len(ids) == 8 and all("-spastic-" in t for t in ids)


def test_the_measures_use_the_estimate_s_robots_and_separate_the_limbs(limb_run):
    out, _ = limb_run
    steps = tableio.open_source(out / "results.parquet").provenance["steps"]
    config = steps[-1]["config"]
    assert config["model"] == "kb"
    assert config["robot"]["x"] == {
        k: getattr(dict(robot_dynamics("h-man"))["x"], k) for k in config["robot"]["x"]
    }
    assert "b_hat" in pl.read_parquet(out / "results.parquet").columns
    md = (out / SUMMARY_MD).read_text(encoding="utf-8")
    assert "with the robots' own inertia, damping and dry friction taken off" in md
    v1 = next(line for line in md.splitlines() if line.startswith("| V1 |"))
    assert "| yes |" in v1  # NWLS on ramps at 0 and 160 ms


def test_separation_csv_is_the_hand_count_of_velocity_index_csv(limb_run):
    out, _ = limb_run
    by = defaultdict(dict)
    for r in _rows(out / VDI_CSV):
        by[(r["axis"], r["profile"], float(r["delay_s"]), r["method"], r["repeat"])][r["limb"]] = r
    count = defaultdict(lambda: [0, 0, 0])
    for (axis, profile, delay, method, _), limbs in by.items():
        on, off = limbs["spastic"], limbs["non-spastic"]
        c = count[(axis, profile, delay, method)]
        c[0] += 1
        c[1] += float(on["vdi"]) > float(off["vdi"])
        c[2] += on["vdi_ci_low"] != "" and float(on["vdi_ci_low"]) > float(off["vdi_ci_high"])
    sep = _rows(out / SEPARATION_CSV)
    assert len(sep) == len(count) == 2 * 2 * 4
    for r in sep:
        n, greater, disjoint = count[(r["axis"], r["profile"], float(r["delay_s"]), r["method"])]
        assert (int(r["n_pairs"]), int(r["n_greater"]), int(r["n_disjoint"])) == (
            n,
            greater,
            disjoint,
        )
        assert float(r["frac_greater"]) == greater / n
        assert r["holds"] == ("true" if greater / n >= vc.HOLDS_FRACTION else "false")


def test_k_only_results_get_the_index_without_robots_and_say_so(limb_run, tmp_path):
    out, _ = limb_run
    results = tmp_path / "k.parquet"
    estimate_file(out / "trials.parquet", results, EstimateConfig(), JobContext("test"))
    report = report_dir(
        results,
        tmp_path / "rep",
        ReportConfig(dpi=60),
        JobContext("test"),
        samples=out / "trials.parquet",
    )
    assert VELOCITY <= set(report.files)
    md = (tmp_path / "rep" / SUMMARY_MD).read_text(encoding="utf-8")
    assert "The results are stiffness-only (--model k)" in md and "robot=None" in md
    with_robots = pl.read_csv(out / VDI_CSV)
    without = pl.read_csv(tmp_path / "rep" / VDI_CSV)
    assert without.height == with_robots.height
    # the robots' dry friction pulls the expert-side index down without the compensation
    nwls = pl.col("method") == "nwls"
    assert without.filter(nwls)["vdi"].median() < with_robots.filter(nwls)["vdi"].median()
    ref = pl.col("method") == "reference"  # the reference has no robots to take off
    assert without.filter(ref)["vdi"].to_list() == with_robots.filter(ref)["vdi"].to_list()


def test_no_velocity_section_without_limbs(tmp_path):
    cfg = config_from_options(
        axes="x", k0="60", delays="0,160ms", repeats=2, duration=10.0, rate=200.0
    )
    assert default_estimate_config(cfg) == EstimateConfig()
    run = run_dir(cfg, tmp_path / "paper", JobContext("test"), report_config=ReportConfig(dpi=60))
    assert not VELOCITY & set(run.report.files)
    assert not VELOCITY & {p.name for p in (tmp_path / "paper").iterdir()}
    assert "Limb trials" not in (tmp_path / "paper" / SUMMARY_MD).read_text(encoding="utf-8")
    assert 'id="velocity"' not in (tmp_path / "paper" / INDEX_HTML).read_text(encoding="utf-8")
    assert "limb" not in pl.read_csv(tmp_path / "paper" / "trials.csv").columns


def test_a_limb_run_estimates_with_the_simulated_robots():
    cfg = config_from_options(**{**SMALL, "set_values": ["axis.x.b1=30"]})
    est = default_estimate_config(cfg, jobs=2)
    assert est.model == "kb" and est.jobs == 2 and est.robot == simulated_robots(cfg)
    assert dict(est.robot)["x"].b1 == 30.0
    assert simulated_robots(config_from_options(**SMALL)) == robot_dynamics("h-man")


def _rewritten(out, tmp_path, change):
    trials = change(pl.read_parquet(out / "trials.parquet"))
    path = tmp_path / "trials.parquet"
    trials.write_parquet(path)
    return path


def test_other_limb_names_get_the_measures_and_a_note_instead_of_the_separation(limb_run, tmp_path):
    out, _ = limb_run
    samples = _rewritten(
        out, tmp_path, lambda f: f.with_columns(pl.col("limb").replace({"spastic": "mine"}))
    )
    report_dir(
        out / "results.parquet",
        tmp_path / "rep",
        ReportConfig(dpi=60),
        JobContext("test"),
        samples=samples,
    )
    assert pl.read_csv(tmp_path / "rep" / SEPARATION_CSV).height == 0
    md = (tmp_path / "rep" / SUMMARY_MD).read_text(encoding="utf-8")
    assert "The separation needs trials of both the 'spastic' and the 'non-spastic' limb" in md
    assert "these trials have mine, non-spastic" in md
    assert set(pl.read_csv(tmp_path / "rep" / VDI_CSV)["limb"]) == {"mine", "non-spastic"}


def test_a_trial_off_its_uniform_grid_is_an_input_error_naming_file_and_trial(limb_run, tmp_path):
    from dsest.errors import InputError

    out, _ = limb_run
    first = pl.read_parquet(out / "trials.parquet", columns=["trial_id"])["trial_id"][0]
    samples = _rewritten(
        out,
        tmp_path,
        lambda f: f.with_columns(
            pl.when((pl.col("trial_id") == first) & (pl.col("t") > 5.0))
            .then(pl.col("t") + 0.002)
            .otherwise(pl.col("t"))
            .alias("t")
        ),
    )
    with pytest.raises(InputError) as err:
        report_dir(
            out / "results.parquet",
            tmp_path / "rep",
            ReportConfig(dpi=60),
            JobContext("test"),
            samples=samples,
        )
    assert err.value.file == str(samples) and err.value.trial == first
    assert err.value.column == "t" and not (tmp_path / "rep").exists()
