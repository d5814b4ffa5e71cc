"""The machine's resources, for the checks that refuse work up front: the memory this
process may still use, and how a byte count is shown. (Below every layer: the readers'
guard and the study's workload estimate both ask.)"""

from __future__ import annotations

import os


def available_memory_bytes() -> int:
    """Memory this process may still use (bytes): ``MemAvailable`` from ``/proc/meminfo``,
    else the physical memory, else 4 GiB when neither can be found."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 4 * 1024**3


def gigabytes(n: float) -> str:
    return f"{n / 1e9:.3g} GB"
