"""Frame rate, lost frames and bias time of the SUNTouch driver for each emulator mode.

Usage: python bench/bench_tactile.py [--duration 5] [--rate 1000] [--pacing schedule]
       [--frame-timeout-ms MS]
       [--modes low-latency,ftdi-16ms,chunked,jittered] [--baseline] [--in-process]

For each emulator timing mode (robot/suntouch/emulator.py: ``low-latency`` forwards each
answer at once, ``ftdi-16ms`` holds it for the FTDI latency timer, ``chunked`` sends
8-byte pieces, ``jittered`` answers after 0.5-2 ms, also ``ftdi-1ms``, ``finger-500hz``,
``instant``) the driver connects (the link check: round trip, derived deadlines, the
warning), computes a bias (timed), then reads for ``--duration`` s.

Lost polls = timeouts + garbled answers + errors + slots the loop itself gave up; slots
a slow answer overran are the finger's (or the adapter's) rate, reported apart as
``finger_limited``. The emulator serves a scripted sequence whose map k carries k in
every taxel, so lost answers also show up as gaps in k independently of the driver's
counters. By default the emulator runs in a child process (the real pad is a separate
device); ``--in-process`` shares the interpreter (and its GIL).

Prints one JSON line per mode. Exit status 1 when a target misses: ``low-latency``
>= 95 % of the poll rate and 0 lost; every mode: 0 sequence gaps, the bias done; a mode
slower than ``slow_round_trip_s`` must carry the warning.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages

from robot.suntouch import SUNTouchDriver
from robot.suntouch.emulator import TIMING_MODES, SUNTouchEmulator
from robot.suntouch.protocol import VOLTS_PER_COUNT

DEFAULT_MODES = "low-latency,ftdi-16ms,chunked,jittered"
BASE = 100
PERIOD = 3000  # script length; map k carries k mod PERIOD


def _script(rows: int, cols: int) -> list[np.ndarray]:
    # a triangle 0, 1, ..., PERIOD-1, ..., 1: consecutive maps differ by one count
    ramp = list(range(PERIOD)) + list(range(PERIOD - 2, 0, -1))
    return [np.full((rows, cols), (BASE + k) * VOLTS_PER_COUNT) for k in ramp]


def _serve(conn, rows: int, cols: int, realtime: bool, mode: str) -> None:
    if realtime:  # the emulator stands in for hardware, which does not share the CPU
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        except (OSError, AttributeError):
            pass
    with SUNTouchEmulator(rows, cols, source=_script(rows, cols), timing=mode) as emu:
        conn.send(emu.path)
        conn.recv()  # wait for "stop"


def _index_gaps(frames) -> int:
    """Consecutive frames whose maps are not neighbours in the script (a lost answer)."""
    ks = [int(round(f.raw_volts[0, 0] / VOLTS_PER_COUNT)) - BASE for f in frames]
    return sum(abs(b - a) != 1 for a, b in zip(ks, ks[1:], strict=False))


def _percentile_ms(ages: list[float], q: float) -> float | None:
    finite = [a for a in ages if np.isfinite(a)]
    return round(1e3 * float(np.percentile(finite, q)), 3) if finite else None


def run_mode(mode: str, args: argparse.Namespace, baseline: bool = False) -> dict:
    """Connect, bias and read over one emulator mode; the figures as a dict."""
    emu = child = parent = None
    if args.in_process:
        emu = SUNTouchEmulator(
            args.rows, args.cols, source=_script(args.rows, args.cols), timing=mode
        )
        path = emu.start()
    else:
        parent, child_conn = mp.Pipe()
        child = mp.get_context("spawn").Process(
            target=_serve,
            args=(child_conn, args.rows, args.cols, args.realtime, mode),
            daemon=True,
        )
        child.start()
        path = parent.recv()
    n_buffer = int(args.duration * args.rate * 1.2) + 1000
    # the baseline: the settings before the link check (5 ms deadline, 1 s bias timeout)
    fixed = dict(frame_timeout_s=0.005, bias_timeout_s=1.0, check_link=False) if baseline else {}
    if args.frame_timeout_ms is not None and not baseline:
        fixed["frame_timeout_s"] = args.frame_timeout_ms / 1e3
    drv = SUNTouchDriver(
        path,
        rows=args.rows,
        cols=args.cols,
        rate_hz=args.rate,
        buffer_size=n_buffer,
        pacing=args.pacing,
        **fixed,
    )
    bias_ok = True
    try:
        drv.connect()
        link = drv.link
        try:
            drv.wait_bias()  # the first bias, started by connect()
        except TimeoutError:
            bias_ok = False
        t_bias = time.monotonic()
        try:
            drv.compute_bias()
        except TimeoutError:
            bias_ok = False
        bias_s = time.monotonic() - t_bias
        s0, t0 = drv.stats(), time.monotonic()
        ages = []  # how old the newest frame is when a caller asks (every ~5 ms)
        while time.monotonic() - t0 < args.duration:
            latest = drv.latest()
            now = time.monotonic()
            ages.append(now - latest.timestamp if hasattr(latest, "deformation_m") else np.inf)
            time.sleep(0.005)
        s1, t1 = drv.stats(), time.monotonic()
        frames = drv.frames_since(t0)
    finally:
        drv.close()
        if emu is not None:
            emu.stop()
        if child is not None:
            parent.send("stop")
            child.join(timeout=5)
    elapsed = t1 - t0
    d = {
        k: getattr(s1, k) - getattr(s0, k)
        for k in (
            "polls",
            "frames",
            "timeouts",
            "partial_frames",
            "garbage",
            "stray_flushes",
            "stray_bytes",
            "glitches",
            "skipped_polls",
            "finger_limited",
            "errors",
        )
    }
    return {
        "mode": mode,
        "settings": "fixed 5 ms / 1 s (baseline)" if baseline else "derived at connect",
        "pacing": args.pacing,
        "target_rate_hz": args.rate,
        "duration_s": round(elapsed, 3),
        "rate_hz": round(d["frames"] / elapsed, 1),
        **d,
        "lost_polls": s1.lost_polls - s0.lost_polls,
        "sequence_gaps": _index_gaps(frames),
        "bias_s": round(bias_s, 3),
        "bias_ok": bias_ok,
        "bias_timeout_s": round(link.bias_timeout_s, 3),
        "round_trip_ms_connect": None if baseline else round(1e3 * link.round_trip_s, 3),
        "round_trip_ms_floor": None if baseline else round(1e3 * link.round_trip_p25_s, 3),
        "round_trip_ms_running": round(1e3 * s1.round_trip_s, 3),
        "frame_timeout_ms": round(1e3 * link.frame_timeout_s, 2),
        "warning": bool(link.warnings),
        # (over the asks that got a frame; the others are counted in latest_unavailable)
        "latest_age_ms_p50": _percentile_ms(ages, 50),
        "latest_age_ms_p99": _percentile_ms(ages, 99),
        "latest_unavailable": int(np.sum(~np.isfinite(ages))),
        "emulator": "in-process"
        if args.in_process
        else ("child process, SCHED_FIFO" if args.realtime else "child process"),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def targets_met(r: dict, slow_round_trip_ms: float = 4.0) -> bool:
    """The issue's targets for one mode's figures."""
    ok = r["sequence_gaps"] == 0 and r["bias_ok"]
    if r["mode"] == "low-latency":
        ok = ok and r["rate_hz"] >= 0.95 * r["target_rate_hz"] and r["lost_polls"] == 0
    if r["round_trip_ms_floor"] is not None and r["round_trip_ms_floor"] > slow_round_trip_ms:
        ok = ok and r["warning"]
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0, help="seconds to measure per mode")
    ap.add_argument("--rate", type=float, default=1000.0, help="poll rate, Hz")
    ap.add_argument("--pacing", choices=("schedule", "on-answer"), default="schedule")
    ap.add_argument(
        "--frame-timeout-ms",
        type=float,
        default=None,
        help="fix the frame deadline (default: derived from the round trip at connect, "
        "which on a loaded host varies from run to run)",
    )
    ap.add_argument(
        "--modes", default=DEFAULT_MODES, help=f"comma-separated, of {', '.join(TIMING_MODES)}"
    )
    ap.add_argument("--rows", type=int, default=6)
    ap.add_argument("--cols", type=int, default=2)
    ap.add_argument("--in-process", action="store_true", help="emulator in this process")
    ap.add_argument(
        "--baseline",
        action="store_true",
        help="also run each mode with the former fixed settings (5 ms frame deadline, "
        "1 s bias timeout, no link check), side by side; not held to targets",
    )
    ap.add_argument(
        "--realtime",
        action="store_true",
        help="run the emulator process SCHED_FIFO (as a device would not share the "
        "CPU); needs the privilege, ignored without it",
    )
    args = ap.parse_args(argv)
    if args.frame_timeout_ms is not None and not 0 < args.frame_timeout_ms <= 1000:
        print(
            f"bench_tactile: --frame-timeout-ms must be in (0, 1000], got {args.frame_timeout_ms}",
            file=sys.stderr,
        )
        return 2
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = [m for m in modes if m not in TIMING_MODES]
    if unknown or not modes:
        print(
            f"bench_tactile: unknown mode(s) {unknown}; use {', '.join(TIMING_MODES)}",
            file=sys.stderr,
        )
        return 2
    ok = True
    for mode in modes:
        result = run_mode(mode, args)
        print(json.dumps(result), flush=True)
        ok = ok and targets_met(result)
        if args.baseline:
            print(json.dumps(run_mode(mode, args, baseline=True)), flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
