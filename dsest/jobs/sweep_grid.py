"""The grid file of ``dsest sweep`` (docs/sweeps.md): read, check and parse it into a
:class:`~dsest.jobs.sweep_spec.SweepSpec`.

``[base]`` is a simulator configuration (the keys of docs/simulator.md, over the built-in
H-MAN preset), ``[grid]`` maps keys to lists of levels (their Cartesian product),
``[[linked]]`` tables vary several keys together (element by element), ``[sample]`` draws
``n`` random points from ranges with its own seed; ``[estimate]`` sets the estimators.
Every error is a :class:`~dsest.errors.ConfigError` with key ``grid`` naming the file and
the place in it, raised before any work.
"""

from __future__ import annotations

import json
import math
import tomllib
import zlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dsest.errors import ConfigError
from dsest.ingest.synth import config as synth_config
from dsest.jobs.estimate import EstimateConfig
from dsest.jobs.sweep_costs import check_configurations, check_count
from dsest.jobs.sweep_spec import Factor, SweepSpec, grid_error, nest, resolved_base
from dsest.stats.summary import SUMMARY_COLUMNS
from dsest.tomlschema import ANYTHING, TABLE, Array, Dialect, Integer, Key, Table

#: The grid file's top-level tables (docs/sweeps.md).
GRID = Table(
    Key(
        "base",
        TABLE,
        default={},
        wrong="must be a table of simulator keys",
        help="a simulator configuration over the H-MAN preset (docs/simulator.md)",
    ),
    Key(
        "grid",
        TABLE,
        default={},
        wrong="must be a table of keys and lists of levels",
        help="simulator keys and their levels: every combination is a configuration",
    ),
    Key(
        "linked",
        Array(tables=True),
        default=[],
        wrong="must be tables [[linked]] of keys and lists",
        help="keys varied together, element by element; a name and labels optional",
    ),
    Key(
        "sample",
        TABLE,
        wrong="must be a table with n, seed and [sample.ranges]",
        help="n random points drawn from ranges",
    ),
    Key("estimate", TABLE, default={}, wrong="must be a table", help="the estimators"),
    unknown="unknown table (known: {known})",
)
#: ``[sample]``: the draws (``ranges``: key = ``[low, high]``, uniform, ``{log = [low,
#: high]}`` or ``{choice = [...]}``, each key from its own stream of ``seed``).
SAMPLE = Table(
    Key(
        "n",
        Integer(minimum=1),
        required="must be an integer >= 1, got None",
        help="configurations drawn",
    ),
    Key("seed", Integer(minimum=0), default=0, help="seed of the draws"),
    Key("ranges", TABLE, default={}, help="the sampled keys and their distributions"),
)
#: ``[estimate]``: EstimateConfig's fields, checked by it; intervals are not computed in a
#: sweep.
ESTIMATE = Table(
    Key("methods", ANYTHING, help="the estimators fitted: a name or a list (default: all)"),
    Key("eps_m", ANYTHING, unit=" m", help="the NWLS weights' floor"),
    Key("offsets", ANYTHING, help="start (the paper's) or fit"),
)
GRID_TABLES = GRID.names
ESTIMATE_KEYS = ESTIMATE.names
#: How a grid file's problems read: ``grid: FILE: [sample] n: must be an integer >= 1,
#: got 0``.
_WORDS = {
    "integer_minimum": "must be an integer >= {minimum}, got {got}",
    "minimum": "must be an integer >= {minimum}, got {got}",
}
#: Distributions of ``[sample.ranges]``: ``[low, high]`` is uniform.
DISTRIBUTIONS = ("uniform", "log", "choice")
#: Names a linked group may not take (the results table's own columns).
RESERVED = ("config", "config_hash", "status", "error", *SUMMARY_COLUMNS)


