"""Every default of the command line is the library's: each option's default, and each
default its help states (``[default: 1e-4]``: the command line does not import the
numerical modules to start fast), equals the library constant or configuration default it
stands for. The map below names that value for every option of every command; an option
with a default it does not cover fails the test."""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Callable, Iterator
from typing import Any

import click
from click.testing import CliRunner

from dsest.cli.main import cli

#: click's marker of an option declared without a default (click >= 8.3; None before).
UNSET = click.Option(["--probe"]).default


@dataclasses.dataclass(frozen=True)
class Lib:
    """The library's ``value``, which ``read`` of the option's default must give."""

    value: Any
    read: Callable[[Any], Any] = lambda shown: shown


@dataclasses.dataclass(frozen=True)
class Words:
    """A default the help describes in words: the option passes None on, and the library's
    own default (``value``) applies."""

    value: Any


def _field(cls: type, name: str) -> Any:
    """The default of the dataclass field ``name`` of ``cls``."""
    (found,) = [f for f in dataclasses.fields(cls) if f.name == name]
    if found.default_factory is not dataclasses.MISSING:
        return found.default_factory()
    return found.default


def _parameter(function: Callable[..., Any], name: str) -> Any:
    """The default of ``function``'s parameter ``name``."""
    return inspect.signature(function).parameters[name].default


def _split(text: str) -> tuple[str, ...]:
    return tuple(m.strip() for m in text.split(",") if m.strip())


def _same(source: Any, *names: str) -> dict[str, Lib | Words]:
    """The options named as fields of the dataclass ``source`` (or as parameters of the
    function ``source``) whose defaults are those fields' (parameters') defaults."""
    default = _field if dataclasses.is_dataclass(source) else _parameter
    return {name: Lib(default(source, name)) for name in names}


def library_defaults() -> dict[str, dict[str, Lib | Words]]:
    """Per command, per option (its parameter name): the library value of its default."""
    from dsest import api
    from dsest.cli.plan import parse_counts
    from dsest.engine import SLURM_DEFAULTS, EngineSpec
    from dsest.jobs.estimate import EstimateConfig
    from dsest.jobs.ingest_logs import IngestConfig, ingest_files
    from dsest.jobs.plan import PlanSpec
    from dsest.jobs.plan import plan as plan_job
    from dsest.jobs.report import ReportConfig
    from dsest.jobs.run import run_dir
    from dsest.jobs.sweep import sweep as sweep_job
    from dsest.jobs.synth import synth_file
    from dsest.jobs.track import TrackConfig
    from dsest.units import parse_delay

    slurm = ("workers", "cores_per_worker", "memory", "walltime")
    engine = {
        **_same(EngineSpec, "scheduler"),
        **{name: Lib(SLURM_DEFAULTS[name]) for name in slurm},
        "queue": Words(_field(EngineSpec, "queue")),
    }
    model = ("offsets", "model", "velocity_window_s")
    estimate = {
        **_same(EstimateConfig, "eps_m", "ci_level", *model),
        "methods": Lib(_field(EstimateConfig, "methods"), _split),
        # --ci cycles|none: intervals or not; the library gives them unless ci_level is None
        "ci": Lib(
            _field(EstimateConfig, "ci_level") is not None,
            lambda ci: {"cycles": True, "none": False}[ci],
        ),
    }
    report = {
        **_same(ReportConfig, "test", "alpha", "p_adjust", "vector", "dpi", "free_y"),
        "observer": Words(_field(ReportConfig, "observer")),
    }
    logs = {
        **_same(IngestConfig, "max_gap_s", "drift", "history", "jobs"),
        "trial_id": Words(_parameter(ingest_files, "trial_id")),
        "rate_hz": Words(_field(IngestConfig, "rate_hz")),
        "max_delay_s": Lib(
            _field(IngestConfig, "max_delay_s"), lambda text: parse_delay(text, "max_delay_s")
        ),
    }
    return {
        "estimate": {**estimate, **engine, **_same(EstimateConfig, "jobs", "contact")},
        "track": {
            **_same(
                TrackConfig,
                "tau_s",
                "rate_hz",
                "eps_m",
                "min_excitation_m",
                "jobs",
                "contact",
                *model,
            ),
            "methods": Lib(_field(TrackConfig, "methods"), _split),
            "idle_timeout_s": Words(_field(TrackConfig, "idle_timeout_s")),
            "reference": Words(_field(TrackConfig, "reference")),
            **engine,
        },
        "run": {
            **_same(run_dir, "log_format", "jobs"),
            **estimate,
            **report,
            **_same(EstimateConfig, "contact"),
        },
        "report": {**report, **_same(ReportConfig, "jobs")},
        "ingest synth": _same(synth_file, "log_format", "jobs"),
        **{f"ingest {fmt}": logs for fmt in ("csv", "mcap", "mat", "rosbag")},
        "plan": {
            **_same(PlanSpec, "method", "target", "alpha", "experiments", "axis"),
            "delay_s": Lib(
                _parameter(api.plan, "delay_s"), lambda text: parse_delay(text, "delay_s")
            ),
            "repeats": Lib(_field(PlanSpec, "repeats"), parse_counts),
            "durations_s": Words(_field(PlanSpec, "durations_s")),
            **_same(plan_job, "dpi"),
            **_same(EngineSpec, "jobs"),
            **engine,
        },
        "sweep": {
            "chunk": Words(_parameter(sweep_job, "chunk")),
            **_same(sweep_job, "dpi"),
            **_same(EngineSpec, "jobs"),
            **engine,
        },
        "info": {},
    }


