"""The simulator's configuration (docs/simulator.md): dataclasses, TOML, overrides, validation.

Every key is optional; a missing key keeps the built-in H-MAN preset's value
(:func:`dsest.ingest.synth.preset.hman`). Invalid values raise
:class:`~dsest.errors.ConfigError` naming the key (exit code 2), e.g.
``axis.y.m1: must be > 0 kg, got -1.0``. :meth:`SynthConfig.to_dict` gives the
full resolved configuration for provenance; :func:`from_dict` reads it back.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dsest.errors import ConfigError
from dsest.ingest.guards import delay_problem
from dsest.ingest.schema import AXES

if TYPE_CHECKING:
    from dsest.ingest.synth.schedule import K0Schedule


@dataclass(frozen=True)
class ProtocolConfig:
    """The full-factorial design: one trial per axis × k0 × delay × repeat."""

    axes: tuple[str, ...] = ("x", "y")
    #: N/m, commanded novice stiffness: a number, or a schedule's canonical text
    #: (``"60>120@30"``, :mod:`dsest.ingest.synth.schedule`) for a k0 that changes in a trial
    k0: tuple[float | str, ...] = (60.0, 120.0)
    delays_s: tuple[float, ...] = (0.0, 0.08, 0.16, 0.32)  # s, one-way delay δ
    repeats: int = 10
    #: the named limbs (``[limb.<name>]``) a ``novice.model = "limb"`` protocol runs, a factor
    #: in place of k0 (unused with the robot novice)
    limbs: tuple[str, ...] = ("non-spastic",)


@dataclass(frozen=True)
class CouplingConfig:
    """The virtual spring between the robots."""

    k: float = 200.0  # N/m


@dataclass(frozen=True)
class ExpertConfig:
    """The expert's impedance controller ``f1 = kc (r(t) - x1)`` to a reference ``r(t)``.

    ``profile`` names the reference (:mod:`dsest.ingest.synth.profiles`): ``sine``
    (the paper's ``A sin(ω t)``), ``ramps`` (constant-speed stretches to ±A at each of
    ``ramp_speeds_m_s``, slow to fast, each end held ``ramp_hold_s``) or ``human``
    (minimum-jerk reaches with drawn amplitude, duration and pause). A list of
    profiles is a protocol factor.
    """

    kc: float = 120.0  # N/m
    amplitude_m: float = 0.05  # m, A: the reference's largest excursion
    omega_rad_s: float = 0.518  # rad/s (sine)
    profile: tuple[str, ...] = ("sine",)
    ramp_speeds_m_s: tuple[float, ...] = (0.025, 0.05, 0.1, 0.2, 0.4)  # m/s, ramps, ascending
    ramp_hold_s: float = 0.5  # s, ramps: hold at each end and at rest
    reach_duration_s: tuple[float, ...] = (0.6, 1.4)  # s, human: range of a reach's duration
    reach_pause_s: tuple[float, ...] = (0.1, 0.8)  # s, human: range of the pause after a reach
    reach_min_fraction: float = 0.4  # human: smallest target |r| as a fraction of A


@dataclass(frozen=True)
class AxisConfig:
    """The plant of one operational axis: each robot with its attached mechanism."""

    m1: float  # kg, expert effective mass
    b1: float  # N·s/m, expert viscous damping
    m2: float  # kg, novice effective mass
    b2: float  # N·s/m, novice viscous damping
    coulomb1: float = 0.0  # N, expert dry-friction level
    coulomb2: float = 0.0  # N, novice dry-friction level


@dataclass(frozen=True)
class NoviceConfig:
    """What holds the novice robot's handle: ``robot`` (the paper's HEBI mechanism
    rendering the spring k0) or ``limb`` (a human limb, ``[limb.<name>]``)."""

    model: str = "robot"


@dataclass(frozen=True)
class LimbConfig:
    """A human limb holding the novice handle (docs/simulator.md, "Human novices").

    Its force on the handle, with x = x2 the handle (endpoint) position and v = x'::

        f2 = -(m x'' + b v + tone(t) k x (1 + stiffening x²) + reflex) + tremor
        reflex = reflex_gain · sign(v_d) max(|v_d| - reflex_threshold_m_s, 0)
        v_d = v(t - reflex_delay_s)
        tremor = tremor_amplitude_n sin(2π tremor_frequency_hz t)

    ``tone`` is a schedule of a dimensionless factor on the stiffness (text like a k0
    schedule: ``"1"``, ``"1>1.5@30"``). The defaults are the built-in ``non-spastic`` limb
    (:data:`dsest.ingest.synth.preset.NON_SPASTIC`; values and sources in docs/simulator.md).
    """

    k: float = 200.0  # N/m, endpoint stiffness at rest position (tone 1)
    b: float = 10.0  # N·s/m, endpoint viscosity
    m: float = 1.5  # kg, endpoint mass of the limb
    stiffening: float = 0.0  # 1/m², cubic stiffening: secant stiffness k (1 + stiffening x²)
    reflex_gain: float = 0.0  # N·s/m, stretch-reflex force per m/s above the threshold
    reflex_threshold_m_s: float = 0.05  # m/s, stretch velocity below which no reflex
    reflex_delay_s: float = 0.05  # s, from stretch velocity to reflex force
    tone: float | str = 1.0  # factor on k: a number or a schedule's canonical text
    tremor_amplitude_n: float = 0.05  # N, physiological tremor at the hand
    tremor_frequency_hz: float = 8.0  # Hz


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise and trial-to-trial spread (all off with ``ideal = true``)."""

    force_sd: float = 0.0  # N, white noise on f1 and f2
    position_sd: float = 0.0  # m, white noise on x1 and x2 (before quantisation)
    encoder_resolution_m: float = 0.0  # m, position quantum (0: none)
    k0_spread: float = 0.0  # relative (log-normal σ) spread of the realised k0 (a limb's k)
    friction_spread: float = 0.0  # relative (log-normal σ) spread of each friction level
    b_spread: float = 0.0  # relative (log-normal σ) spread of a limb's realised damping b