def _flatten(
    table: Mapping[str, Any], prefix: str = "", stop: Callable[[Any], bool] = lambda v: False
) -> dict[str, Any]:
    """Dotted keys of a nested table (``{"axis": {"x": {"m1": v}}}`` -> ``axis.x.m1``);
    a value for which ``stop`` is true is a leaf even when it is a table."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and not stop(value):
            out.update(_flatten(value, f"{name}.", stop))
        else:
            out[name] = value
    return out


def _check_key(source: str, where: str, base: Mapping[str, Any], key: str, value: Any) -> None:
    """Refuse a swept key the simulator does not know, or a level it refuses."""
    try:
        synth_config.validate(synth_config.merge(resolved_base(base), nest({key: value})))
    except ConfigError as exc:
        raise grid_error(source, f"{where} {key} = {json.dumps(value)}", str(exc)) from None


def _levels(source: str, where: str, key: str, value: Any, distinct: bool = True) -> list[Any]:
    if not isinstance(value, list) or not value:
        raise grid_error(
            source, f"{where} {key}", "must be a non-empty list of levels, e.g. [0.0, 0.1]"
        )
    seen = [json.dumps(v, sort_keys=True) for v in value]
    if distinct and len(set(seen)) != len(seen):
        raise grid_error(source, f"{where} {key}", f"has repeated levels {value}")
    return list(value)


def _distribution(value: Any) -> bool:
    return isinstance(value, Mapping) and len(value) == 1 and next(iter(value)) in DISTRIBUTIONS


def _draw(source: str, key: str, spec: Any, n: int, seed: int) -> list[Any]:
    """``n`` values of one sampled key from its own stream (keyed by the seed and the key's
    name, so adding a key or raising n leaves the other draws as they were)."""
    rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
    where = f"[sample.ranges] {key}"
    kind, args = ("uniform", spec) if isinstance(spec, list) else next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(args, list) or not args:
            raise grid_error(source, where, "choice needs a non-empty list of values")
        return [args[int(i)] for i in rng.integers(0, len(args), size=n)]
    if (
        not isinstance(args, list)
        or len(args) != 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in args)
        or not args[0] < args[1]
    ):
        raise grid_error(
            source,
            where,
            "needs a range [low, high] of numbers with low < high "
            "(or {log = [low, high]}, {choice = [...]})",
        )
    low, high = float(args[0]), float(args[1])
    if kind == "log":
        if low <= 0:
            raise grid_error(source, where, "a log-uniform range needs low > 0")
        return [float(v) for v in np.exp(rng.uniform(np.log(low), np.log(high), size=n))]
    return [float(v) for v in rng.uniform(low, high, size=n)]


def parse_grid(data: Mapping[str, Any], source: str = "grid") -> SweepSpec:
    """A :class:`SweepSpec` from a grid file's tables (``source`` names it in errors).

    Raises :class:`ConfigError` (key ``grid``) for an unknown table, a key the simulator
    does not know, a level it refuses, empty or repeated levels, linked lists of unequal
    length, a key swept twice, a bad range, a sweep with no factor, or more
    configurations than the memory holds (:func:`check_count`: counted from the lists'
    lengths and ``[sample] n`` before any level is checked or drawn).
    """
    dialect = _dialect(source)
    GRID.check_known(data, "", dialect)
    base: dict[str, Any] = GRID["base"].get(data, "", dialect)
    try:
        synth_config.validate(resolved_base(base))
    except ConfigError as exc:
        raise grid_error(source, "[base]", str(exc)) from None
    _precount(data, source, base)
    factors: list[Factor] = []
    grid: dict[str, Any] = GRID["grid"].get(data, "", dialect)
    for key, value in _flatten(grid).items():
        levels = _levels(source, "[grid]", key, value)
        for level in levels:
            _check_key(source, "[grid]", base, key, level)
        factors.append(Factor((key,), tuple((v,) for v in levels)))
    linked: list[Mapping[str, Any]] = GRID["linked"].get(data, "", dialect)
    for i, table in enumerate(linked, 1):
        table = dict(table)
        name, labels = table.pop("name", None), table.pop("labels", None)
        flat = _flatten(table)
        where = f"[[linked]] #{i}"
        if not flat:
            raise grid_error(source, where, "has no keys")
        lists = {k: _levels(source, where, k, v, distinct=False) for k, v in flat.items()}
        lengths = {len(v) for v in lists.values()}
        if len(lengths) != 1:
            raise grid_error(
                source,
                where,
                "its lists vary together, element by element, "
                f"so they need equal lengths (got {sorted(lengths)})",
            )
        rows = tuple(zip(*lists.values(), strict=True))
        texts = [json.dumps(row) for row in rows]
        if len(set(texts)) != len(texts):
            raise grid_error(
                source, where, "has repeated levels (two columns of its lists are the same)"
            )
        for row in rows:
            try:
                synth_config.validate(
                    synth_config.merge(
                        resolved_base(base), nest(dict(zip(lists, row, strict=True)))
                    )
                )
            except ConfigError as exc:
                raise grid_error(
                    source, f"{where} {dict(zip(lists, row, strict=True))}", str(exc)
                ) from None
        factors.append(
            Factor(
                tuple(lists), rows, "linked", *_group_labels(source, where, name, labels, len(rows))
            )
        )
    sample = data.get("sample")
    if sample is not None:
        factors.append(
            _sample_factor(source, dialect, base, GRID["sample"].check(sample, "", dialect))
        )
    keys = [k for f in factors for k in f.keys] + [f.name for f in factors if f.name]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise grid_error(source, twice[0], "is swept twice (in [grid], [[linked]] or [sample])")
    if not factors:
        raise grid_error(
            source, "[grid]", "no key to sweep: give [grid], [[linked]] or [sample] keys"
        )
    estimate = _estimate_options(source, dialect, GRID["estimate"].get(data, "", dialect))
    spec = SweepSpec(base, tuple(factors), estimate, source)
    check_count(spec)
    return spec


def _precount(data: Mapping[str, Any], source: str, base: Mapping[str, Any]) -> None:
    """The size guard on the grid file's tables as given: the product of the ``[grid]``
    lists' and ``[[linked]]`` groups' lengths and ``[sample] n`` (whatever is malformed is
    left to the checks that name it)."""
    counts: list[int] = []
    grid = data.get("grid", {})
    if isinstance(grid, Mapping):
        counts += [len(v) for v in _flatten(grid).values() if isinstance(v, list) and v]
    linked = data.get("linked", [])
    for table in linked if isinstance(linked, list) else []:
        if isinstance(table, Mapping):
            lists = [
                v
                for k, v in _flatten(table).items()
                if k not in ("name", "labels") and isinstance(v, list) and v
            ]
            counts += [min(len(v) for v in lists)] if lists else []
    sample = data.get("sample")
    n = sample.get("n") if isinstance(sample, Mapping) else None
    if isinstance(n, int) and not isinstance(n, bool) and n >= 1:
        counts.append(n)
    if counts:
        check_configurations(
            source,
            "[sample] n" if isinstance(n, int) and len(counts) == 1 else "[grid]",
            math.prod(counts),
            resolved_base(base),
            " x ".join(f"{c:,}" for c in counts) + " levels",
        )


def _group_labels(
    source: str, where: str, name: Any, labels: Any, levels: int
) -> tuple[str | None, tuple[str, ...]]:
    """A linked group's ``name`` and ``labels`` (both or neither; a label per level)."""
    if name is None and labels is None:
        return None, ()
    if not isinstance(name, str) or not name or "." in name or name in RESERVED:
        raise grid_error(
            source,
            f"{where} name",
            f"must be a column name without dots, not one of {', '.join(RESERVED)}, got {name!r}",
        )
    if (
        not isinstance(labels, list)
        or len(labels) != levels
        or not all(isinstance(v, str) for v in labels)
        or len(set(labels)) != levels
    ):
        raise grid_error(
            source, f"{where} labels", f"needs {levels} distinct texts, one per level of the group"
        )
    return name, tuple(labels)


