"""``dsest run``: synth → estimate → report in one folder, every synth option accepted."""

import shutil
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
from click.testing import CliRunner

from dsest import manifest, tableio
from dsest.cli.main import cli

DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")
REPORT = {
    "ape_boxplot.png",
    "ape_boxplot.pdf",
    "signed_error.png",
    "signed_error.pdf",
    "regression.png",
    "regression.pdf",
    "estimates.png",
    "estimates.pdf",
    "estimates.csv",
    "summary.csv",
    "wilcoxon_methods.csv",
    "wilcoxon_delays.csv",
    "trials.csv",
    "summary.md",
    "index.html",
}
SMALL = [
    "--axes",
    "y",
    "--k0",
    "60",
    "--delays",
    "0,320ms",
    "--repeats",
    "3",
    "--duration",
    "10",
    "--rate",
    "200",
    "--dpi",
    "60",
]


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_small_run_keeps_trials_results_and_report(tmp_path):
    out = tmp_path / "out"
    r = invoke("run", *SMALL, "--seed", "5", "--test", "signed-rank", "-o", out)
    assert r.exit_code == 0, r.output
    assert {p.name for p in out.iterdir()} == REPORT | {
        "trials.parquet",
        "results.parquet",
        manifest.NAME,
    }
    trials = tableio.open_source(out / "trials.parquet")
    assert trials.num_row_groups == 6  # 1 axis x 1 k0 x 2 delays x 3 repeats
    steps = tableio.open_source(out / "results.parquet").provenance["steps"]
    assert [s["step"] for s in steps] == ["ingest synth", "estimate"]
    assert steps[0]["config"]["seed"] == 5
    assert steps[0]["config"]["protocol"]["delays_s"] == [0.0, 0.32]
    results = pl.read_parquet(out / "results.parquet")
    assert set(results["delay_s"].to_list()) == {0.0, 0.32} and results.height == 18
    page = (out / "index.html").read_text()
    assert "ingest synth" in page and "signed-rank" in page
    # the recorded inputs are the final names, not the staging folder's
    assert f"{out}/trials.parquet" in page and ".staging" not in page
    steps = tableio.open_source(out / "results.parquet").provenance["steps"]
    assert steps[1]["inputs"][0]["path"] == str(out / "trials.parquet")
    assert not [p for p in tmp_path.iterdir() if p.name.endswith((".staging", ".tmp"))]


def test_interrupted_run_leaves_the_old_folder_complete(tmp_path, monkeypatch):
    """A run that fails after the trials are written (here: in the report) leaves every
    file of the previous run as it was, and the user's own files too."""
    out = tmp_path / "out"
    assert invoke("run", *SMALL, "-o", out, "-q").exit_code == 0
    (out / "notes.txt").write_text("mine")
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    import dsest.jobs.report as job

    def boom(*a, **k):
        # (not KeyboardInterrupt: publish's record of publications is per process, and this
        # process already published out/, so the CLI would take it for "after the rename")
        raise RuntimeError("stopped")

    monkeypatch.setattr(job, "network_grid_section", boom)
    r = invoke("run", *SMALL, "--seed", "9", "-o", out, "-q")
    assert r.exit_code != 0
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith((".staging", ".tmp"))]
    # and a complete new run keeps the user's file
    monkeypatch.undo()
    assert invoke("run", *SMALL, "--seed", "9", "-o", out, "-q").exit_code == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "trials.parquet").read_bytes() != before["trials.parquet"]


def test_bad_destinations_exit_2_before_any_work(tmp_path):
    (tmp_path / "file").write_text("")
    r = invoke("run", *SMALL, "-o", tmp_path / "file")
    assert r.exit_code == 2 and "not a folder" in r.stderr
    r = invoke("run", *SMALL, "-o", tmp_path / "missing" / "out")
    assert r.exit_code == 2 and "does not exist" in r.stderr and "synth" not in r.stderr


def test_run_accepts_estimate_options(tmp_path):
    out = tmp_path / "out"
    r = invoke("run", *SMALL, "--methods", "naive,nwls", "--eps", "5e-4", "-o", out, "-q")
    assert r.exit_code == 0, r.output
    results = pl.read_parquet(out / "results.parquet")
    assert set(results["method"].to_list()) == {"naive", "nwls"}
    assert results.filter(pl.col("method") == "nwls")["eps_m"].unique().to_list() == [5e-4]
    methods = pl.read_csv(out / "wilcoxon_methods.csv")
    assert methods.select("method_a", "method_b").unique().rows() == [("nwls", "naive")]