@dataclass(frozen=True)
class NetworkConfig:
    """The packet network between the robots (issue 6; :mod:`dsest.ingest.synth.channel`).

    Off by default: the channel is then the paper's constant delay of
    ``protocol.delays_s`` (a continuous, interpolated shift). The packet model
    is on when ``enabled`` is true or any of its settings departs from the
    constant channel (a non-zero jitter or loss, a packet period, per-direction
    delays). ``jitter_sd_s`` and ``loss_rate`` are protocol factors: every
    value is crossed with the axes, k0 and delays.
    """

    enabled: bool = False
    jitter_sd_s: tuple[float, ...] = (0.0,)  # s, sd of the one-way delay around its base
    loss_rate: tuple[float, ...] = (0.0,)  # fraction of packets lost, [0, 1)
    jitter: str = "gaussian"  # "gaussian" (truncated at 0) or "gamma" (shifted gamma)
    jitter_shape: float = 2.0  # shape κ of the shifted gamma
    loss_model: str = "independent"  # "independent" or "gilbert-elliott" (bursty)
    burst_length: float = 4.0  # packets, mean length of a loss burst (gilbert-elliott)
    packet_period_s: float = 0.0  # s, time between position packets; 0: every output sample
    out_of_order: str = "newest"  # "newest": keep the newest sample; "arrival": the last arrived
    delay_12_s: tuple[float, ...] = ()  # s, base delay expert -> novice (pairs with delay_21_s)
    delay_21_s: tuple[float, ...] = ()  # s, base delay novice -> expert
    observers: tuple[str, ...] = ("echo",)  # x1_tilde variants written: "echo", "shift"

    @property
    def active(self) -> bool:
        """Whether trials go through the packet model (else the constant-delay channel)."""
        return (
            self.enabled
            or any(v != 0 for v in self.jitter_sd_s)
            or any(v != 0 for v in self.loss_rate)
            or self.packet_period_s != 0
            or bool(self.delay_12_s)
            or bool(self.delay_21_s)
        )


@dataclass(frozen=True)
class SolverConfig:
    """Numerical settings of the DDE stepper."""

    max_step_s: float = 1e-3  # s, largest internal step (it divides the output period)


