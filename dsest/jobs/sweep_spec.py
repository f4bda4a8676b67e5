"""A parsed sweep: its factors, its configurations' swept values and their resolved
simulator configurations (the grid file itself is read by :mod:`dsest.jobs.sweep_grid`).

A sweep is the base simulator configuration (the H-MAN preset with the grid's ``[base]``
keys) and a list of factors; its configurations are the Cartesian product of the factors'
levels, the first factor slowest, numbered from 0 in that order.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from dsest.errors import ConfigError
from dsest.ingest.synth import config as synth_config
from dsest.ingest.synth.config import SynthConfig
from dsest.ingest.synth.preset import hman
from dsest.jobs.estimate import EstimateConfig


@dataclass(frozen=True)
class Factor:
    """One swept dimension: ``keys`` (dotted simulator keys: one for a ``[grid]`` key,
    several for a ``[[linked]]`` group or the ``[sample]``) and ``levels`` (one value per
    key in each level). ``kind``: ``grid``, ``linked`` or ``sample``."""

    keys: tuple[str, ...]
    levels: tuple[tuple[Any, ...], ...]
    kind: str = "grid"
    #: a ``[[linked]]`` group's ``name`` and one label per level (``labels``): the group is
    #: then summarised and drawn as that one text column, not key by key
    name: str | None = None
    labels: tuple[str, ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    """A parsed grid file: the base configuration data (nested, as a simulator TOML
    file), the factors in file order, the estimator options and where it came from."""

    base: Mapping[str, Any]
    factors: tuple[Factor, ...]
    estimate: EstimateConfig = field(default_factory=lambda: EstimateConfig(ci_level=None))
    source: str = ""

    @property
    def keys(self) -> tuple[str, ...]:
        """Every swept key, in factor order."""
        return tuple(k for f in self.factors for k in f.keys)

    @property
    def summary_keys(self) -> tuple[str, ...]:
        """The columns summarised and drawn: each swept key, but a named linked group's
        name in place of its keys."""
        return tuple(k for f in self.factors for k in ((f.name,) if f.name else f.keys))

    def labels(self, index: int) -> dict[str, str]:
        """The named groups' labels of configuration ``index`` (name -> label)."""
        out: dict[str, str] = {}
        for f in reversed(self.factors):
            index, level = divmod(index, len(f.levels))
            if f.name:
                out[f.name] = f.labels[level]
        return out

    @property
    def size(self) -> int:
        """The number of configurations: the product of the factors' level counts."""
        return math.prod(len(f.levels) for f in self.factors)

    def assignments(self) -> Iterator[dict[str, Any]]:
        """Each configuration's swept values (key -> value), the first factor slowest."""
        for combo in itertools.product(*(f.levels for f in self.factors)):
            out: dict[str, Any] = {}
            for factor, level in zip(self.factors, combo, strict=True):
                out.update(zip(factor.keys, level, strict=True))
            yield out


def grid_error(source: str, where: str, problem: str) -> ConfigError:
    """The error of a grid file: ``SOURCE: WHERE: PROBLEM``, key ``grid``."""
    return ConfigError(f"{source}: {where}: {problem}", key="grid")


def nest(assignments: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys back to a nested table (the shape a simulator TOML file has)."""
    out: dict[str, Any] = {}
    for key, value in assignments.items():
        synth_config.set_key(out, key, value)
    return out


def resolved_base(base: Mapping[str, Any]) -> SynthConfig:
    """The H-MAN preset with the grid's ``[base]`` keys, not validated."""
    return synth_config.merge(hman(), base)


def assignment_at(spec: SweepSpec, index: int) -> dict[str, Any]:
    """The swept values of configuration ``index`` (as :meth:`SweepSpec.assignments`
    gives them, without going through the others)."""
    levels = []
    for f in reversed(spec.factors):
        index, level = divmod(index, len(f.levels))
        levels.append((f, level))
    values: dict[str, Any] = {}
    for f, level in reversed(levels):
        values.update(zip(f.keys, f.levels[level], strict=True))
    return values


def configuration_at(spec: SweepSpec, index: int) -> SynthConfig:
    """Configuration ``index`` of ``spec``, resolved and validated, without building the
    others (ConfigError as :func:`dsest.jobs.sweep_parts.configurations`)."""
    return synth_config.validate(
        synth_config.merge(resolved_base(spec.base), nest(assignment_at(spec, index)))
    )


__all__ = [
    "Factor",
    "SweepSpec",
    "assignment_at",
    "configuration_at",
    "grid_error",
    "nest",
    "resolved_base",
]