def test_unstable_config_exits_3_and_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    r = invoke(
        "run",
        "--axes",
        "x",
        "--delays",
        "0.32",
        "--repeats",
        "1",
        "--duration",
        "5",
        "--set",
        "axis.x.b1=0.5",
        "--set",
        "axis.x.b2=0.5",
        "-o",
        out,
        "-q",
    )
    assert r.exit_code == 3
    assert len(r.stderr.strip().splitlines()) == 1 and "diverges" in r.stderr
    assert not out.exists()


def test_bad_parameters_exit_2(tmp_path):
    assert invoke("run", "--repeats", "-1", "-o", tmp_path / "o").exit_code == 2
    assert invoke("run", *SMALL, "--methods", "lms", "-o", tmp_path / "o").exit_code == 2
    assert not (tmp_path / "o" / "results.parquet").exists()


def test_paper_protocol_end_to_end(tmp_path):
    """The README's main job: no options, the paper's 160 trials, within 15 s on 2 cores
    (the bound here is looser because the test machine is shared; bench/bench_run.py
    measures it)."""
    out = tmp_path / "out"
    start = time.perf_counter()
    proc = subprocess.run([DSEST, "run", "-o", str(out), "-q"], capture_output=True)
    elapsed = time.perf_counter() - start
    assert proc.returncode == 0, proc.stderr
    assert {p.name for p in out.iterdir()} == REPORT | {
        "trials.parquet",
        "results.parquet",
        manifest.NAME,
    }
    assert tableio.open_source(out / "trials.parquet").num_row_groups == 160
    summary = pl.read_csv(out / "summary.csv")
    assert summary.height == 16 * 3 and set(summary["n"].to_list()) == {10}
    assert pl.read_csv(out / "wilcoxon_methods.csv")["p_value"].is_not_null().all()
    assert pl.read_csv(out / "wilcoxon_delays.csv").height == 4 * 3 * 6
    # NWLS at 80 ms / 60 N/m is slightly worse than naive on this preset (p < 0.05,
    # unadjusted): the boxplot marks it worse, not better
    methods = pl.read_csv(out / "wilcoxon_methods.csv")
    nwls80 = methods.filter(
        (pl.col("delay_s") == 0.08)
        & (pl.col("k0_nominal") == 60)
        & (pl.col("method_a") == "nwls")
        & (pl.col("method_b") == "naive")
    )
    assert nwls80.height == 2 and set(nwls80["direction"]) == {"worse"}
    assert (nwls80["p_value"] < 0.05).all() and (nwls80["p_holm"] > 0.05).all()
    # the six claims with the README's verdicts (bench/claims.py, the same code)
    page = (out / "index.html").read_text()
    for key, holds in (
        ("C1", "yes"),
        ("C2", "10/12"),
        ("C3", "yes"),
        ("C4", "yes"),
        ("C5", "yes"),
        ("C6", "yes"),
    ):
        section = page.split(f'id="claim-{key.lower()}"')[1].split("</p>")[0]
        assert f"Holds: {holds}." in section, (key, section)
    assert (out / "regression.pdf").stat().st_size < 5e6
    assert (out / "ape_boxplot.pdf").stat().st_size < 5e6
    steps = tableio.open_source(out / "results.parquet").provenance["steps"]
    assert [s["command"] for s in steps] == [f"dsest run -o {out} -q"] * 2
    assert elapsed < 40, f"dsest run took {elapsed:.1f} s"


def test_run_fits_as_it_simulates_and_gets_what_estimate_gets_from_the_file(tmp_path):
    """The run fits each trial in the simulation's thread; dsest estimate reads the file."""
    out = tmp_path / "out"
    args = [
        *SMALL,
        "--seed",
        "9",
        "--protocol",
        "network",
        "--set",
        "network.jitter_sd_s=[0.0, 0.01]",
        "--set",
        "network.loss_rate=[0.05]",
    ]
    r = invoke("run", *args, "--ci-level", "0.9", "-o", out)
    assert r.exit_code == 0, r.output
    again = tmp_path / "again.parquet"
    r = invoke("estimate", out / "trials.parquet", "--ci-level", "0.9", "-o", again)
    assert r.exit_code == 0, r.output
    ran, estimated = pl.read_parquet(out / "results.parquet"), pl.read_parquet(again)
    assert {t.rsplit("-", 1)[1] for t in ran["trial_id"]} == {"echo", "shift"}
    assert ran.height == 72 and ran["k_hat"].is_not_null().all()
    assert ran.equals(estimated)
    (ran_input,) = tableio.open_source(out / "results.parquet").provenance["steps"][1]["inputs"]
    (file_input,) = tableio.open_source(again).provenance["steps"][1]["inputs"]
    assert ran_input == {**file_input, "path": str(out / "trials.parquet")}