@dataclass(frozen=True)
class SynthConfig:
    """A complete simulator configuration. Use :func:`load` or :func:`from_dict` to build one."""

    seed: int = 0
    duration_s: float = 60.0
    sample_rate_hz: float = 1000.0
    ideal: bool = False
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    coupling: CouplingConfig = field(default_factory=CouplingConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    axis: Mapping[str, AxisConfig] = field(default_factory=dict)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    preset: str = "h-man"
    novice: NoviceConfig = field(default_factory=NoviceConfig)
    limb: Mapping[str, LimbConfig] = field(default_factory=dict)

    # -- derived quantities -------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Samples per trial: ``round(duration_s * sample_rate_hz)``."""
        return int(round(self.duration_s * self.sample_rate_hz))

    @property
    def substeps(self) -> int:
        """Internal steps per output sample (the internal step divides the output period)."""
        return max(1, math.ceil(1.0 / (self.sample_rate_hz * self.solver.max_step_s) - 1e-9))

    @property
    def step_s(self) -> float:
        """The internal step h in seconds."""
        return 1.0 / (self.sample_rate_hz * self.substeps)

    def effective(self) -> SynthConfig:
        """The configuration the plant runs: with ``ideal``, no friction, noise or spread."""
        if not self.ideal:
            return self
        axes = {name: replace(a, coulomb1=0.0, coulomb2=0.0) for name, a in self.axis.items()}
        # The network is a design factor of the protocol, not noise: ideal keeps it; a
        # limb's tremor is part of the limb, not noise: ideal keeps it too.
        return replace(self, axis=axes, noise=NoiseConfig())

    @property
    def limb_model(self) -> bool:
        """Whether a human limb holds the novice handle (``novice.model = "limb"``)."""
        return self.novice.model == "limb"

    def to_dict(self) -> dict[str, Any]:
        """The full resolved configuration as plain TOML-compatible data (for provenance)."""
        out: dict[str, Any] = {
            "preset": self.preset,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "sample_rate_hz": self.sample_rate_hz,
            "ideal": self.ideal,
        }
        for name in ("protocol", "coupling", "expert", "noise", "network", "solver", "novice"):
            section = dataclasses.asdict(getattr(self, name))
            out[name] = {k: list(v) if isinstance(v, tuple) else v for k, v in section.items()}
        out["axis"] = {name: dataclasses.asdict(a) for name, a in sorted(self.axis.items())}
        out["limb"] = {name: dataclasses.asdict(a) for name, a in sorted(self.limb.items())}
        out["derived"] = {
            "n_samples": self.n_samples,
            "substeps": self.substeps,
            "step_s": self.step_s,
        }
        return out


_SECTIONS: dict[str, type] = {
    "protocol": ProtocolConfig,
    "coupling": CouplingConfig,
    "expert": ExpertConfig,
    "noise": NoiseConfig,
    "network": NetworkConfig,
    "solver": SolverConfig,
    "novice": NoviceConfig,
}
_TOP = ("seed", "duration_s", "sample_rate_hz", "ideal", "preset")
_TUPLES: dict[str, type | str] = {
    "axes": str,
    "k0": "schedule",
    "delays_s": float,
    "jitter_sd_s": float,
    "loss_rate": float,
    "delay_12_s": float,
    "delay_21_s": float,
    "observers": str,
    "limbs": str,
    "profile": str,
    "ramp_speeds_m_s": float,
    "reach_duration_s": float,
    "reach_pause_s": float,
}


def load(path: str | Path | None = None, base: SynthConfig | None = None) -> SynthConfig:
    """The preset (or ``base``), overridden by the TOML file at ``path`` if given, validated."""
    if base is None:
        from dsest.ingest.synth.preset import hman

        base = hman()
    if path is None:
        return validate(base)
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"no such file {str(path)!r}", key="config") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{str(path)!r} is not valid TOML: {exc}", key="config") from None
    except OSError as exc:
        raise ConfigError(f"cannot read {str(path)!r}: {exc.strerror}", key="config") from None
    return validate(merge(base, data))


def merge(base: SynthConfig, data: Mapping[str, Any], where: str = "") -> SynthConfig:
    """``base`` with the keys of ``data`` (nested like the TOML file) replaced; not validated.

    Unknown keys and values of the wrong type raise :class:`ConfigError`.
    """
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table of keys", key=where or "config")
    top: dict[str, Any] = {}
    for key, value in data.items():
        if key in _TOP:
            top[key] = _scalar(key, value, _field_type(SynthConfig, key))
        elif key in _SECTIONS:
            top[key] = _section(getattr(base, key), key, value)
        elif key == "axis":
            top["axis"] = _axes(base.axis, value)
        elif key == "limb":
            top["limb"] = _limbs(base.limb, value)
        elif key == "derived":
            continue  # written by to_dict(); recomputed, not configurable
        else:
            raise ConfigError(
                f"unknown key (known: {', '.join(_TOP + tuple(_SECTIONS))}, axis, limb)", key=key
            )
    return replace(base, **top)


def set_key(data: dict[str, Any], key: str, value: Any) -> None:
    """Set the dotted configuration key ``key`` (``axis.x.m1``) in the nested table ``data``
    (the shape of a TOML file), making the tables on the way. Raises :class:`ConfigError`
    when a part of the way is already a value, not a table."""
    node = data
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError("is not a table", key=key)
        node = child
    node[parts[-1]] = value


def from_dict(data: Mapping[str, Any]) -> SynthConfig:
    """Rebuild a configuration from :meth:`SynthConfig.to_dict` output (e.g. from provenance)."""
    return validate(merge(SynthConfig(), data))


def _field_type(cls: type, name: str) -> type:
    hints = {f.name: f.type for f in fields(cls)}
    hint = hints[name]
    text: str = hint if isinstance(hint, str) else getattr(hint, "__name__", str(hint))
    if text.startswith("tuple"):
        return tuple
    return {"int": int, "float": float, "bool": bool, "str": str}[text]


def _scalar(key: str, value: Any, kind: type) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"must be true or false, got {value!r}", key=key)
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"must be an integer, got {value!r}", key=key)
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"must be a number, got {value!r}", key=key)
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"must be a string, got {value!r}", key=key)
        return value
    raise AssertionError(kind)


def _k0_item(key: str, value: Any) -> float | str:
    """A k0 entry: a plain number stays a float; a schedule is kept as its canonical text."""
    return _schedule_item(key, value)


def _schedule_item(key: str, value: Any, what: str = "stiffness", unit: str = "N/m") -> float | str:
    """A schedule value (a number stays a float, a schedule is kept as its canonical text)."""
    from dsest.ingest.synth.schedule import parse_schedule

    schedule = parse_schedule(value, key=key, what=what, unit=unit)
    return schedule.initial if schedule.constant else schedule.text