def commands(group: click.Group = cli, path: str = "") -> Iterator[tuple[str, click.Command]]:
    """Every command of the ``dsest`` group, by its path (``ingest csv``)."""
    ctx = click.Context(group)
    for name in group.list_commands(ctx):
        command = group.get_command(ctx, name)  # the commands load lazily
        assert command is not None
        full = f"{path} {name}".strip()
        if isinstance(command, click.Group):
            yield from commands(command, full)
        else:
            yield full, command


def stated(option: click.Option) -> str | None:
    """The default the help of ``option`` states (``[default: 1e-4]``), or None."""
    found = re.search(r"\[default: ([^\]]+)\]", option.help or "")
    return None if found is None else found.group(1)


def _value(text: str) -> Any:
    """A default stated in the help as the value it names: a number, else the text."""
    try:
        return float(text)
    except ValueError:
        return text


def test_every_default_of_every_command_is_the_librarys() -> None:
    library = library_defaults()
    seen = set()
    problems = []
    for name, command in commands():
        seen.add(name)
        assert name in library, f"dsest {name}: no entry in the map of library defaults"
        for option in command.params:
            if not isinstance(option, click.Option) or not option.expose_value:
                continue
            default = None if option.default is UNSET else option.default
            text = stated(option)
            if default is None and text is None:
                continue  # no default: the option is not given unless the user gives it
            where = f"dsest {name} {max(option.opts, key=len)}"
            entry = library[name].get(option.name or "")
            if entry is None:
                problems.append(
                    f"{where}: default {default if text is None else text!r} "
                    "not in the map of library defaults"
                )
            elif isinstance(entry, Words):
                if default is not None or text is None or " " not in text:
                    problems.append(
                        f"{where}: mapped as a default in words, but it has the "
                        f"default {default!r} (help: {text!r})"
                    )
            else:
                shown = default if default is not None else _value(text)
                if entry.read(shown) != entry.value:
                    problems.append(
                        f"{where}: default {shown!r} reads as "
                        f"{entry.read(shown)!r}; the library's is {entry.value!r}"
                    )
    assert seen == set(library), f"commands in the map but not in dsest: {set(library) - seen}"
    assert problems == []


def test_the_map_holds_no_option_that_has_gone() -> None:
    """An option removed from a command (or renamed) is removed from the map too."""
    library = library_defaults()
    for name, command in commands():
        names = {p.name for p in command.params if isinstance(p, click.Option)}
        assert set(library[name]) <= names, (name, set(library[name]) - names)


def test_the_simulator_options_are_the_ones_the_library_reads() -> None:
    """``dsest ingest synth`` and ``dsest run`` add the simulator options whose values
    :func:`dsest.ingest.synth.options.config_from_options` reads, under its names."""
    from dsest.ingest.synth.options import OPTION_NAMES, config_from_options

    keywords = set(inspect.signature(config_from_options).parameters)
    assert keywords == set(OPTION_NAMES)
    for name, command in commands():
        if name in ("ingest synth", "run"):
            assert set(OPTION_NAMES) <= {p.name for p in command.params}, name


