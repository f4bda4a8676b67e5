"""``dsest run --protocol limb``: stiffness and damping with the simulated robots taken off
by default, the report with its velocity section; --model k keeps the stiffness-only fit."""

import polars as pl
from click.testing import CliRunner

from dsest import tableio
from dsest.cli.main import cli

#: 1 repeat of the limb protocol's 2 limbs x 3 profiles at 0 and 160 ms, 30 s at 250 Hz.
SMALL = [
    "--protocol",
    "limb",
    "--repeats",
    "1",
    "--duration",
    "30",
    "--rate",
    "250",
    "--delays",
    "0,160ms",
    "--dpi",
    "60",
    "-q",
]
VELOCITY = {
    "velocity_index.csv",
    "velocity_bins.csv",
    "velocity_bins_summary.csv",
    "velocity_separation.csv",
    "velocity_resistance.png",
    "velocity_resistance.pdf",
    "velocity_index.png",
    "velocity_index.pdf",
}


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_limb_run_fits_kb_with_the_robots_and_reports_velocity_dependence(tmp_path):
    out = tmp_path / "limb"
    r = invoke("run", *SMALL, "-o", out)
    assert r.exit_code == 0, r.output
    names = {p.name for p in out.iterdir()}
    assert VELOCITY <= names
    results = pl.read_parquet(out / "results.parquet")
    assert results["trial_id"].n_unique() == 12
    assert results["b_hat"].is_not_null().all()
    config = tableio.open_source(out / "results.parquet").provenance["steps"][-1]["config"]
    assert config["model"] == "kb" and config["robot"]["x"]["b1"] == 20.0
    sep = pl.read_csv(out / "velocity_separation.csv")
    ramps = sep.filter((pl.col("profile") == "ramps") & (pl.col("method") == "nwls"))
    assert ramps["n_pairs"].to_list() == [1, 1] and ramps["holds"].all()
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert "## Limb trials: velocity dependence" in md


RAMPS = [*SMALL, "--set", 'expert.profile=["ramps"]']


def test_limb_run_with_model_k_and_an_explicit_robot(tmp_path):
    r = invoke("run", *RAMPS, "--model", "k", "-o", tmp_path / "k")
    assert r.exit_code == 0, r.output
    assert "b_hat" not in pl.read_parquet(tmp_path / "k" / "results.parquet").columns
    md = (tmp_path / "k" / "summary.md").read_text(encoding="utf-8")
    assert "stiffness-only (--model k)" in md
    robot = tmp_path / "robot.toml"
    robot.write_text(
        "[axis.x]\nm1 = 1.5\nb1 = 21.0\ncoulomb1 = 0.03\nm2 = 1.5\nb2 = 20.0\ncoulomb2 = 0.03\n",
        encoding="utf-8",
    )
    r = invoke("run", *RAMPS, "--robot", robot, "-o", tmp_path / "file")
    assert r.exit_code == 0, r.output
    config = tableio.open_source(tmp_path / "file" / "results.parquet").provenance["steps"][-1][
        "config"
    ]
    assert config["model"] == "kb" and config["robot"] == {
        "x": {"m1": 1.5, "b1": 21.0, "coulomb1": 0.03, "m2": 1.5, "b2": 20.0, "coulomb2": 0.03}
    }


def test_robot_without_kb_is_a_usage_error(tmp_path):
    r = invoke("run", *SMALL, "--model", "k", "--robot", "h-man", "-o", tmp_path / "bad")
    assert r.exit_code == 2 and "robot" in r.output
    assert not (tmp_path / "bad").exists()