def k0_schedules(protocol: ProtocolConfig) -> list:
    """The protocol's k0 entries as :class:`~dsest.ingest.synth.schedule.K0Schedule` objects."""
    from dsest.ingest.synth.schedule import parse_schedule

    return [parse_schedule(v, key="protocol.k0") for v in protocol.k0]


def _section(current: Any, name: str, data: Any) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table ([section])", key=name)
    known = {f.name for f in fields(current)}
    changes: dict[str, Any] = {}
    for key, value in data.items():
        full = f"{name}.{key}"
        if key not in known:
            raise ConfigError(f"unknown key (known: {', '.join(sorted(known))})", key=full)
        if key == "tone" and isinstance(current, LimbConfig):
            changes[key] = _schedule_item(full, value, what="tone factor", unit="")
        elif key in _TUPLES:
            if isinstance(value, str | int | float) and not isinstance(value, bool):
                value = [value]
            if not isinstance(value, list | tuple):
                raise ConfigError(f"must be a list, got {value!r}", key=full)
            item = _TUPLES[key]
            if isinstance(item, str):  # "schedule"
                changes[key] = tuple(_k0_item(full, v) for v in value)
            else:
                changes[key] = tuple(_scalar(full, v, item) for v in value)
        else:
            changes[key] = _scalar(full, value, _field_type(type(current), key))
    return replace(current, **changes)


def _axes(current: Mapping[str, AxisConfig], data: Any) -> dict[str, AxisConfig]:
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table of axes ([axis.x], [axis.y])", key="axis")
    out = dict(current)
    for name, section in data.items():
        if name not in AXES:
            raise ConfigError(f"unknown axis (known: {', '.join(AXES)})", key=f"axis.{name}")
        if name in out:
            out[name] = _section(out[name], f"axis.{name}", section)
        else:
            if not isinstance(section, Mapping):
                raise ConfigError("must be a table", key=f"axis.{name}")
            required = [
                f.name
                for f in fields(AxisConfig)
                if f.default is dataclasses.MISSING and f.name not in section
            ]
            if required:
                raise ConfigError(f"missing key(s) {', '.join(required)}", key=f"axis.{name}")
            proto = AxisConfig(**{f.name: 0.0 for f in fields(AxisConfig)})
            out[name] = _section(proto, f"axis.{name}", section)
    return out


def _limbs(current: Mapping[str, LimbConfig], data: Any) -> dict[str, LimbConfig]:
    """``[limb.<name>]`` tables: a known limb gets its keys replaced, a new one starts from
    :class:`LimbConfig`'s defaults (the built-in ``non-spastic`` limb)."""
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table of named limbs ([limb.<name>])", key="limb")
    out = dict(current)
    limb_keys = {f.name for f in fields(LimbConfig)}
    for name, section in data.items():
        if name in limb_keys and not isinstance(section, Mapping):
            raise ConfigError(
                f"a limb's keys go in a named table [limb.<name>] (known limbs: "
                f"{', '.join(sorted(current)) or 'none'})",
                key=f"limb.{name}",
            )
        if not isinstance(section, Mapping):
            raise ConfigError("must be a table", key=f"limb.{name}")
        out[name] = _section(out.get(name, LimbConfig()), f"limb.{name}", section)
    return out


# -- validation ------------------------------------------------------------------------------


def _positive(value: float, key: str, unit: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"must be > 0{unit}, got {value!r}", key=key)


def _non_negative(value: float, key: str, unit: str) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"must be >= 0{unit}, got {value!r}", key=key)


#: Most internal steps one trial may take (its position history: 16 bytes per step).
MAX_STEPS = 50_000_000

#: Largest reference amplitude and position noise (m). No planar rehabilitation robot's
#: workspace and no human arm's reach (about 0.7 m at the hand) spans ±1 m, and the stepper
#: treats a position beyond ±1 m as having left the physical range (its divergence guard,
#: docs/simulator.md, "Stability and failure").
MAX_AMPLITUDE_M = 1.0