def constant_readers() -> dict[str, list[Any]]:
    """Per constant of the numpy-free defaults modules (which the command line reads):
    the library defaults that must equal it (each configuration's and job's own)."""
    from dsest import api
    from dsest.engine import EngineSpec
    from dsest.estimators import sample_masks
    from dsest.ingest.synth import config as synth_config
    from dsest.ingest.synth.config import SynthConfig
    from dsest.jobs.estimate import EstimateConfig
    from dsest.jobs.ingest_logs import IngestConfig
    from dsest.jobs.plan import PlanSpec
    from dsest.jobs.plan import plan as plan_job
    from dsest.jobs.report import ReportConfig
    from dsest.jobs.run import run_dir
    from dsest.jobs.sweep import sweep as sweep_job
    from dsest.jobs.synth import synth_file
    from dsest.jobs.track import TrackConfig

    jobs = [_field(c, "jobs") for c in (EngineSpec, EstimateConfig, TrackConfig, IngestConfig)]
    jobs += [_field(ReportConfig, "jobs"), _parameter(run_dir, "jobs")]
    jobs += [_parameter(synth_file, "jobs"), _parameter(api.plan, "jobs")]
    return {
        "DEFAULT_JOBS": jobs,
        "DEFAULT_OFFSETS": [_field(EstimateConfig, "offsets"), _field(TrackConfig, "offsets")],
        "DEFAULT_CONTACT": [_field(EstimateConfig, "contact"), sample_masks.CONTACT_OFF],
        "CONTACT_MODES": [sample_masks.CONTACT_CHOICES],
        # --ci cycles: intervals, which the library gives unless ci_level is None
        "DEFAULT_CI": ["cycles" if _field(EstimateConfig, "ci_level") is not None else "none"],
        "DEFAULT_CI_LEVEL": [_field(EstimateConfig, "ci_level")],
        "DEFAULT_VELOCITY_WINDOW_S": [_field(EstimateConfig, "velocity_window_s")]
        + [_field(TrackConfig, "velocity_window_s")],
        "DEFAULT_EPS_M": [_field(EstimateConfig, "eps_m"), _field(TrackConfig, "eps_m")],
        "DEFAULT_MIN_EXCITATION_M": [_field(TrackConfig, "min_excitation_m")],
        "DEFAULT_RATE_HZ": [_field(TrackConfig, "rate_hz")],
        "DEFAULT_TAU_S": [_field(TrackConfig, "tau_s")],
        "DEFAULT_MAX_GAP_S": [_field(IngestConfig, "max_gap_s")],
        "DEFAULT_MAX_DELAY_S": [_field(IngestConfig, "max_delay_s")],
        "DEFAULT_TEST": [_field(ReportConfig, "test")],
        "DEFAULT_ALPHA": [_field(ReportConfig, "alpha"), _field(PlanSpec, "alpha")],
        "DEFAULT_P_ADJUST": [_field(ReportConfig, "p_adjust")],
        "DEFAULT_VECTOR": [_field(ReportConfig, "vector")],
        "DEFAULT_REPORT_DPI": [_field(ReportConfig, "dpi")],
        "DEFAULT_PLAN_METHOD": [_field(PlanSpec, "method"), _parameter(api.plan, "method")],
        "DEFAULT_PLAN_POWER": [_field(PlanSpec, "target"), _parameter(api.plan, "power")],
        "DEFAULT_PLAN_DELAY_S": [_parameter(api.plan, "delay_s")],
        "DEFAULT_PLAN_REPEATS": [_field(PlanSpec, "repeats"), _parameter(api.plan, "repeats")],
        "DEFAULT_PLAN_EXPERIMENTS": [_field(PlanSpec, "experiments")],
        "DEFAULT_PLAN_AXIS": [_field(PlanSpec, "axis"), _parameter(api.plan, "axis")],
        "DEFAULT_PLAN_DPI": [_parameter(plan_job, "dpi"), _parameter(api.plan, "dpi")],
        "DEFAULT_SWEEP_DPI": [_parameter(sweep_job, "dpi")],
        "DEFAULT_HISTORY": [_field(IngestConfig, "history")],
        "DEFAULT_DRIFT": [_field(IngestConfig, "drift")],
        "DEFAULT_LOG_FORMAT": [_parameter(run_dir, "log_format")]
        + [_parameter(synth_file, "log_format")],
        # the simulator's trial length: the preset's (the paper's protocol) and a config's
        "DEFAULT_DURATION_S": [synth_config.load().duration_s, _field(SynthConfig, "duration_s")],
    }


def test_the_defaults_constants_are_the_library_defaults() -> None:
    """The constants the command line takes its defaults from are the library's defaults:
    changing one changes both, and a library default that leaves its constant fails."""
    from dsest.estimators import defaults as estimators
    from dsest.ingest import defaults as ingest
    from dsest.jobs import defaults as jobs

    readers = constant_readers()
    names = [(module, name) for module in (estimators, ingest, jobs) for name in module.__all__]
    assert {name for _, name in names} == set(readers)  # every constant, each in one module
    assert len(names) == len(readers)
    for module, name in names:
        for value in readers[name]:
            assert value == getattr(module, name), (module.__name__, name, value)


def test_the_help_prose_states_the_library_defaults() -> None:
    """The defaults that a command's help states in words: estimate's velocity window and
    confidence level, the trial length plan's ``--duration`` falls back to."""
    from dsest.ingest.synth import config as synth_config
    from dsest.jobs.estimate import EstimateConfig

    def shown(*args: str) -> str:
        output = CliRunner().invoke(cli, [*args, "--help"], terminal_width=400).output
        return " ".join(output.split())

    estimate = shown("estimate")
    window_ms = _field(EstimateConfig, "velocity_window_s") * 1000
    assert f"--velocity-window, {window_ms:g} ms by default)" in estimate
    assert f"({_field(EstimateConfig, 'ci_level') * 100:g} % by default)" in estimate
    duration = f"[default: the simulator's, {synth_config.load().duration_s:g} s, or --config's]"
    assert duration in shown("plan")
