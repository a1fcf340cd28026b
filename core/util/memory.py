"""A process's own peak memory.

``resource.getrusage(RUSAGE_SELF).ru_maxrss`` is not it on Linux: the high-water mark is
carried across ``fork`` and ``exec``, so a child started by a large process reports the
parent's size (a detect run of 0.33 GB read 1.7 GB when started from the test suite).
``VmHWM`` in ``/proc/self/status`` is the process's own; other systems fall back to
``ru_maxrss`` (kB on Linux, bytes on macOS).
"""

from __future__ import annotations

import sys


def peak_rss_kb() -> int:
    """This process's peak resident memory in kB since it started (or exec'd)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak // 1024 if sys.platform == "darwin" else peak