def validate(c: SynthConfig) -> SynthConfig:
    """Check every value; returns ``c`` or raises :class:`ConfigError` naming the key."""
    if c.preset != "h-man":
        raise ConfigError(
            f"unknown preset {c.preset!r} (the built-in one is 'h-man')", key="preset"
        )
    if c.seed < 0 or c.seed >= 2**63:
        raise ConfigError(f"must be an integer in [0, 2^63), got {c.seed}", key="seed")
    _positive(c.duration_s, "duration_s", " s")
    _positive(c.sample_rate_hz, "sample_rate_hz", " Hz")
    if c.n_samples < 2:
        raise ConfigError(
            f"gives {c.n_samples} sample(s) per trial at {c.sample_rate_hz} Hz; "
            "at least 2 are needed",
            key="duration_s",
        )
    p = c.protocol
    if not p.axes:
        raise ConfigError("needs at least one axis", key="protocol.axes")
    for name in p.axes:
        if name not in AXES:
            raise ConfigError(
                f"unknown axis {name!r} (known: {', '.join(AXES)})", key="protocol.axes"
            )
        if name not in c.axis:
            raise ConfigError(f"axis {name!r} has no [axis.{name}] plant", key="protocol.axes")
    for key, values in (
        ("protocol.axes", p.axes),
        ("protocol.k0", p.k0),
        ("protocol.delays_s", p.delays_s),
    ):
        if len(set(values)) != len(values):
            raise ConfigError(f"has repeated values {list(values)}", key=key)
    if not p.k0:
        raise ConfigError("needs at least one stiffness", key="protocol.k0")
    levels: list[float] = []
    for v in p.k0:
        if isinstance(v, str):
            schedule = k0_schedules(replace(p, k0=(v,)))[0]
            _schedule_in_trial(c, schedule, "protocol.k0", "stiffness")
            levels.extend(schedule.values)
        else:
            _positive(v, "protocol.k0", " N/m")
            levels.append(float(v))
    if not p.delays_s:
        raise ConfigError("needs at least one delay", key="protocol.delays_s")
    for v in p.delays_s:
        _non_negative(v, "protocol.delays_s", " s")
    for d12, d21 in base_delays(c):
        problem = delay_problem((d12 + d21) / 2, c.duration_s)
        if problem is not None:
            raise ConfigError(
                problem,
                key="protocol.delays_s" if not c.network.delay_12_s else "network.delay_12_s",
            )
    if p.repeats < 1:
        raise ConfigError(f"must be >= 1, got {p.repeats}", key="protocol.repeats")
    _positive(c.coupling.k, "coupling.k", " N/m")
    _positive(c.expert.kc, "expert.kc", " N/m")
    _positive(c.expert.amplitude_m, "expert.amplitude_m", " m")
    if c.expert.amplitude_m > MAX_AMPLITUDE_M:
        raise ConfigError(
            f"must be <= {MAX_AMPLITUDE_M:g} m (a reference of ±"
            f"{c.expert.amplitude_m:g} m is beyond any robot's workspace or arm's "
            f"reach), got {c.expert.amplitude_m!r}",
            key="expert.amplitude_m",
        )
    _positive(c.expert.omega_rad_s, "expert.omega_rad_s", " rad/s")
    _validate_profiles(c.expert)
    for name, a in c.axis.items():
        _positive(a.m1, f"axis.{name}.m1", " kg")
        _positive(a.m2, f"axis.{name}.m2", " kg")
        _non_negative(a.b1, f"axis.{name}.b1", " N·s/m")
        _non_negative(a.b2, f"axis.{name}.b2", " N·s/m")
        _non_negative(a.coulomb1, f"axis.{name}.coulomb1", " N")
        _non_negative(a.coulomb2, f"axis.{name}.coulomb2", " N")
    n = c.noise
    for key in (
        "force_sd",
        "position_sd",
        "encoder_resolution_m",
        "k0_spread",
        "friction_spread",
        "b_spread",
    ):
        _non_negative(getattr(n, key), f"noise.{key}", "")
    if n.k0_spread > 1 or n.friction_spread > 2 or n.b_spread > 1:
        raise ConfigError(
            "spreads are relative (log-normal σ): k0_spread <= 1, "
            "friction_spread <= 2, b_spread <= 1",
            key="noise",
        )
    if n.position_sd >= MAX_AMPLITUDE_M:
        raise ConfigError(
            f"must be < {MAX_AMPLITUDE_M:g} m (noise of that size is beyond any "
            f"robot's workspace), got {n.position_sd!r}",
            key="noise.position_sd",
        )
    if n.encoder_resolution_m >= c.expert.amplitude_m:
        raise ConfigError(
            f"must be < expert.amplitude_m = {c.expert.amplitude_m:g} m (a "
            "quantum as coarse as the whole motion reads it as a few levels or "
            f"all zeros), got {n.encoder_resolution_m!r}",
            key="noise.encoder_resolution_m",
        )
    _validate_network(c)
    _positive(c.solver.max_step_s, "solver.max_step_s", " s")
    _validate_novice(c)  # after the solver: a reflex delay is checked against the step
    _validate_reference(c)  # after the solver: the reference is checked against the step
    # A plant too stiff for the step is an impossible plant, not a bad key: the simulator
    # refuses it with the unstable ones (dsest.ingest.synth.simulator.check_stability).
    if c.n_samples * c.substeps > MAX_STEPS:
        # Name the factor that is further above the paper's (60 s at 1 kHz).
        key = "sample_rate_hz" if c.sample_rate_hz / 1000.0 > c.duration_s / 60.0 else "duration_s"
        raise ConfigError(
            f"{c.duration_s:g} s at {c.sample_rate_hz:g} Hz gives "
            f"{c.n_samples * c.substeps:.3g} internal steps per trial; at most "
            f"{MAX_STEPS:.3g} are simulated",
            key=key,
        )
    return c


