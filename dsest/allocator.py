"""Process-wide memory allocator tuning for commands that stream many trials."""

from __future__ import annotations


def tune_allocator() -> bool:
    """Let glibc keep freed memory for reuse instead of returning it to the system.

    The trackers and estimators allocate a few arrays of the trial's length per
    trial; with glibc's defaults each such allocation is fresh memory from the
    kernel, and its page faults cost about 40 % of the tracking time. Raising
    the mmap and trim thresholds (32 MB, 256 MB) keeps the freed blocks for the
    next trial. Process-wide, so a command calls it, not the library; a no-op
    (returns False) where there is no glibc ``mallopt``.
    """
    import ctypes
    import ctypes.util
    import platform

    if platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        ok = libc.mallopt(m_mmap_threshold, 32 << 20) == 1
        return libc.mallopt(m_trim_threshold, 256 << 20) == 1 and ok
    except (OSError, AttributeError):
        return False
