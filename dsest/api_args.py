"""The keyword arguments of :mod:`dsest.api`, checked: each a :class:`ConfigError` naming
the keyword when it is not what the function takes, and the job configurations they make
(estimate, track, report, simulator, engine); also how a call is shown in the provenance.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any, TypedDict

import polars as pl
import pyarrow as pa

from dsest import provenance
from dsest.api_tables import LABEL, PathArg, path_arg
from dsest.errors import ConfigError
from dsest.estimators.defaults import DEFAULT_CONTACT, DEFAULT_TAU_S

if TYPE_CHECKING:  # (the job modules are imported by the calls that run them)
    from dsest.estimators.robot import RobotDynamics
    from dsest.ingest.synth.config import SynthConfig
    from dsest.jobs.estimate import EstimateConfig
    from dsest.jobs.report import ReportConfig
    from dsest.jobs.track import TrackConfig


__all__ = [
    "ModelKeywords",
    "Shown",
    "call_text",
    "engine_of",
    "estimate_config_of",
    "integer_arg",
    "methods_arg",
    "model_keywords",
    "number_arg",
    "optional_number_arg",
    "rekeyed",
    "report_config_of",
    "selection_keywords",
    "selection_shown",
    "shown_as",
    "string_arg",
    "synth_config_of",
    "track_config_of",
]


def number_arg(value: Any, key: str) -> float:
    """A number (int or float, not bool) as a float; ConfigError naming ``key`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"must be a number, got {value!r}", key=key)
    return float(value)


def optional_number_arg(value: Any, key: str) -> float | None:
    """None, or a number as :func:`number_arg` checks it."""
    return None if value is None else number_arg(value, key)


def integer_arg(value: Any, key: str) -> int:
    """An integer (not bool); ConfigError naming ``key`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"must be an integer, got {value!r}", key=key)
    return value


def string_arg(value: Any, key: str) -> str:
    """A string (a choice the job checks); ConfigError naming ``key`` otherwise."""
    if not isinstance(value, str):
        raise ConfigError(f"must be a string, got {value!r}", key=key)
    return value


def methods_arg(value: Any) -> tuple[str, ...]:
    """``"naive,nwls"``, ``"nwls"`` or a sequence of names."""
    if isinstance(value, str):
        return tuple(m.strip() for m in value.split(",") if m.strip())
    if isinstance(value, Sequence) and all(isinstance(m, str) for m in value):
        return tuple(value)
    raise ConfigError(f"must be method names (e.g. ['ols', 'nwls']), got {value!r}", key="methods")


def call_text(name: str, *args: str, **kwargs: Any) -> str:
    """The call as it would be typed, for the provenance's ``command``."""
    parts = [*args, *(f"{k}={v!r}" for k, v in kwargs.items())]
    return f"dsest.{name}({', '.join(parts)})"


def shown_as(value: Any, key: str) -> str:
    """A table argument as the call shows it: ``<KEY DataFrame>`` in memory, the path's repr."""
    return (
        LABEL.format(key) if isinstance(value, pl.DataFrame | pa.Table) else repr(os.fspath(value))
    )


@contextlib.contextmanager
def rekeyed(old: str, new: str) -> Iterator[None]:
    """A ConfigError about the job's parameter ``old`` names this module's keyword ``new``."""
    try:
        yield
    except ConfigError as exc:
        if exc.key != old:
            raise
        raise type(exc)(exc.problem, key=new) from None


def estimate_config_of(
    methods: str | Sequence[str],
    offsets: str,
    ci_level: float | None,
    eps_m: float,
    jobs: int,
    model: str,
    robot: str | os.PathLike[str] | None,
    velocity_window_s: float | None = None,
    select: str | None = None,
    contact: str | None = None,
) -> EstimateConfig:
    """The EstimateConfig of :func:`estimate`'s (and :func:`run`'s) keywords, each checked."""
    from dsest.jobs.estimate import EstimateConfig  # start-up time: loaded by the call

    return EstimateConfig(
        methods=methods_arg(methods),
        offsets=string_arg(offsets, "offsets"),
        ci_level=optional_number_arg(ci_level, "ci_level"),
        eps_m=number_arg(eps_m, "eps_m"),
        jobs=integer_arg(jobs, "jobs"),
        **model_keywords(model, velocity_window_s, robot),
        **selection_keywords(select, contact),
    )


def track_config_of(
    methods: str | Sequence[str],
    tau_s: float | None,
    window_s: float | None,
    rate_hz: float,
    eps_m: float,
    min_excitation_m: float,
    reference: bool | None,
    offsets: str,
    jobs: int,
    model: str,
    velocity_window_s: float | None,
    robot: str | os.PathLike[str] | None,
    select: str | None = None,
    contact: str | None = None,
) -> TrackConfig:
    """The TrackConfig of :func:`track`'s keywords, each checked (neither ``tau_s`` nor
    ``window_s``: the default time constant)."""
    from dsest.jobs.track import TrackConfig  # start-up time: loaded by the call

    if tau_s is None and window_s is None:
        tau_s = DEFAULT_TAU_S
    if reference is not None and not isinstance(reference, bool):
        raise ConfigError(f"must be True, False or None, got {reference!r}", key="reference")
    return TrackConfig(
        methods=methods_arg(methods),
        tau_s=optional_number_arg(tau_s, "tau_s"),
        window_s=optional_number_arg(window_s, "window_s"),
        rate_hz=number_arg(rate_hz, "rate_hz"),
        eps_m=number_arg(eps_m, "eps_m"),
        min_excitation_m=number_arg(min_excitation_m, "min_excitation_m"),
        reference=reference,
        offsets=string_arg(offsets, "offsets"),
        jobs=integer_arg(jobs, "jobs"),
        **model_keywords(model, velocity_window_s, robot),
        **selection_keywords(select, contact),
    )