def _schedule_in_trial(c: SynthConfig, schedule: K0Schedule, key: str, what: str) -> None:
    """Refuse a change of ``schedule`` that the trial never renders (docs/simulator.md,
    "Physics the simulator cannot render"): a step must come after 0 s and by the last
    sample; a ramp must start before the last sample and end by the end of the trial.
    ``what`` names the scheduled quantity in the message."""
    last = (c.n_samples - 1) / c.sample_rate_hz
    for change in schedule.changes:
        if change.start_s == change.end_s:
            if not 0 < change.start_s <= last:
                raise ConfigError(
                    f"the {what} step at {change.start_s:g} s in {schedule.text!r} is outside "
                    f"the {c.duration_s:g} s trial (duration_s): a step must come after 0 s (a "
                    f"step at 0 s is a constant {what}) and by the last sample at {last:g} s",
                    key=key,
                )
        elif change.start_s >= last or change.end_s > c.duration_s:
            raise ConfigError(
                f"the {what} ramp over {change.start_s:g}-{change.end_s:g} s in "
                f"{schedule.text!r} does not fit the {c.duration_s:g} s trial (duration_s): a "
                f"ramp must start before the last sample at {last:g} s and end by "
                f"{c.duration_s:g} s",
                key=key,
            )


def _renderable(c: SynthConfig, omega: float, key: str, what: str) -> None:
    """Refuse an angular frequency ``omega`` (rad/s) that the samples cannot carry (at or
    above the Nyquist frequency π × sample_rate_hz) or that the internal step cannot
    resolve (step × ω above the scheme's limit,
    :data:`dsest.ingest.synth.simulator.MAX_STEP_FREQUENCY`). ``what`` opens the message."""
    from dsest.ingest.synth.simulator import MAX_STEP_FREQUENCY

    nyquist = math.pi * c.sample_rate_hz
    if omega >= nyquist:
        raise ConfigError(
            f"{what} is not below the Nyquist frequency of {c.sample_rate_hz:g} Hz "
            f"sampling (π × sample_rate_hz = {nyquist:.4g} rad/s): the samples "
            "alias it (at Nyquist itself they all read 0); lower it or raise "
            "sample_rate_hz",
            key=key,
        )
    fastest = MAX_STEP_FREQUENCY / c.step_s
    if omega > fastest:
        raise ConfigError(
            f"{what} is too fast for the internal step of {c.step_s:g} s: the "
            f"scheme resolves step × ω <= {MAX_STEP_FREQUENCY:g}, i.e. up to "
            f"{fastest:.4g} rad/s; lower it or set solver.max_step_s smaller",
            key=key,
        )


def _validate_reference(c: SynthConfig) -> None:
    """The expert reference of each profile the protocol runs must move within the trial,
    at frequencies the samples and the internal step render (docs/simulator.md, "Physics the
    simulator cannot render"). A ramp or a reach lasting T seconds counts as half a cycle of
    ω = π / T."""
    e = c.expert
    if "sine" in e.profile:
        _renderable(c, e.omega_rad_s, "expert.omega_rad_s", f"ω = {e.omega_rad_s:g} rad/s")
    if "ramps" in e.profile:
        if e.ramp_hold_s >= c.duration_s:
            raise ConfigError(
                f"must be shorter than the {c.duration_s:g} s trial (the ramps "
                "start after a hold at rest: the reference would never move), "
                f"got {e.ramp_hold_s!r}",
                key="expert.ramp_hold_s",
            )
        speed = max(e.ramp_speeds_m_s)
        ramp = e.amplitude_m / speed
        _renderable(
            c,
            math.pi / ramp,
            "expert.ramp_speeds_m_s",
            f"a ramp at {speed:g} m/s (A / v = {ramp:.3g} s, half a cycle of "
            f"{math.pi / ramp:.4g} rad/s)",
        )
    if "human" in e.profile:
        if e.reach_pause_s[0] >= c.duration_s:
            raise ConfigError(
                f"the shortest pause, {e.reach_pause_s[0]:g} s, must be shorter "
                f"than the {c.duration_s:g} s trial (no reach would start), got "
                f"{list(e.reach_pause_s)}",
                key="expert.reach_pause_s",
            )
        reach = e.reach_duration_s[0]
        _renderable(
            c,
            math.pi / reach,
            "expert.reach_duration_s",
            f"a reach of {reach:g} s (half a cycle of {math.pi / reach:.4g} rad/s)",
        )


