"""The option groups the commands share (dsest.cli.common, .study, .estimate, .report,
.ingest_synth): each adds the options its commands' help shows, and the configurations
(and provenance inputs) built from them are those of the options given."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import click
import pytest
from click.testing import CliRunner

from dsest.cli.common import (
    StderrProgress,
    add_options,
    choice_option,
    default_text,
    dpi_option,
    job_context,
    output_dir_option,
    warn,
)
from dsest.cli.estimate import eps_option, estimate_config, estimate_options, model_options
from dsest.cli.ingest_synth import config_inputs, emit_logs_options
from dsest.cli.main import cli
from dsest.cli.report import report_config, report_options
from dsest.cli.study import engine_options, study_options
from dsest.estimators.defaults import DEFAULT_EPS_M, DEFAULT_MIN_EXCITATION_M
from dsest.jobs.context import JobContext
from dsest.progress import no_progress


@pytest.mark.parametrize(
    ("value", "text"),
    [(1e-4, "1e-4"), (1e-3, "1e-3"), (0.05, "0.05"), (5.0, "5"), (50.0, "50"), (2.5e-5, "2.5e-5")],
)
def test_default_text_is_the_shorter_form(value: float, text: str) -> None:
    assert default_text(value) == text
    assert float(text) == value


def _options(*decorators: Any) -> dict[str, click.Option]:
    """The options the ``decorators`` add to a command, by parameter name."""

    def body(**_: Any) -> None:
        """A command body."""

    for decorator in reversed(decorators):
        body = decorator(body)
    command = click.command()(body)
    return {p.name or "": p for p in command.params if isinstance(p, click.Option)}


def test_output_dir_and_dpi_options() -> None:
    options = _options(output_dir_option("Where."), dpi_option(123, "How fine."))
    output, dpi = options["output"], options["dpi"]
    assert (output.opts, output.required, output.metavar, output.help) == (
        ["-o", "--output"],
        True,
        "DIR",
        "Where.",
    )
    assert (dpi.default, dpi.show_default, dpi.help) == (123, True, "How fine.")
    assert isinstance(dpi.type, click.IntRange) and (dpi.type.min, dpi.type.max) == (50, 1200)


def test_add_options_keeps_their_order() -> None:
    def body(**_: Any) -> None:
        """A command body."""

    flags = ["--first", "--second", "--third"]
    command = click.command()(add_options(body, [click.option(flag) for flag in flags]))
    assert [p.opts[0] for p in command.params] == flags


def test_choice_option() -> None:
    pick = _options(choice_option("--pick", "pick", choices=["a", "b"], default="b", text="Which."))
    option = pick["pick"]
    assert (option.opts, option.default, option.show_default, option.help) == (
        ["--pick"],
        "b",
        True,
        "Which.",
    )
    assert isinstance(option.type, click.Choice) and list(option.type.choices) == ["a", "b"]


def test_job_context_reports_on_stderr() -> None:
    """A command's job context: its command line, progress on stderr under the label (or
    each stage's own), warnings on stderr unless dropped."""
    made: dict[str, JobContext] = {}

    @click.command()
    def body() -> None:
        made["plain"] = job_context("estimate")
        made["silent"] = job_context("synth", warnings=False)
        made["stages"] = job_context(stages=True)
        made["report"] = made["stages"].stage("report")  # a stage's progress: in the command
        made["unstaged"] = made["plain"].stage("report")

    assert CliRunner().invoke(body, []).exit_code == 0
    plain, silent, stages = made["plain"], made["silent"], made["stages"]
    assert plain.command.startswith("dsest")
    assert isinstance(plain.progress, StderrProgress) and plain.progress.label == "estimate"
    assert plain.warn is warn and made["unstaged"].progress is no_progress
    assert silent.warn is None and isinstance(silent.progress, StderrProgress)
    assert stages.progress is no_progress and stages.warn is warn
    stage = made["report"].progress
    assert isinstance(stage, StderrProgress) and stage.label == "report"


def test_engine_options_with_and_without_force() -> None:
    studied = _options(study_options)
    assert "force" in studied and "up to date" in (studied["force"].help or "")
    said = _options(engine_options("Again."))
    assert said["force"].help == "Again."
    without = _options(engine_options(None))
    assert "force" not in without
    assert set(studied) - {"force"} == set(without) == set(said) - {"force"}


def test_the_commands_show_their_engine_options() -> None:
    runner = CliRunner()
    assert "--force" not in runner.invoke(cli, ["plan", "--help"]).output
    sweep = runner.invoke(cli, ["sweep", "--help"]).output
    assert "Compute every configuration again" in " ".join(sweep.split())
    for name in ("estimate", "track"):
        assert "--force" in runner.invoke(cli, [name, "--help"]).output


def test_eps_and_min_excitation_state_the_library_defaults() -> None:
    assert f"[default: {default_text(DEFAULT_EPS_M)}]" in (_options(eps_option)["eps_m"].help or "")
    track = CliRunner().invoke(cli, ["track", "--help"], terminal_width=400).output
    assert f"[default: {default_text(DEFAULT_MIN_EXCITATION_M)}]" in " ".join(track.split())


def test_emit_logs_options() -> None:
    options = _options(emit_logs_options)
    assert options["log_format"].default == "csv"
    assert options["emit_logs"].metavar == "DIR"


def _given(*decorators: Any, args: list[str]) -> dict[str, Any]:
    """The parameters a command with the ``decorators`` gets from ``args``."""
    seen: dict[str, Any] = {}

    def body(**params: Any) -> None:
        """A command body."""
        seen.update(params)

    for decorator in reversed(decorators):
        body = decorator(body)
    result = CliRunner().invoke(click.command()(body), args, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return seen


def test_estimate_config_of_the_options() -> None:
    given = _given(
        estimate_options,
        model_options,
        args=["--methods", "ols, nwls", "--eps", "5e-4", "--ci", "none", "--offsets", "fit"],
    )
    config = estimate_config(given, 3)
    assert (config.methods, config.eps_m, config.ci_level, config.offsets, config.jobs) == (
        ("ols", "nwls"),
        5e-4,
        None,
        "fit",
        3,
    )
    assert config.model == "k"
    assert estimate_config(given, 1, model="kb").model == "kb"


def test_report_config_of_the_options() -> None:
    given = _given(report_options, args=["--test", "signed-rank", "--dpi", "100", "--free-y"])
    config = report_config(given, 2)
    assert (config.test, config.dpi, config.free_y, config.jobs, config.by) == (
        "signed-rank",
        100,
        True,
        2,
        (),
    )
    assert report_config({**given, "by": ("subject",)}, 1).by == ("subject",)


def test_config_inputs(tmp_path: Path) -> None:
    assert config_inputs(None) == [] and config_inputs("") == []
    config = tmp_path / "lab.toml"
    config.write_text("seed = 3\n")
    (record,) = config_inputs(str(config))
    assert record == {"path": str(config), "sha256": hashlib.sha256(b"seed = 3\n").hexdigest()}
