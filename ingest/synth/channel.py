"""The simulated network channel: what the expert side receives, and when.

A channel turns a sampled signal into what arrives after the one-way delay
``δ``: ``y(t) = s(t - δ)``, linearly interpolated between samples when ``δ`` is
not a whole number of sample periods, with the zero-history rule (``s = 0`` for
t <= 0: the system rests at 0 before the trial). :class:`ConstantDelay` is the
paper's channel. The packet network (jitter, loss, packet period, out-of-order
policy, hold-last-value; issue 6) is the second half of this module: pure
functions from random streams to per-packet delays and losses and to the
source step each receiver holds (:func:`packet_link`), which the plant reads
through a :class:`~dsest.ingest.synth.plant.SourcePlan`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsest.ingest.synth.plant import DelayPlan

__all__ = [
    "ConstantDelay",
    "PacketLink",
    "delayed",
    "held",
    "packet_delays",
    "packet_link",
    "packet_losses",
    "received_source",
]


def delayed(
    samples: np.ndarray, period_s: float, delay_s: float, out: np.ndarray | None = None
) -> np.ndarray:
    """``samples`` (shape (n,), at ``t_i = i period``) delayed by ``delay_s``: shape (n,).

    ``out[i] = s(t_i - delay)`` with linear interpolation and ``s = 0`` before
    ``t = 0``; exact (a shifted copy) when the delay is a whole number of periods.
    Written into ``out`` if given (not ``samples`` itself).
    """
    samples = np.asarray(samples, dtype=np.float64)
    n = samples.shape[0]
    lag = float(delay_s) / float(period_s)
    whole = int(np.floor(lag + 1e-9))
    frac = lag - whole
    if abs(frac) < 1e-9:
        frac = 0.0
    out = np.empty(n) if out is None else out
    head = min(whole, n)
    out[:head] = 0.0
    out[head:] = samples[: n - head]
    if frac > 0.0:
        # s(t_i - (J + θ) T) = (1 - θ) s_{i-J} + θ s_{i-J-1}
        out *= 1.0 - frac
        if whole + 1 < n:
            out[whole + 1 :] += frac * samples[: n - whole - 1]
    return out


@dataclass(frozen=True)
class ConstantDelay:
    """A symmetric channel with a constant one-way delay ``delay_s`` per trial (shape (n,))."""

    delay_s: np.ndarray

    def plan(self) -> DelayPlan:
        """The plant's coupling delays (the same δ in both directions)."""
        return DelayPlan.symmetric(np.asarray(self.delay_s, dtype=np.float64))

    def transmit(
        self, trial: int, samples: np.ndarray, period_s: float, out: np.ndarray | None = None
    ) -> np.ndarray:
        """What the far side receives of trial ``trial``'s signal ``samples``: ``s(t - δ)``."""
        return delayed(samples, period_s, float(self.delay_s[trial]), out)

    def round_trip(
        self, trial: int, samples: np.ndarray, period_s: float, out: np.ndarray | None = None
    ) -> np.ndarray:
        """A signal sent out and echoed back (the observer's ``x1(t - 2δ)``)."""
        return delayed(samples, period_s, 2.0 * float(self.delay_s[trial]), out)


# -- the packet network (issue 6) ---------------------------------------------------------------
#
# Positions travel as packets, one every ``P`` internal steps (the packet period),
# each stamped with its send step. Packet k of a direction is sent at step
# s_k = k P, takes a one-way delay d_k = base + jitter_k (>= 0) and arrives at
# a_k = s_k h + d_k unless it is lost. The receiving controller holds the value
# of one received packet until a better one arrives: with the "newest" policy
# the received packet with the latest send time (a late, older packet is
# dropped, as a haptic controller does), with "arrival" the last one to arrive.
# Before anything arrived it holds the rest position (zero history).


def packet_delays(
    rng: np.random.Generator,
    n: int,
    base_s: float,
    sd_s: float,
    kind: str = "gaussian",
    shape: float = 2.0,
) -> np.ndarray:
    """One-way delays of ``n`` packets (s, shape (n,)), all >= 0.

    ``gaussian``: ``base + sd z`` with z standard normal, truncated to delays
    >= 0 (redrawn below 0; with base >> sd simply Gaussian). ``gamma``: a
    shifted gamma, ``base + sd (G - κ) / sqrt(κ)`` with G ~ Gamma(κ = shape, 1):
    mean ``base``, standard deviation ``sd``, skewed to long delays like measured
    internet delay, with a floor ``base - sd sqrt(κ)`` (clipped at 0). ``sd = 0``
    gives ``base`` exactly, without drawing.
    """
    if sd_s == 0:
        return np.full(n, float(base_s))
    if kind == "gaussian":
        out = base_s + sd_s * rng.standard_normal(n)
        bad = np.flatnonzero(out < 0)
        while bad.size:
            out[bad] = base_s + sd_s * rng.standard_normal(bad.size)
            bad = bad[out[bad] < 0]
        return out
    if kind == "gamma":
        g = rng.standard_gamma(shape, n)
        out = base_s + sd_s * (g - shape) / np.sqrt(shape)
        clipped: np.ndarray = np.maximum(out, 0.0, out=out)
        return clipped
    raise ValueError(f"unknown jitter distribution {kind!r}")


