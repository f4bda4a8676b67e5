"""Default parameters of reading hardware logs into trials (``dsest ingest csv|mcap|mat|
rosbag``), in seconds.

Plain numbers and no imports, so that the command line takes its option defaults from
here without loading numpy; :mod:`dsest.ingest.align`, which uses them, imports them.
"""

from __future__ import annotations

__all__ = ["DEFAULT_MAX_DELAY_S", "DEFAULT_MAX_GAP_S"]

#: Default longest interval between two samples that is interpolated over (s).
DEFAULT_MAX_GAP_S = 0.1
#: Default largest delay searched by :func:`dsest.ingest.align.estimate_delay` (s).
DEFAULT_MAX_DELAY_S = 1.0
