"""Test data builders shared by the test modules (independent of the simulator)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa

from dsest import provenance, tableio
from dsest.ingest import schema


def spring_signals(
    k0: float = 60.0,
    delay_s: float = 0.0,
    n: int = 2000,
    rate_hz: float = 100.0,
    amplitude_m: float = 0.02,
    omega: float = 0.518,
    lag_s: float = 0.3,
) -> dict[str, np.ndarray]:
    """Analytic signals of an exact spring novice: positions are shifted sinusoids.

    x1 leads x2 by ``lag_s``; ``x2_hat`` and ``x1_tilde`` are the exact delayed
    copies; ``f1 = k0 (x2_hat - x2_hat(0))`` (quasi-static balance of the
    received displacement) and ``f2 = -k0 (x2 - x2(0))``.
    """
    t = np.arange(n) / rate_hz

    def x1_at(tt):
        return 1.5 * amplitude_m * np.sin(omega * (tt + lag_s)) * (tt >= -lag_s)

    def x2_at(tt):
        return amplitude_m * np.sin(omega * tt) * (tt >= 0)

    x2 = x2_at(t)
    x2_hat = x2_at(t - delay_s)
    return {
        "t": t,
        "x1": x1_at(t),
        "x2_hat": x2_hat,
        "x1_tilde": x1_at(t - 2 * delay_s),
        "x2": x2,
        "f1": k0 * (x2_hat - x2_hat[0]),
        "f2": -k0 * (x2 - x2[0]),
    }


def trial(
    trial_id: str = "t0",
    axis: str = "x",
    delay_s: float = 0.0,
    k0: float = 60.0,
    repeat: int | None = 0,
    **signal_kwargs,
) -> pa.Table:
    """One exact-spring trial as a trials-schema table."""
    return schema.trial_table(
        trial_id=trial_id,
        axis=axis,
        delay_s=delay_s,
        k0_nominal=k0,
        repeat=repeat,
        signals=spring_signals(k0=k0, delay_s=delay_s, **signal_kwargs),
    )


def write_trials(path: Path, tables: list[pa.Table], steps: list | None = None) -> Path:
    """Write trial tables as a trials file (one row group per trial) with provenance."""
    prov = provenance.build("trials", steps or [provenance.step("test", "pytest", {})])
    with tableio.TableSink(
        path, schema.output_schema(tables[0].schema), provenance.encode(prov)
    ) as sink:
        for table in tables:
            sink.write(table)
    return path


def protocol_options(
    delays: str = "0",
    repeats: int = 2,
    duration: float | None = 10,
    *,
    axes: str = "x",
    k0: str = "60",
) -> list[str]:
    """The options of a small simulated protocol, for ``dsest run`` and ``dsest ingest
    synth``: ``--axes AXES --k0 K0 --delays DELAYS --repeats N --duration S`` (no
    ``--duration`` with ``duration=None``: the command's default length)."""
    options = ["--axes", axes, "--k0", k0, "--delays", delays, "--repeats", str(repeats)]
    return options if duration is None else [*options, "--duration", f"{duration:g}"]


def plan_options(experiments: int, delay: str | None = None) -> list[str]:
    """The options of a small ``dsest plan``: from 60 to 72 N/m, 3 repeats of 3 s at
    100 Hz, ``experiments`` simulated experiments, at ``--delay`` when given."""
    at = [] if delay is None else ["--delay", delay]
    protocol = ["--repeats", "3", "--duration", "3", "--rate", "100"]
    return ["--from", "60", "--to", "72", *at, *protocol, "--experiments", str(experiments)]


def sweep_grid(grid: str, duration_s: float = 2.0, delay_s: float = 0.16) -> str:
    """The text of a ``dsest sweep`` grid file: a base protocol of one trial (x axis, k0
    60 N/m, ``delay_s``, ``duration_s`` at 100 Hz) and ``grid``, the lines of its
    ``[grid]`` table (and of any table after it)."""
    return f"""
[base]
duration_s = {duration_s!r}
sample_rate_hz = 100.0
[base.protocol]
axes = ["x"]
k0 = [60.0]
delays_s = [{delay_s!r}]
repeats = 1
[grid]
{grid}
"""


#: A meta-path finder that records every attempt to import pandas, whether it is installed
#: or not (pyarrow's ``pyarrow.array`` and ``Array.to_numpy`` look for it: 0.3-0.6 s).
_PANDAS_HOOK = (
    "import sys\n"
    "class Hook:\n"
    "    seen = False\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        Hook.seen = Hook.seen or name == 'pandas'\n"
    "sys.meta_path.insert(0, Hook())\n"
)


def tries_to_import_pandas(code: str) -> bool:
    """Whether running ``code`` in a fresh interpreter tries to import pandas."""
    out = subprocess.run(
        [sys.executable, "-c", _PANDAS_HOOK + code + "\nprint(Hook.seen)\n"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    return out.splitlines()[-1] == "True"
