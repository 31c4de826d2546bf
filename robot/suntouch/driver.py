"""SUNTouch serial driver: a reader thread polling the pad at a fixed rate.

Each poll writes ``a`` and reads ``rows * cols * 2`` bytes with a per-frame
deadline. What can go wrong on a USB serial link, and what the reader does:

* a short read (deadline passed)   -> counted in ``timeouts``, input flushed;
* bytes left after a full answer
  (garbage, a misaligned frame)    -> frame dropped, counted in ``garbage``, flushed;
  when they are whole frames (a late answer to a timed-out poll came first)
  the last frame, the answer to this poll, is kept and ``stray_flushes`` counted;
* bytes waiting before a poll (the
  late answer to a timed-out poll) -> flushed, counted in ``stray_flushes``;
* a taxel jumping > 0.05 V         -> sample dropped, counted in ``glitches``;
* ``SerialException``/``OSError``
  (unplug)                         -> port closed, ``latest()`` reports
  :class:`SensorUnavailable` since the failure, the port is reopened by path
  with exponential back-off, the gap is kept in ``stats().last_gap_s``.

No exception leaves the reader thread: anything unexpected is counted in
``errors`` with the last message in ``last_error``. Frames are timestamped on
the given clock; staleness is judged on the wall clock (``time.perf_counter``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import termios
import threading
import time
from dataclasses import dataclass

import numpy as np
import serial

from robot.clock import WallClock
from robot.interfaces import Clock, SensorUnavailable, TactileFrame
from robot.suntouch.processing import Calibration, TactileChain
from robot.suntouch.protocol import COUNT_MASK, POLL, VOLTS_PER_COUNT, frame_size

_LINK_ERRORS = (serial.SerialException, OSError, termios.error)
# A late loop (scheduler jitter) polls back to back until it is on schedule
# again, as long as it is at most this many periods behind.
_CATCH_UP_PERIODS = 20
_WRITE_TIMEOUT_S = 0.25


@dataclass
class SUNTouchStats:
    """Counters of the reader thread (a snapshot is returned by ``stats()``)."""

    polls: int = 0  # poll bytes written
    frames: int = 0  # frames accepted into the ring buffer (or the bias)
    timeouts: int = 0  # short reads at the frame deadline
    garbage: int = 0  # frames dropped because stray bytes followed them
    stray_flushes: int = 0  # bytes found waiting before a poll (late answer, noise): flushed
    glitches: int = 0  # samples dropped by the glitch filter
    skipped_polls: int = 0  # schedule slots missed because the loop ran late
    disconnects: int = 0
    reconnects: int = 0
    errors: int = 0  # unexpected exceptions caught in the reader thread
    last_error: str = ""
    last_gap_s: float = 0.0  # length of the last disconnection, on the driver's clock
    rate_hz: float = 0.0  # accepted frames per second over the last ~0.5 s

    @property
    def lost_polls(self) -> int:
        """Poll slots that produced no frame: skipped, timed out, garbled or failed."""
        return self.skipped_polls + self.timeouts + self.garbage + self.errors


class SUNTouchDriver:
    """Reads a SUNTouch pad over a serial port; implements ``TactileSensor``.

    ``connect()`` opens the port (raising ``ConnectionError`` naming it when it
    cannot), starts the reader and a first bias estimate; ``latest()`` returns
    :class:`SensorUnavailable` until that bias is ready (about 0.11 s at 1 kHz).
    ``compute_bias()`` blocks until a new bias is ready (raises ``TimeoutError``
    after ``timeout_s``); ``request_bias()`` + ``bias_ready()`` is the
    non-blocking form for behaviour-tree leaves.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 1_000_000,
        rows: int = 6,
        cols: int = 2,
        rate_hz: float = 1000.0,
        frame_timeout_s: float = 0.005,
        glitch_threshold_v: float | None = 0.05,
        bias_discard: int = 10,
        bias_average: int = 100,
        gain_m_per_v: float | np.ndarray | list[float] = 0.002,
        offset_m: float | np.ndarray | list[float] = 0.0,
        buffer_size: int = 4096,
        stale_after_s: float = 0.05,
        reconnect_backoff_s: tuple[float, float] = (0.02, 0.25),
        clock: Clock | None = None,
    ) -> None:
        if not port:
            raise ValueError("SUNTouch port must be a device path, got an empty string")
        if not rate_hz > 0:
            raise ValueError(f"SUNTouch rate_hz must be > 0, got {rate_hz}")
        if not frame_timeout_s > 0:
            raise ValueError(f"SUNTouch frame_timeout_s must be > 0, got {frame_timeout_s}")
        if buffer_size < 1:
            raise ValueError(f"SUNTouch buffer_size must be >= 1, got {buffer_size}")
        lo, hi = reconnect_backoff_s
        if not 0 < lo <= hi:
            raise ValueError(f"SUNTouch reconnect_backoff_s must be 0 < min <= max, got {lo}, {hi}")
        self.port = port
        self.baudrate = int(baudrate)
        self.rows, self.cols = int(rows), int(cols)
        self.frame_bytes = frame_size(self.rows, self.cols)
        self.period_s = 1.0 / rate_hz
        self.frame_timeout_s = float(frame_timeout_s)
        self.stale_after_s = float(stale_after_s)
        self._backoff_min, self._backoff_max = float(lo), float(hi)
        self._clock: Clock = clock or WallClock()
        self._chain = TactileChain(
            self.rows,
            self.cols,
            Calibration.create(self.rows, self.cols, gain_m_per_v, offset_m),
            glitch_threshold_v,
            bias_discard,
            bias_average,
        )
        shape = (buffer_size, self.rows, self.cols)
        self._ts = np.zeros(buffer_size)
        self._raw = np.zeros(shape)
        self._volts = np.zeros(shape)
        self._deformation = np.zeros(shape)
        self._count = 0  # frames written in total (the ring index is count % size)
        self._last_wall = 0.0
        self._lock = threading.Lock()
        self._bias_cv = threading.Condition(self._lock)
        self._bias_requested = 0
        self._bias_completed = 0
        self._bias_started = 0
        self._backoff = self._backoff_min
        self._stats = SUNTouchStats()
        self._serial: serial.Serial | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._connected_at = 0.0
        self._down_since: float | None = None
        self._down_reason = ""
        self._rate_t0 = 0.0
        self._rate_n0 = 0

    # -- life cycle ---------------------------------------------------------------
    def connect(self) -> None:
        """Open the port, start the reader thread and a first bias estimate."""
        if self._thread is not None:
            return
        try:
            self._serial = self._open()
        except _LINK_ERRORS as exc:
            raise ConnectionError(f"cannot open SUNTouch port {self.port}: {exc}") from exc
        self._connected_at = self._clock.now()
        self._down_since = None
        self._stop.clear()
        self.request_bias()
        self._thread = threading.Thread(target=self._run, name=f"suntouch:{self.port}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the reader thread and close the port (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_serial()

    def __enter__(self) -> SUNTouchDriver:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- TactileSensor ------------------------------------------------------------
    def latest(self) -> TactileFrame | SensorUnavailable:
        """The newest calibrated frame, or why there is none (down, stale, no bias yet)."""
        with self._lock:
            if self._thread is None:
                return SensorUnavailable(self._clock.now(), f"SUNTouch {self.port} not connected")
            if self._down_since is not None:
                return SensorUnavailable(
                    self._down_since, f"SUNTouch link {self.port} down: {self._down_reason}"
                )
            if self._count == 0:
                return SensorUnavailable(
                    self._connected_at, f"SUNTouch {self.port}: no frame yet (estimating bias)"
                )
            i = (self._count - 1) % len(self._ts)
            age = time.perf_counter() - self._last_wall
            if age > self.stale_after_s:
                return SensorUnavailable(
                    float(self._ts[i]), f"SUNTouch {self.port}: no frame for {age:.3f} s"
                )
            return self._frame(i)

    def frames_since(self, t: float) -> list[TactileFrame]:
        """Buffered frames with a timestamp after ``t``, oldest first."""
        with self._lock:  # copy out under the lock, build the frames after it
            size = len(self._ts)
            order = np.arange(self._count - min(self._count, size), self._count) % size
            order = order[self._ts[order] > t]
            ts, raw = self._ts[order], self._raw[order]
            volts, deformation = self._volts[order], self._deformation[order]
        return [
            TactileFrame(timestamp=float(ts[k]), volts=volts[k], deformation_m=deformation[k],
                         raw_volts=raw[k])
            for k in range(len(order))
        ]

    def request_bias(self) -> None:
        """Start a new bias estimate (non-blocking); the old bias is used meanwhile."""
        with self._lock:
            self._bias_requested += 1

    def bias_ready(self) -> bool:
        """True when every requested bias estimate has completed."""
        with self._lock:
            return self._bias_completed >= self._bias_requested

    def compute_bias(self, timeout_s: float = 1.0) -> None:
        """Estimate a new bias and wait for it (~0.11 s at 1 kHz); TimeoutError if it stalls."""
        if self._thread is None:
            raise RuntimeError(f"SUNTouch {self.port} not connected: call connect() first")
        self.request_bias()
        self.wait_bias(timeout_s)

    def wait_bias(self, timeout_s: float = 1.0) -> None:
        """Wait until every requested bias is ready (e.g. the one ``connect()`` starts)."""
        with self._bias_cv:
            target = self._bias_requested
            ok = self._bias_cv.wait_for(lambda: self._bias_completed >= target, timeout_s)
        if not ok:
            raise TimeoutError(
                f"SUNTouch {self.port}: bias not ready after {timeout_s} s "
                f"({self._stats.frames} frames, down={self._down_since is not None})"
            )

    @property
    def bias(self) -> np.ndarray | None:
        with self._lock:
            return None if self._chain.bias is None else self._chain.bias.copy()

    def stats(self) -> SUNTouchStats:
        """A snapshot of the reader's counters."""
        with self._lock:
            return dataclasses.replace(self._stats)

    # -- reader thread ------------------------------------------------------------
    def _open(self) -> serial.Serial:
        ser = serial.Serial()
        ser.port = self.port
        ser.baudrate = self.baudrate
        ser.timeout = self.frame_timeout_s
        # pyserial raises a write timeout when the thread was merely descheduled past it,
        # so the poll byte gets a generous one (a full output buffer: a hung device)
        ser.write_timeout = max(_WRITE_TIMEOUT_S, 10 * self.frame_timeout_s)
        ser.open()
        with contextlib.suppress(*_LINK_ERRORS, ValueError, NotImplementedError, AttributeError):
            ser.set_low_latency_mode(True)  # FTDI adapters; a pty refuses, which is fine
        ser.reset_input_buffer()
        return ser

    def _close_serial(self) -> None:
        ser, self._serial = self._serial, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def _run(self) -> None:
        next_t = time.perf_counter()
        self._rate_t0, self._rate_n0 = next_t, 0
        while not self._stop.is_set():
            try:
                if self._serial is None:
                    if not self._reopen():
                        continue
                    next_t = time.perf_counter()
                self._poll_once(self._serial)
            except _LINK_ERRORS as exc:
                self._link_down(f"{type(exc).__name__}: {exc}")
                with self._lock:
                    self._stats.rate_hz = 0.0
                continue
            except Exception as exc:  # never let anything escape the reader
                with self._lock:
                    self._stats.errors += 1
                    self._stats.last_error = f"{type(exc).__name__}: {exc}"
            next_t += self.period_s
            now = time.perf_counter()
            self._update_rate(now)
            delay = next_t - now
            if delay > 0:
                time.sleep(delay)
            elif delay < -_CATCH_UP_PERIODS * self.period_s:
                # too far behind to catch up with back-to-back polls: give the slots up
                missed = int(-delay / self.period_s)
                self._stats.skipped_polls += missed
                next_t += missed * self.period_s

    def _poll_once(self, ser: serial.Serial) -> None:
        if self._bias_requested > self._bias_completed and not self._chain.bias_running:
            self._chain.request_bias()
            self._bias_started = self._bias_requested
        if ser.in_waiting:
            ser.reset_input_buffer()
            self._stats.stray_flushes += 1
        try:
            ser.write(POLL)
        except serial.SerialTimeoutException:
            self._stats.timeouts += 1  # the device does not take our bytes: not an unplug
            ser.reset_output_buffer()
            return
        self._stats.polls += 1
        payload = ser.read(self.frame_bytes)
        if len(payload) < self.frame_bytes:
            self._stats.timeouts += 1
            ser.reset_input_buffer()
            return
        extra = ser.in_waiting
        if extra:
            if extra % self.frame_bytes:
                self._stats.garbage += 1
                ser.reset_input_buffer()
                return
            # whole frames queued behind: the late answer to a timed-out poll came first;
            # the newest answer is the last frame on the line
            payload = ser.read(extra)[-self.frame_bytes :]
            self._stats.stray_flushes += 1
        raw = (np.frombuffer(payload, dtype="<u2") & COUNT_MASK).reshape(self.rows, self.cols)
        raw = raw * VOLTS_PER_COUNT
        t = self._clock.now()
        chain = self._chain
        with self._lock:
            outcome = chain.process(raw)
            if not outcome.accepted:
                self._stats.glitches += 1
                return
            self._stats.frames += 1
            if outcome.bias_updated:
                self._bias_completed = self._bias_started
                self._bias_cv.notify_all()
            if chain.bias is None:
                return
            i = self._count % len(self._ts)
            self._ts[i] = t
            self._raw[i] = raw
            self._volts[i] = chain.volts
            self._deformation[i] = chain.deformation_m
            self._count += 1
            self._last_wall = time.perf_counter()

    def _update_rate(self, now: float) -> None:
        if now - self._rate_t0 >= 0.5:
            with self._lock:
                self._stats.rate_hz = (self._stats.frames - self._rate_n0) / (now - self._rate_t0)
            self._rate_t0, self._rate_n0 = now, self._stats.frames

    def _link_down(self, reason: str) -> None:
        self._close_serial()
        with self._lock:
            if self._down_since is None:
                self._down_since = self._clock.now()
                self._stats.disconnects += 1
            self._down_reason = reason
            self._stats.last_error = reason
        self._backoff = self._backoff_min

    def _reopen(self) -> bool:
        if self._stop.wait(self._backoff):
            return False
        try:
            ser = self._open()
        except _LINK_ERRORS as exc:
            with self._lock:
                self._down_reason = f"reopening: {type(exc).__name__}: {exc}"
            self._backoff = min(2.0 * self._backoff, self._backoff_max)
            return False
        self._serial = ser
        with self._lock:
            self._stats.reconnects += 1
            if self._down_since is not None:
                self._stats.last_gap_s = self._clock.now() - self._down_since
            self._down_since = None
            self._chain.reset_filter()
        return True

    def _frame(self, i: int) -> TactileFrame:
        return TactileFrame(
            timestamp=float(self._ts[i]),
            volts=self._volts[i].copy(),
            deformation_m=self._deformation[i].copy(),
            raw_volts=self._raw[i].copy(),
        )