def _sample_factor(
    source: str, dialect: Dialect, base: Mapping[str, Any], sample: Mapping[str, Any]
) -> Factor:
    """The ``[sample]`` factor: ``n`` draws of each key of ``[sample.ranges]``, each level
    of a key checked by the simulator at its smallest and largest draw (or each choice)."""
    SAMPLE.check_known(sample, "[sample]", dialect)
    n: int = SAMPLE["n"].get(sample, "[sample]", dialect)
    seed: int = SAMPLE["seed"].get(sample, "[sample]", dialect)
    ranges = _flatten(SAMPLE["ranges"].get(sample, "[sample]", dialect), stop=_distribution)
    if not ranges:
        raise grid_error(source, "[sample.ranges]", "has no keys")
    columns = {k: _draw(source, k, v, n, seed) for k, v in ranges.items()}
    rows = tuple(zip(*columns.values(), strict=True))
    for key, values in columns.items():
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        # a range's smallest and largest draws bound the others; a choice's values each
        checked = (
            (min(values), max(values))
            if numeric
            else list({json.dumps(v): v for v in values}.values())
        )
        for value in checked:
            _check_key(source, "[sample.ranges]", base, key, value)
    return Factor(tuple(columns), rows, "sample")


def _estimate_options(source: str, dialect: Dialect, table: Mapping[str, Any]) -> EstimateConfig:
    """The ``[estimate]`` options as an EstimateConfig without intervals (its own checks'
    messages under ``[estimate]``)."""
    options: dict[str, Any] = ESTIMATE.read(table, "[estimate]", dialect)
    if "methods" in options:
        methods = options["methods"]
        options["methods"] = tuple([methods] if isinstance(methods, str) else methods)
    try:
        return EstimateConfig(ci_level=None, **options)
    except (ConfigError, TypeError) as exc:
        raise grid_error(source, "[estimate]", str(exc)) from None


def _dialect(source: str) -> Dialect:
    """The grid file ``source``'s wording: ``grid: SOURCE: [table] key: problem``."""
    return Dialect(
        lambda where, problem: grid_error(source, where, problem), separator=" ", words=_WORDS
    )


def load_grid(path: str | Path) -> SweepSpec:
    """Read and check a grid file (TOML; docs/sweeps.md). ConfigError (key ``grid``)."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"no such file {str(path)!r}", key="grid") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {str(path)!r}: {exc}", key="grid") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{str(path)!r} is not valid TOML: {exc}", key="grid") from None
    return parse_grid(data, str(path))


__all__ = ["DISTRIBUTIONS", "ESTIMATE_KEYS", "GRID_TABLES", "RESERVED", "load_grid", "parse_grid"]
