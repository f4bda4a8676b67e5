"""Default parameters of reading hardware logs into trials (``dsest ingest csv|mcap|mat|
rosbag``), of the simulator's trials and of the hardware-style logs it emits.

Plain values and no imports, so that the command line takes its option defaults (and
the defaults its help states) from here without loading numpy; the modules that use them
import them from here: :mod:`dsest.ingest.align` (the gap and the delay), the log
ingest's :class:`dsest.jobs.ingest_logs.IngestConfig` (history and drift),
:mod:`dsest.ingest.synth.preset` (the trial length) and the jobs that emit logs
(:func:`dsest.jobs.synth.synth_file`, :func:`dsest.jobs.run.run_dir`).
"""

from __future__ import annotations

__all__ = [
    "DEFAULT_DRIFT",
    "DEFAULT_DURATION_S",
    "DEFAULT_HISTORY",
    "DEFAULT_LOG_FORMAT",
    "DEFAULT_MAX_DELAY_S",
    "DEFAULT_MAX_GAP_S",
]

#: Default longest interval between two samples that is interpolated over (s).
DEFAULT_MAX_GAP_S = 0.1
#: Default largest delay searched by :func:`dsest.ingest.align.estimate_delay` (s).
DEFAULT_MAX_DELAY_S = 1.0
#: Default value of a channel before its first sample, when shifted by the delay: zero
#: (the dyad rests at 0), not the first sample held.
DEFAULT_HISTORY = "zero"
#: Default correction of the novice loggers' clock drift: none.
DEFAULT_DRIFT = "none"
#: Default length of a simulated trial (s): the paper's protocol.
DEFAULT_DURATION_S = 60.0
#: Default format of the simulator's hardware-style logs (``--emit-logs``).
DEFAULT_LOG_FORMAT = "csv"