def _validate_profiles(e: ExpertConfig) -> None:
    from dsest.ingest.synth.profiles import PROFILES

    if (
        not e.profile
        or len(set(e.profile)) != len(e.profile)
        or any(p not in PROFILES for p in e.profile)
    ):
        raise ConfigError(
            f"must be distinct values of {', '.join(map(repr, PROFILES))}, got {list(e.profile)}",
            key="expert.profile",
        )
    if not e.ramp_speeds_m_s:
        raise ConfigError("needs at least one speed", key="expert.ramp_speeds_m_s")
    for v in e.ramp_speeds_m_s:
        _positive(v, "expert.ramp_speeds_m_s", " m/s")
    _non_negative(e.ramp_hold_s, "expert.ramp_hold_s", " s")
    for key, low in (("reach_duration_s", _positive), ("reach_pause_s", _non_negative)):
        pair = getattr(e, key)
        if len(pair) != 2:
            raise ConfigError(
                f"must be a range [shortest, longest], got {list(pair)}", key=f"expert.{key}"
            )
        for v in pair:
            low(v, f"expert.{key}", " s")
        if pair[0] > pair[1]:
            raise ConfigError(f"the shortest comes first, got {list(pair)}", key=f"expert.{key}")
    f = e.reach_min_fraction
    if not (math.isfinite(f) and 0 < f <= 1):
        raise ConfigError(
            f"must be in (0, 1] (a fraction of expert.amplitude_m), got {f!r}",
            key="expert.reach_min_fraction",
        )


def _validate_novice(c: SynthConfig) -> None:
    if c.novice.model not in ("robot", "limb"):
        raise ConfigError(f"must be 'robot' or 'limb', got {c.novice.model!r}", key="novice.model")
    for name, limb in c.limb.items():
        _validate_limb(c, name, limb)
    if not c.limb_model:
        return
    p = c.protocol
    if p.k0 != ProtocolConfig().k0:
        raise ConfigError(
            "is not used with novice.model = 'limb': the limb's stiffness is "
            "limb.<name>.k (and its tone schedule)",
            key="protocol.k0",
        )
    if not p.limbs or len(set(p.limbs)) != len(p.limbs):
        raise ConfigError(f"needs distinct limb names, got {list(p.limbs)}", key="protocol.limbs")
    for name in p.limbs:
        if name not in c.limb:
            raise ConfigError(
                f"limb {name!r} has no [limb.{name}] table (known: "
                f"{', '.join(sorted(c.limb)) or 'none'})",
                key="protocol.limbs",
            )
    for name in p.limbs:
        _limb_in_trial(c, name, c.limb[name])


def _limb_in_trial(c: SynthConfig, name: str, limb: LimbConfig) -> None:
    """The limits of a limb the protocol runs that depend on the trial: its reflex acts and
    its tone changes within the trial, its tremor is resolved by the internal step."""
    from dsest.ingest.synth.schedule import parse_schedule

    key = f"limb.{name}"
    if limb.reflex_delay_s >= c.duration_s:
        raise ConfigError(
            f"must be shorter than the {c.duration_s:g} s trial (a reflex that "
            f"late never acts), got {limb.reflex_delay_s!r}",
            key=f"{key}.reflex_delay_s",
        )
    if isinstance(limb.tone, str):
        tone = parse_schedule(limb.tone, key=f"{key}.tone", what="tone factor", unit="")
        _schedule_in_trial(c, tone, f"{key}.tone", "tone")
    if limb.tremor_amplitude_n > 0:
        omega = 2.0 * math.pi * limb.tremor_frequency_hz
        _renderable(
            c,
            omega,
            f"{key}.tremor_frequency_hz",
            f"a tremor at {limb.tremor_frequency_hz:g} Hz (ω = {omega:.4g} rad/s)",
        )


def _validate_limb(c: SynthConfig, name: str, limb: LimbConfig) -> None:
    key = f"limb.{name}"
    _positive(limb.k, f"{key}.k", " N/m")
    _non_negative(limb.b, f"{key}.b", " N·s/m")
    _non_negative(limb.m, f"{key}.m", " kg")
    _non_negative(limb.stiffening, f"{key}.stiffening", " 1/m²")
    _non_negative(limb.reflex_gain, f"{key}.reflex_gain", " N·s/m")
    _non_negative(limb.reflex_threshold_m_s, f"{key}.reflex_threshold_m_s", " m/s")
    _positive(limb.reflex_delay_s, f"{key}.reflex_delay_s", " s")
    if limb.reflex_delay_s < c.step_s * (1 - 1e-9):
        raise ConfigError(
            f"must be at least the internal step ({c.step_s:g} s; "
            f"solver.max_step_s), got {limb.reflex_delay_s!r}",
            key=f"{key}.reflex_delay_s",
        )
    if not isinstance(limb.tone, str):
        _positive(limb.tone, f"{key}.tone", "")
    _non_negative(limb.tremor_amplitude_n, f"{key}.tremor_amplitude_n", " N")
    _positive(limb.tremor_frequency_hz, f"{key}.tremor_frequency_hz", " Hz")
    if limb.tremor_frequency_hz >= c.sample_rate_hz / 2:
        raise ConfigError(
            f"must be below the Nyquist frequency ({c.sample_rate_hz / 2:g} Hz), "
            f"got {limb.tremor_frequency_hz!r}",
            key=f"{key}.tremor_frequency_hz",
        )


