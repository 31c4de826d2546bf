"""Tight timer slack for a thread that paces sub-millisecond I/O.

Linux lets a sleeping thread wake up to its *timer slack* late (50 us by default) so
that the kernel can batch wake-ups; ``sleep``, ``select`` and ``poll`` timeouts all
overshoot by it. A reader that polls a sensor every millisecond, or an emulator that
models a 0.2 ms answer latency, loses a tenth of its period to that batching, so such a
thread asks for the smallest slack (``PR_SET_TIMERSLACK``, see ``prctl(2)``). The
setting is per thread and needs no privilege; elsewhere than on Linux nothing changes.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

_PR_SET_TIMERSLACK = 29
_PR_GET_TIMERSLACK = 30


def _libc() -> ctypes.CDLL | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    except OSError:
        return None


def timer_slack_ns() -> int | None:
    """The calling thread's timer slack in nanoseconds; None where it cannot be read."""
    libc = _libc()
    if libc is None:
        return None
    value = int(libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0))
    return value if value >= 0 else None


def tighten_timer_slack(slack_ns: int = 1) -> bool:
    """Set the calling thread's timer slack to ``slack_ns`` (> 0); True when it took effect.

    (``0`` would mean "the process default" to the kernel, hence the minimum of 1 ns.)
    """
    if slack_ns < 1:
        raise ValueError(f"timer slack must be >= 1 ns, got {slack_ns}")
    libc = _libc()
    if libc is None:
        return False
    return int(libc.prctl(_PR_SET_TIMERSLACK, int(slack_ns), 0, 0, 0)) == 0
