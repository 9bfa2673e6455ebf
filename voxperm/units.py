"""Units and physical constants used across voxperm (SI inside)."""
from __future__ import annotations

MILLIDARCY_M2 = 9.869233e-16
"""One millidarcy in m² (1 D = 9.869233e-13 m², the API RP 40 value)."""

__all__ = ["MILLIDARCY_M2", "peak_memory_mb"]


def peak_memory_mb(children: bool = False) -> float:
    """Peak resident memory of this process so far, in MB.

    Parameters
    ----------
    children : bool
        Report the largest finished child process instead (for work run in
        a subprocess).

    Returns
    -------
    float
        From ``ru_maxrss`` on Unix (kB on Linux, bytes on macOS); on Windows
        the peak working set through psutil when it is installed, else NaN.
    """
    import sys
    try:
        import resource
    except ImportError:            # Windows
        if children:
            return float("nan")
        try:
            import psutil
        except ImportError:
            return float("nan")
        info = psutil.Process().memory_info()
        return getattr(info, "peak_wset", info.rss) / 2 ** 20
    who = resource.RUSAGE_CHILDREN if children else resource.RUSAGE_SELF
    rss = resource.getrusage(who).ru_maxrss
    return rss / 2 ** 20 if sys.platform == "darwin" else rss / 1024.0