def base_delays(c: SynthConfig) -> list[tuple[float, float]]:
    """The protocol's delay levels as (expert -> novice, novice -> expert) pairs, s.

    ``network.delay_12_s``/``delay_21_s`` when given (paired element by element),
    else ``protocol.delays_s`` in both directions (the symmetric shorthand).
    """
    n = c.network
    if n.delay_12_s or n.delay_21_s:
        return list(zip(n.delay_12_s, n.delay_21_s, strict=False))
    return [(float(d), float(d)) for d in c.protocol.delays_s]


def _validate_network(c: SynthConfig) -> None:
    n = c.network
    for key in ("jitter_sd_s", "loss_rate"):
        values = getattr(n, key)
        if not values:
            raise ConfigError("needs at least one value", key=f"network.{key}")
        if len(set(values)) != len(values):
            raise ConfigError(f"has repeated values {list(values)}", key=f"network.{key}")
        for v in values:
            _non_negative(v, f"network.{key}", " s" if key == "jitter_sd_s" else "")
    for v in n.loss_rate:
        if v >= 1:
            raise ConfigError(
                f"must be < 1 (a fraction of packets), got {v!r}", key="network.loss_rate"
            )
    if n.jitter not in ("gaussian", "gamma"):
        raise ConfigError(f"must be 'gaussian' or 'gamma', got {n.jitter!r}", key="network.jitter")
    _positive(n.jitter_shape, "network.jitter_shape", "")
    if n.loss_model not in ("independent", "gilbert-elliott"):
        raise ConfigError(
            f"must be 'independent' or 'gilbert-elliott', got {n.loss_model!r}",
            key="network.loss_model",
        )
    if not (math.isfinite(n.burst_length) and n.burst_length >= 1):
        raise ConfigError(
            f"must be >= 1 packet, got {n.burst_length!r}", key="network.burst_length"
        )
    if n.loss_model == "gilbert-elliott":
        for v in n.loss_rate:
            # The good state must last at least one packet: p = rate / (L (1 - rate)) <= 1.
            if v > 0 and v / (n.burst_length * (1 - v)) > 1:
                raise ConfigError(
                    f"loss rate {v} cannot be reached with bursts of "
                    f"{n.burst_length} packets (raise burst_length)",
                    key="network.loss_rate",
                )
    if n.out_of_order not in ("newest", "arrival"):
        raise ConfigError(
            f"must be 'newest' or 'arrival', got {n.out_of_order!r}", key="network.out_of_order"
        )
    _non_negative(n.packet_period_s, "network.packet_period_s", " s")
    if n.packet_period_s > 0:
        ratio = n.packet_period_s * c.sample_rate_hz
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(
                f"must be a whole number of output periods (1/{c.sample_rate_hz:g}"
                f" s), got {n.packet_period_s!r}",
                key="network.packet_period_s",
            )
    if n.packet_period_s >= c.duration_s:
        raise ConfigError(
            f"must be shorter than the {c.duration_s:g} s trial (only the packet "
            f"at 0 s would be sent), got {n.packet_period_s!r}",
            key="network.packet_period_s",
        )
    if n.loss_model == "gilbert-elliott" and any(v > 0 for v in n.loss_rate):
        period = n.packet_period_s or 1.0 / c.sample_rate_hz
        packets = c.duration_s / period
        if n.burst_length >= packets:
            raise ConfigError(
                f"must be shorter than the trial: {packets:.6g} packets of "
                f"{period:g} s make the {c.duration_s:g} s trial, a mean burst of "
                f"{n.burst_length:g} would last {n.burst_length * period:g} s, got "
                f"{n.burst_length!r}",
                key="network.burst_length",
            )
    if len(n.delay_12_s) != len(n.delay_21_s):
        raise ConfigError(
            f"delay_12_s has {len(n.delay_12_s)} values, delay_21_s "
            f"{len(n.delay_21_s)}: they pair up element by element",
            key="network.delay_12_s",
        )
    for key in ("delay_12_s", "delay_21_s"):
        for v in getattr(n, key):
            _non_negative(v, f"network.{key}", " s")
    pairs = list(zip(n.delay_12_s, n.delay_21_s, strict=True))
    if len(set(pairs)) != len(pairs):
        raise ConfigError(f"repeated delay pairs {pairs}", key="network.delay_12_s")
    if (
        not n.observers
        or len(set(n.observers)) != len(n.observers)
        or any(o not in ("echo", "shift") for o in n.observers)
    ):
        raise ConfigError(
            f"must be distinct values of 'echo', 'shift', got {list(n.observers)}",
            key="network.observers",
        )
    for d12, d21 in base_delays(c):
        for sd in n.jitter_sd_s:
            trip = d12 + d21 + 2.0 * sd
            if sd > 0 and trip >= c.duration_s:
                raise ConfigError(
                    f"jitter sd {sd:g} s on a {(d12 + d21) / 2:g} s delay is too large for a "
                    f"{c.duration_s:g} s trial: the round trip at one sd, d12 + d21 + 2 sd = "
                    f"{trip:g} s, must be shorter than the trial (jitter is in seconds)",
                    key="network.jitter_sd_s",
                )
