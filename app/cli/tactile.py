"""``cabletouch tactile``: watch a SUNTouch pad live, or serve an emulated one.

* ``tactile monitor [--port DEV] [--rows 6 --cols 2 --baud 1000000] [--rate 1000]
  [--pacing schedule|on-answer] [--gain 0.002] [--duration S]``: what the link check
  at connect found (answer round trip, low-latency result, frame deadline, bias
  timeout, a warning naming the fix when the adapter is slow), then a live table of
  the taxel map (deformation in mm and bias-free volts) with the frame rate, the
  running round trip and the timeout, garbage, glitch, finger-limited and reconnect
  counters; ``--duration`` exits after S seconds. A finger whose answer does not fit
  ``--rows`` x ``--cols`` is bad input (exit 2, the line names the shape that fits).
* ``tactile emulate [--scripted FILE] [--rows --cols] [--timing MODE] [--duration S]``:
  starts the pty emulator (``--timing``: instant, low-latency, ftdi-1ms, ftdi-16ms,
  chunked, jittered, finger-500hz), prints its device path on the first line and
  serves until Ctrl-C (or S seconds). Without ``--scripted`` the pad rests 2 s in the air,
  then a cable-like ridge sweeps across it and back in 6 s, and again;
  ``FILE`` (.npy, .json or .yaml) holds a list of ``rows x cols`` volt maps
  served one per poll, cycling.

Exit status: 0 done, 1 the job failed (no frame arrived), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import stat
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from robot.interfaces import SensorUnavailable
from robot.suntouch import FrameShapeError, SUNTouchDriver, SUNTouchStats
from robot.suntouch.emulator import REST_VOLTS, TIMING_MODES, SUNTouchEmulator

RIDGE_VOLTS = 0.6  # drop at the ridge of the emulated cable
REST_S = 2.0  # each cycle starts with the pad in the air (time to take a bias)
SWEEP_PERIOD_S = 6.0


class BadInput(Exception):
    """A bad argument or file: one line, exit status 2."""


# -- monitor ----------------------------------------------------------------------------
def _map_table(deformation_m: np.ndarray | None, volts: np.ndarray | None) -> Table:
    rows, cols = (0, 0) if deformation_m is None else deformation_m.shape
    table = Table(title="SUNTouch tactile map: deformation mm (bias-free V)")
    table.add_column("row", justify="right")
    for j in range(cols):
        table.add_column(f"col {j}", justify="right")
    for i in range(rows):
        cells = [f"{deformation_m[i, j] * 1e3:6.3f} ({volts[i, j]:+.3f})" for j in range(cols)]
        table.add_row(str(i), *cells)
    return table


def _stats_line(stats: SUNTouchStats, state: str) -> Text:
    return Text(
        f"rate {stats.rate_hz:7.1f} Hz | round trip {stats.round_trip_s * 1e3:.2f} ms | "
        f"frames {stats.frames} | timeouts {stats.timeouts} | garbage {stats.garbage} | "
        f"glitches {stats.glitches} | finger-limited {stats.finger_limited} | "
        f"reconnects {stats.reconnects} | {state}"
    )


def _render(driver: SUNTouchDriver) -> Group:
    latest = driver.latest()
    if isinstance(latest, SensorUnavailable):
        return Group(_map_table(None, None), _stats_line(driver.stats(), latest.reason))
    return Group(
        _map_table(latest.deformation_m, latest.volts),
        _stats_line(driver.stats(), f"t = {latest.timestamp:.3f} s"),
    )


def _monitor(args: argparse.Namespace) -> int:
    _check_shape(args.rows, args.cols)
    if args.duration is not None and args.duration <= 0:
        raise BadInput(f"--duration must be > 0, got {args.duration}")
    try:
        driver = SUNTouchDriver(
            args.port,
            args.baud,
            args.rows,
            args.cols,
            rate_hz=args.rate,
            gain_m_per_v=args.gain,
            pacing=args.pacing,
        )
    except ValueError as exc:
        raise BadInput(str(exc)) from exc
    try:
        driver.connect()
    except FrameShapeError as exc:
        raise BadInput(str(exc).replace("tactile.rows / tactile.cols", "--rows / --cols")) from exc
    except ConnectionError as exc:
        if not os.path.exists(args.port):
            raise BadInput(f"--port {args.port}: no such device") from exc
        if not stat.S_ISCHR(os.stat(args.port).st_mode):  # a file, a folder: not a port
            raise BadInput(f"--port {args.port}: not a serial device") from exc
        print(f"tactile monitor: {exc}", file=sys.stderr)
        return 1
    console = Console(file=sys.stdout)
    if driver.link is not None:
        console.print(Text(f"link: {driver.link.summary()}"), soft_wrap=True)
        for warning in driver.link.warnings:
            console.print(Text(f"warning: {warning}"), soft_wrap=True)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        with Live(
            _render(driver), console=console, refresh_per_second=10, auto_refresh=False
        ) as live:
            while t_end is None or time.monotonic() < t_end:
                time.sleep(0.1)
                live.update(_render(driver), refresh=True)
    except KeyboardInterrupt:
        pass
    finally:
        driver.close()
    stats = driver.stats()
    console.line()
    console.print(_stats_line(stats, "closed"))
    return 0 if stats.frames > 0 else 1


# -- emulate ----------------------------------------------------------------------------
def sweeping_ridge(
    rows: int, cols: int, clock: Callable[[], float] = time.monotonic
) -> Callable[[], np.ndarray]:
    """Volts of a cable-like ridge sweeping across the rows and back, after a rest in the air."""
    t0 = clock()
    i = np.arange(rows)[:, None] * np.ones((1, cols))
    rest = np.full((rows, cols), REST_VOLTS)

    def source() -> np.ndarray:
        t = (clock() - t0) % (REST_S + SWEEP_PERIOD_S)
        if t < REST_S:
            return rest
        phase = (t - REST_S) / SWEEP_PERIOD_S
        centre = (rows - 1) * (1 - abs(2 * phase - 1))
        return rest - RIDGE_VOLTS * np.exp(-0.5 * ((i - centre) / 0.6) ** 2)

    return source


def load_script(path: str, rows: int, cols: int) -> list[np.ndarray]:
    """Maps (volts) from a .npy array (N, rows, cols) or a .json/.yaml list of maps."""
    p = Path(path)
    if not p.is_file():
        raise BadInput(f"--scripted {path}: no such file")
    try:
        if p.suffix == ".npy":
            data = np.load(p)
        elif p.suffix == ".json":
            data = np.asarray(json.loads(p.read_text()), dtype=float)
        elif p.suffix in (".yaml", ".yml"):
            data = np.asarray(yaml.safe_load(p.read_text()), dtype=float)
        else:
            raise BadInput(f"--scripted {path}: use a .npy, .json or .yaml file")
    except (ValueError, TypeError, json.JSONDecodeError, yaml.YAMLError) as exc:
        raise BadInput(f"--scripted {path}: cannot read maps ({exc})") from exc
    if data.ndim == 2:
        data = data[None]
    if data.ndim != 3 or data.shape[1:] != (rows, cols) or len(data) == 0:
        raise BadInput(
            f"--scripted {path}: maps must have shape (N, {rows}, {cols}), got {data.shape}"
        )
    if not np.all(np.isfinite(data)) or data.min() < 0 or data.max() > 3.3:
        raise BadInput(f"--scripted {path}: volts must be finite and within 0-3.3 V")
    return list(data)


def _emulate(args: argparse.Namespace) -> int:
    _check_shape(args.rows, args.cols)
    source = (
        load_script(args.scripted, args.rows, args.cols)
        if args.scripted
        else sweeping_ridge(args.rows, args.cols)
    )
    emulator = SUNTouchEmulator(args.rows, args.cols, source=source, timing=args.timing)
    previous = _stop_on_sigterm()
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        print(emulator.start(), flush=True)
        while t_end is None or time.monotonic() < t_end:
            time.sleep(0.05)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (see _stop_on_sigterm): the way to stop it
        pass
    finally:
        emulator.stop()  # removes its pty link and temporary folder
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    print(f"served {emulator.polls} polls ({emulator.frames_sent} frames)", flush=True)
    return 0


def _stop_on_sigterm() -> Any:
    """Make SIGTERM end the emulator as Ctrl-C does (cleanly); returns the previous handler."""

    def handle(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, handle)
    except ValueError:  # not the main thread
        return None


# -- wiring -----------------------------------------------------------------------------
def _check_shape(rows: int, cols: int) -> None:
    if not 1 <= rows <= 32:
        raise BadInput(f"--rows must be in 1..32, got {rows}")
    if not 1 <= cols <= 32:
        raise BadInput(f"--cols must be in 1..32, got {cols}")


def _guard(handler: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except BadInput as exc:
            print(f"tactile {args.tactile_cmd}: {exc}", file=sys.stderr)
            return 2

    return run


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``tactile monitor`` and ``tactile emulate``."""
    p = subparsers.add_parser("tactile", help="SUNTouch tactile pad: monitor or emulate")
    sub = p.add_subparsers(dest="tactile_cmd", required=True)

    mon = sub.add_parser("monitor", help="live taxel map with rate and error counters")
    mon.add_argument("--port", default="/dev/ttyUSB0", help="serial device (default %(default)s)")
    mon.add_argument("--baud", type=int, default=1_000_000)
    mon.add_argument("--rows", type=int, default=6)
    mon.add_argument("--cols", type=int, default=2)
    mon.add_argument("--rate", type=float, default=1000.0, help="poll rate, Hz")
    mon.add_argument(
        "--pacing",
        choices=("schedule", "on-answer"),
        default="schedule",
        help="poll on a schedule at --rate, or as soon as each answer is in",
    )
    mon.add_argument("--gain", type=float, default=0.002, help="calibration gain, m/V")
    mon.add_argument("--duration", type=float, default=None, help="exit after S seconds")
    mon.set_defaults(func=_guard(_monitor))

    emu = sub.add_parser("emulate", help="serve an emulated pad on a pty; prints its path")
    emu.add_argument("--scripted", default=None, help="maps to serve (.npy/.json/.yaml, volts)")
    emu.add_argument("--rows", type=int, default=6)
    emu.add_argument("--cols", type=int, default=2)
    emu.add_argument(
        "--timing",
        choices=sorted(TIMING_MODES),
        default="instant",
        help="how the finger and its adapter deliver answers (default %(default)s)",
    )
    emu.add_argument("--duration", type=float, default=None, help="exit after S seconds")
    emu.set_defaults(func=_guard(_emulate))
