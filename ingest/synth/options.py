"""The simulator configuration of a call: the one merge that ``dsest ingest synth``, ``dsest
run``, ``dsest plan``, the Python API (:func:`dsest.simulate`, :func:`dsest.run`,
:func:`dsest.plan`) and the bench scripts build their :class:`SynthConfig` with.

Each layer replaces the keys it names in the one before (docs/simulator.md):

1. the built-in H-MAN preset (:func:`~dsest.ingest.synth.preset.hman`);
2. a protocol preset (:data:`~dsest.ingest.synth.preset.PROTOCOLS`: paper, network, limb);
3. a configuration: a TOML file, or the same keys as a mapping;
4. overrides nested like the file (``{"protocol": {"repeats": 1}, "seed": 3}``). On the
   command line they are the ``--set KEY=VALUE`` assignments with the dedicated options
   (``--axes``, ``--k0``, ``--delays``, ``--repeats``, ``--duration``, ``--rate``,
   ``--seed``, ``--ideal``) over them: :func:`option_overrides`.

The result is validated: :class:`~dsest.errors.ConfigError` naming the key.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Iterable, Mapping
from typing import Any, TypeAlias

from dsest.errors import ConfigError
from dsest.ingest.synth.config import SynthConfig, load, merge, set_key, validate
from dsest.ingest.synth.preset import hman, with_protocol
from dsest.ingest.synth.schedule import parse_schedule
from dsest.units import parse_delays

__all__ = ["OPTION_NAMES", "ConfigSource", "config_from_options", "configure", "option_overrides"]

#: A configuration layer: None, the path of a TOML file, or the same keys as a mapping.
ConfigSource: TypeAlias = str | os.PathLike[str] | Mapping[str, Any] | None

#: The keywords of :func:`config_from_options`: the parameter names of the command line's
#: simulator options (``dsest ingest synth``, ``dsest run``).
OPTION_NAMES = (
    "protocol",
    "config",
    "axes",
    "k0",
    "delays",
    "repeats",
    "duration",
    "rate",
    "seed",
    "ideal",
    "set_values",
)


def configure(
    protocol: str = "paper", config: ConfigSource = None, overrides: Mapping[str, Any] | None = None
) -> SynthConfig:
    """The H-MAN preset with the protocol preset ``protocol``, then ``config`` (None, a TOML
    file or a mapping of its keys; validated on its own first), then ``overrides`` (keys
    nested as in the file); validated. ConfigError naming the key."""
    return validate(merge(_configured(protocol, config), overrides or {}))


def _configured(protocol: str, config: ConfigSource) -> SynthConfig:
    """Layers 1-3: the preset, the protocol preset and ``config`` (validated when given)."""
    base = with_protocol(hman(), protocol)
    if config is None:
        return base
    if isinstance(config, Mapping):
        return validate(merge(base, config))
    return load(os.fspath(config), base=base)


def _k0_list(text: str) -> list[float | str]:
    """``--k0``: numbers or schedules (``60>120@30``), comma-separated; checked by the config."""
    items = [item.strip() for item in text.split(",") if item.strip()]
    if not items:
        raise ConfigError("needs at least one value", key="k0")
    out: list[float | str] = []
    for item in items:
        schedule = parse_schedule(item, key="k0")
        out.append(schedule.initial if schedule.constant else schedule.text)
    return out


def _set_value(data: dict[str, Any], assignment: str) -> None:
    """Apply ``--set KEY=VALUE`` to ``data``: VALUE read as a TOML value, else as text."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"expected KEY=VALUE, got {assignment!r}", key="set_values")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    set_key(data, key, value)


def option_overrides(
    *,
    set_values: Iterable[str] | None = (),
    axes: str | None = None,
    k0: str | None = None,
    delays: str | None = None,
    repeats: int | None = None,
    duration: float | None = None,
    rate: float | None = None,
    seed: int | None = None,
    ideal: bool | None = None,
) -> dict[str, Any]:
    """The overrides (nested as in the TOML file) of the command line's simulator options:
    the ``set_values`` assignments (``axis.y.b1=30``), then the options that are not None:
    ``axes`` (``x,y``), ``k0`` (N/m or schedules, ``60,60>120@30``), ``delays`` (s or ms,
    ``0,80ms``), ``repeats``, ``duration`` (s), ``rate`` (Hz), ``seed``, ``ideal``."""
    data: dict[str, Any] = {}
    for assignment in set_values or ():
        _set_value(data, assignment)
    protocol: dict[str, Any] = dict(data.pop("protocol", {}) or {})
    if axes is not None:
        protocol["axes"] = [a.strip() for a in axes.split(",") if a.strip()]
    if k0 is not None:
        protocol["k0"] = _k0_list(k0)
    if delays is not None:
        protocol["delays_s"] = parse_delays(delays, "delays")
    if repeats is not None:
        protocol["repeats"] = repeats
    if protocol:
        data["protocol"] = protocol
    for key, value in (
        ("duration_s", duration),
        ("sample_rate_hz", rate),
        ("seed", seed),
        ("ideal", ideal),
    ):
        if value is not None:
            data[key] = value
    return data


def config_from_options(
    *,
    protocol: str | None = None,
    config: str | None = None,
    set_values: Iterable[str] | None = (),
    axes: str | None = None,
    k0: str | None = None,
    delays: str | None = None,
    repeats: int | None = None,
    duration: float | None = None,
    rate: float | None = None,
    seed: int | None = None,
    ideal: bool | None = None,
) -> SynthConfig:
    """The simulator configuration of the command line's options (:data:`OPTION_NAMES`):
    the ``protocol`` preset (None: paper), the ``config`` file (None or empty: none), then
    :func:`option_overrides` of the others; validated (ConfigError naming the key)."""
    base = _configured(protocol or "paper", config or None)  # its errors before the options'
    return validate(
        merge(
            base,
            option_overrides(
                set_values=set_values,
                axes=axes,
                k0=k0,
                delays=delays,
                repeats=repeats,
                duration=duration,
                rate=rate,
                seed=seed,
                ideal=ideal,
            ),
        )
    )