def packet_losses(
    rng: np.random.Generator,
    n: int,
    rate: float,
    model: str = "independent",
    burst_length: float = 4.0,
) -> np.ndarray:
    """Which of ``n`` packets are lost (bool, shape (n,)), at a long-run ``rate``.

    ``independent``: each packet lost with probability ``rate``.
    ``gilbert-elliott``: a two-state Markov chain (good: delivered, bad: lost,
    the Gilbert special case) with P(bad -> good) = 1 / burst_length and
    P(good -> bad) = rate / (burst_length (1 - rate)), so the loss bursts are
    geometric with mean ``burst_length`` packets and the stationary loss is
    ``rate``; the first packet's state is drawn from the stationary law.
    """
    if rate <= 0 or n == 0:
        return np.zeros(n, dtype=bool)
    if model == "independent":
        return rng.random(n) < rate
    if model != "gilbert-elliott":
        raise ValueError(f"unknown loss model {model!r}")
    r = 1.0 / burst_length
    p = rate * r / (1.0 - rate)
    bad_first = bool(rng.random() < rate)
    lengths: list[np.ndarray] = []
    total = 0
    while total < n:
        m = max(16, int(1.2 * n * p) + 16)  # good/bad sojourn pairs, usually enough at once
        good = rng.geometric(p, m) if p < 1 else np.ones(m, dtype=np.int64)
        bad = rng.geometric(r, m)
        pair = np.empty(2 * m, dtype=np.int64)
        pair[0::2], pair[1::2] = (bad, good) if bad_first else (good, bad)
        lengths.append(pair)
        total += int(pair.sum())
    runs = np.concatenate(lengths)
    states = np.zeros(runs.size, dtype=bool)
    states[0 if bad_first else 1 :: 2] = True
    return np.repeat(states, runs)[:n]


def received_source(
    send_steps: np.ndarray,
    arrival_s: np.ndarray,
    step_s: float,
    n_steps: int,
    policy: str = "newest",
) -> np.ndarray:
    """The send step of the packet the receiver holds at each step: shape (n_steps,), int64.

    ``send_steps`` (shape (k,), increasing) and ``arrival_s`` (s; ``inf`` for a
    lost packet) describe the packets; a packet is usable from the first step
    ``j`` with ``j h >= arrival`` (to 1e-6 of a step, so a delay of a whole
    number of steps arrives on that step). -1 where nothing has arrived yet.
    """
    send_steps = np.asarray(send_steps, dtype=np.int64)
    arrive = np.ceil(np.asarray(arrival_s, dtype=np.float64) / step_s - 1e-6)
    ok = np.isfinite(arrive) & (arrive < n_steps)
    k = np.flatnonzero(ok)
    step = arrive[ok].astype(np.int64)
    best = np.full(n_steps, -1, dtype=np.int64)
    if policy == "newest":
        np.maximum.at(best, step, k)
        np.maximum.accumulate(best, out=best)
    elif policy == "arrival":
        order = np.lexsort((k, arrival_s[ok]))  # by arrival time; ties: newer last
        at = np.searchsorted(step[order], np.arange(n_steps), side="right") - 1
        # step[order] is sorted because the arrival times are.
        held = np.where(at >= 0, k[order][np.maximum(at, 0)], -1)
        best = held
    else:
        raise ValueError(f"unknown out-of-order policy {policy!r}")
    return np.where(best >= 0, send_steps[np.maximum(best, 0)], -1)


@dataclass(frozen=True)
class PacketLink:
    """What one direction of one trial delivered: the source step held at each internal step.

    ``source[j]`` is the send step of the held sample at internal step j (-1:
    nothing yet), ``delays_s`` the one-way delay of every packet and ``lost``
    its fate (both shape (n_packets,)), ``send_steps`` its send step.
    """

    source: np.ndarray
    send_steps: np.ndarray
    delays_s: np.ndarray
    lost: np.ndarray


def packet_link(
    rng: np.random.Generator,
    n_steps: int,
    step_s: float,
    period_steps: int,
    base_s: float,
    jitter_sd_s: float,
    loss_rate: float,
    *,
    jitter: str = "gaussian",
    jitter_shape: float = 2.0,
    loss_model: str = "independent",
    burst_length: float = 4.0,
    policy: str = "newest",
) -> PacketLink:
    """Simulate one direction: packets every ``period_steps`` steps, delayed, lost, received."""
    send = np.arange(0, n_steps, period_steps, dtype=np.int64)
    delays = packet_delays(rng, send.size, base_s, jitter_sd_s, jitter, jitter_shape)
    lost = packet_losses(rng, send.size, loss_rate, loss_model, burst_length)
    arrival = send * step_s + delays
    arrival[lost] = np.inf
    return PacketLink(received_source(send, arrival, step_s, n_steps, policy), send, delays, lost)


def held(
    samples: np.ndarray, source_samples: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """``samples`` (shape (n,)) read at the sample indices ``source_samples`` (shape (m,)).

    -1 reads the rest position 0 (zero history).
    """
    out = np.empty(source_samples.shape[0]) if out is None else out
    samples.take(np.maximum(source_samples, 0), out=out)
    out[source_samples < 0] = 0.0
    return out