class SelectionKeywords(TypedDict):
    """The selection's fields of an estimate's or a track's configuration."""

    select: str | None
    contact: str


def selection_keywords(select: str | None, contact: str | None) -> SelectionKeywords:
    """The keywords ``select`` (None: no selection; the trials' own ``select`` applies)
    and ``contact`` (None: ``"off"``) of :func:`estimate`, :func:`track` and :func:`run`,
    checked as strings (the configuration checks their values), as the configuration's
    fields."""
    return SelectionKeywords(
        select=None if select is None else string_arg(select, "select"),
        contact=DEFAULT_CONTACT if contact is None else string_arg(contact, "contact"),
    )


def selection_shown(select: str | None, contact: str) -> dict[str, str]:
    """The selection's keywords as a call shows them: those given only (a call without a
    selection shows what it always did)."""
    out = {} if select is None else {"select": select}
    if contact != DEFAULT_CONTACT:
        out["contact"] = contact
    return out


class ModelKeywords(TypedDict):
    """The model's fields of an estimate's or a track's configuration."""

    model: str
    velocity_window_s: float
    robot: tuple[tuple[str, RobotDynamics], ...] | None


def model_keywords(
    model: str, velocity_window_s: float | None, robot: str | os.PathLike[str] | None
) -> ModelKeywords:
    """The keywords ``model``, ``velocity_window_s`` (None: the default window) and
    ``robot`` (None: no robot dynamics) of :func:`estimate`, :func:`track` and :func:`run`,
    checked in that order, as the configuration's fields."""
    from dsest.jobs.estimate import (  # start-up time: loaded by the call
        robot_dynamics,
        velocity_window,
    )

    name = string_arg(model, "model")
    return ModelKeywords(
        model=name,
        velocity_window_s=velocity_window(
            name, optional_number_arg(velocity_window_s, "velocity_window_s")
        ),
        robot=None if robot is None else robot_dynamics(robot),
    )


def report_config_of(
    test: str,
    alpha: float,
    p_adjust: str,
    vector: str,
    dpi: int,
    free_y: bool,
    observer: str | None,
    jobs: int,
    by: Sequence[str] = (),
) -> ReportConfig:
    """The ReportConfig of :func:`report`'s (and :func:`run`'s) keywords, each checked."""
    from dsest.jobs.report import ReportConfig  # start-up time: loaded by the call

    for key, choice in (("test", test), ("p_adjust", p_adjust), ("vector", vector)):
        string_arg(choice, key)
    if not isinstance(free_y, bool):
        raise ConfigError(f"must be True or False, got {free_y!r}", key="free_y")
    if observer is not None:
        string_arg(observer, "observer")
    if isinstance(by, str) or not all(isinstance(k, str) for k in by):
        raise ConfigError(f"must be a list of partition keys, got {by!r}", key="by")
    return ReportConfig(
        test=test,
        alpha=number_arg(alpha, "alpha"),
        vector=vector,
        dpi=integer_arg(dpi, "dpi"),
        jobs=integer_arg(jobs, "jobs"),
        p_adjust=p_adjust,
        free_y=free_y,
        observer=observer,
        by=tuple(by),
    )


def synth_config_of(
    config: PathArg | Mapping[str, Any] | None, protocol_preset: str, overrides: Mapping[str, Any]
) -> tuple[SynthConfig, list[dict[str, str]], list[str]]:
    """The simulator configuration of ``config`` (None, a TOML path or a dict) under
    ``protocol_preset`` with ``overrides`` on top (validated; ConfigError by key), by the
    one merge of :func:`dsest.ingest.synth.options.configure`; also the input records (a
    file's path and SHA-256) and how ``config`` is shown in the call."""
    from dsest.ingest.synth.options import configure  # start-up time: loaded by the call
    from dsest.ingest.synth.preset import PROTOCOLS  # start-up time: loaded by the call

    if not isinstance(protocol_preset, str) or protocol_preset not in PROTOCOLS:
        raise ConfigError(
            f"must be one of {', '.join(PROTOCOLS)}, got {protocol_preset!r}", key="protocol_preset"
        )
    for key in overrides:
        if "." in key:
            section, _, rest = key.partition(".")
            raise ConfigError(
                f"dotted keys are the command line's --set form; pass the "
                f"section as a dict: {section}={{{rest.split('.')[0]!r}: …}}",
                key=key,
            )
    if config is None:
        return configure(protocol_preset, None, overrides), [], []
    if isinstance(config, Mapping):
        return configure(protocol_preset, config, overrides), [], [repr(dict(config))]
    path = path_arg(config, "config")
    cfg = configure(protocol_preset, path, overrides)
    return cfg, [provenance.input_record(path)], [repr(path)]


def engine_of(scheduler: str, jobs: int) -> Any:
    """The engine of ``scheduler`` (``local``, ``dask://HOST:PORT`` or ``slurm``) and ``jobs``."""
    from dsest.engine import EngineSpec  # start-up time: loaded by the call

    return EngineSpec(scheduler=string_arg(scheduler, "scheduler"), jobs=integer_arg(jobs, "jobs"))


class Shown(str):
    """A label that shows as itself in a call (``<samples DataFrame>``, ``'trials.parquet'``)."""

    def __repr__(self) -> str:
        return str(self)
