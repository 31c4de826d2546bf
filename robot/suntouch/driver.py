"""SUNTouch serial driver: a reader thread polling the finger, paced by the finger.

``connect()`` opens the port and checks the link (:mod:`robot.suntouch.link`): the
low-latency request's result, the frame shape (the bytes one ``a`` returns), the answer
round trip, and from it the frame deadline and bias timeout; a slow adapter is a
warning naming the fix (``link.warnings``, also logged), a wrong shape a
:class:`~robot.suntouch.link.FrameShapeError`.

Pacing (``pacing``):

* ``schedule`` — a poll every ``1 / rate_hz``; a poll never goes before the previous
  answer is in, so when the finger answers slower than the schedule the slots its answer
  overran are counted in ``finger_limited`` (the finger's own rate), not as lost; when
  the finger's median round trip fits a slot, a late poll is the host's doing (the
  reader descheduled) and its slots are caught up with back-to-back polls instead, as
  long as the reader is at most 20 periods behind;
* ``on-answer`` — the next poll as soon as the answer is in (as fast as the finger
  replies).

Each poll writes ``a`` and reads ``rows * cols * 2`` bytes within the frame deadline of
the poll; pieces that arrive within it are joined (:func:`robot.suntouch.reading.read_by`),
and counted: an answer is held until the line has stayed quiet after it for
``tail_guard_s`` — none while every answer so far came in one piece (a count that started
inside an earlier answer then has the rest of that answer waiting behind it at once),
the median round trip + 0.2 ms once any answer came in pieces, at connect or later
(``split_answers``; the guard never goes back down). What can go wrong on a USB serial
link, and what the reader does:

* a short read (deadline passed)   -> counted in ``timeouts`` (``partial_frames`` when
  some bytes came); the line is drained until quiet for one deadline, the late bytes
  counted in ``stray_bytes``, so a late tail never starts the next frame;
* bytes left after a full answer
  (garbage, a misaligned frame)    -> frame dropped, counted in ``garbage``, flushed;
  when they are whole frames (a late answer to a timed-out poll came first)
  the last frame, the answer to this poll, is kept and ``stray_flushes`` counted;
* bytes waiting before a poll      -> flushed, counted in ``stray_flushes``/``stray_bytes``;
* after any of these (and after connect or a reconnect) the count may have started
  inside an earlier answer (polls queued in a late finger): the next whole answer is
  accepted only when the line then stays quiet for one deadline (``resyncs``);
  a byte that follows is ``garbage`` and the line is drained;
* a taxel jumping > 0.05 V         -> sample dropped, counted in ``glitches``;
* ``SerialException``/``OSError``
  (unplug)                         -> port closed, ``latest()`` reports
  :class:`SensorUnavailable` since the failure, the port is reopened by path
  with exponential back-off, the gap is kept in ``stats().last_gap_s``.

No exception leaves the reader thread: anything unexpected is counted in
``errors`` with the last message in ``last_error``. Frames are timestamped on
the given clock; staleness is judged on the wall clock (``time.perf_counter``).

For ``cell check`` and ``tactile monitor``: ``link`` (:class:`LinkReport`: round trip,
low latency, deadlines, warnings), ``stats()`` (rate, lost polls, running round trip,
bias noise and time), ``bias_noise_v`` (per taxel).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import logging
import math
import termios
import threading
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import serial

from robot.clock import WallClock
from robot.device import Device
from robot.interfaces import Clock, SensorUnavailable, TactileFrame
from robot.suntouch import link as linkcheck
from robot.suntouch.link import LinkReport
from robot.suntouch.processing import Calibration, TactileChain
from robot.suntouch.protocol import COUNT_MASK, POLL, VOLTS_PER_COUNT, frame_size
from robot.suntouch.reading import read_by
from robot.timer_slack import tighten_timer_slack

log = logging.getLogger(__name__)

_LINK_ERRORS = (serial.SerialException, OSError, termios.error)
# A late loop (scheduler jitter) polls back to back until it is on schedule
# again, as long as it is at most this many periods behind.
_CATCH_UP_PERIODS = 20
_WRITE_TIMEOUT_S = 0.25
_SHAPE_PROBES = 5
_LATENCY_PROBES = 20
Pacing = Literal["schedule", "on-answer"]


@dataclass
class SUNTouchStats:
    """Counters of the reader thread (a snapshot is returned by ``stats()``)."""

    polls: int = 0  # poll bytes written
    frames: int = 0  # frames accepted into the ring buffer (or the bias)
    timeouts: int = 0  # short reads at the frame deadline
    partial_frames: int = 0  # ... of which some bytes had come (pieces not joined in time)
    split_answers: int = 0  # whole answers that came in more than one piece
    garbage: int = 0  # frames dropped because stray bytes followed them
    resyncs: int = 0  # answers confirmed whole (quiet after them) following a fault
    stray_flushes: int = 0  # bytes found waiting before a poll (late answer, noise): flushed
    stray_bytes: int = 0  # bytes flushed (before a poll, or drained after a timeout)
    glitches: int = 0  # samples dropped by the glitch filter
    skipped_polls: int = 0  # schedule slots given up because the loop itself ran late
    finger_limited: int = 0  # schedule slots an answer overran (the finger's rate): not lost
    disconnects: int = 0
    reconnects: int = 0
    errors: int = 0  # unexpected exceptions caught in the reader thread
    last_error: str = ""
    last_gap_s: float = 0.0  # length of the last disconnection, on the driver's clock
    rate_hz: float = 0.0  # accepted frames per second over the last ~0.5 s
    round_trip_s: float = 0.0  # median poll -> whole answer over the last 256 answers
    round_trip_p95_s: float = 0.0
    bias_noise_v: float = 0.0  # largest taxel standard deviation during the last bias
    last_bias_s: float = 0.0  # wall time the last bias estimate took

    @property
    def lost_polls(self) -> int:
        """Polls (or slots) that produced no frame through a fault: not the finger's rate."""
        return self.skipped_polls + self.timeouts + self.garbage + self.errors


class SUNTouchDriver(Device):
    """Reads a SUNTouch pad over a serial port; implements ``TactileSensor``.

    ``connect()`` opens the port (``ConnectionError`` naming it when it cannot, or when
    the finger does not answer), checks the link (see the module doc), starts the reader
    and a first bias estimate; ``latest()`` returns :class:`SensorUnavailable` until that
    bias is ready (``(bias_discard + bias_average) / rate`` s). ``compute_bias()`` blocks
    until a new bias is ready (``TimeoutError`` after ``timeout_s``, by default the
    derived ``link.bias_timeout_s``); ``request_bias()`` + ``bias_ready()`` is the
    non-blocking form for behaviour-tree leaves.

    ``frame_timeout_s`` / ``bias_timeout_s``: ``None`` derives them from the round trip
    measured at connect, within ``frame_timeout_bounds_s`` / ``bias_timeout_bounds_s``;
    a number fixes them. ``check_link=False`` skips the shape and latency probes (the
    frame deadline is then ``frame_timeout_s`` or its lower bound). ``tail_guard_s``: how
    long the line must stay quiet after an answer before it is accepted (``None``: none
    while the answers come in one piece, the median round trip + 0.2 ms from the first
    answer seen in pieces, at connect or later; a number fixes it).
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 1_000_000,
        rows: int = 6,
        cols: int = 2,
        rate_hz: float = 1000.0,
        frame_timeout_s: float | None = None,
        glitch_threshold_v: float | None = 0.05,
        bias_discard: int = 10,
        bias_average: int = 100,
        gain_m_per_v: float | np.ndarray | list[float] = 0.002,
        offset_m: float | np.ndarray | list[float] = 0.0,
        buffer_size: int = 4096,
        stale_after_s: float = 0.05,
        reconnect_backoff_s: tuple[float, float] = (0.02, 0.25),
        clock: Clock | None = None,
        pacing: Pacing = "schedule",
        bias_timeout_s: float | None = None,
        frame_timeout_bounds_s: tuple[float, float] = (0.005, 0.1),
        bias_timeout_bounds_s: tuple[float, float] = (1.0, 10.0),
        low_latency: bool = True,
        slow_round_trip_s: float = 0.004,
        probe_quiet_s: float = 0.03,
        check_link: bool = True,
        tail_guard_s: float | None = None,
    ) -> None:
        if not port:
            raise ValueError("SUNTouch port must be a device path, got an empty string")
        if not rate_hz > 0:
            raise ValueError(f"SUNTouch rate_hz must be > 0, got {rate_hz}")
        for name, value in (
            ("frame_timeout_s", frame_timeout_s),
            ("bias_timeout_s", bias_timeout_s),
        ):
            if value is not None and not value > 0:
                raise ValueError(f"SUNTouch {name} must be > 0, got {value}")
        for name, (lo, hi) in (
            ("frame_timeout_bounds_s", frame_timeout_bounds_s),
            ("bias_timeout_bounds_s", bias_timeout_bounds_s),
            ("reconnect_backoff_s", reconnect_backoff_s),
        ):
            if not 0 < lo <= hi:
                raise ValueError(f"SUNTouch {name} must be 0 < min <= max, got {lo}, {hi}")
        if pacing not in ("schedule", "on-answer"):
            raise ValueError(f"SUNTouch pacing must be 'schedule' or 'on-answer', got {pacing!r}")
        if buffer_size < 1:
            raise ValueError(f"SUNTouch buffer_size must be >= 1, got {buffer_size}")
        self.port = port
        self.baudrate = int(baudrate)
        self.rows, self.cols = int(rows), int(cols)
        self.frame_bytes = frame_size(self.rows, self.cols)
        self.period_s = 1.0 / rate_hz
        self.pacing: Pacing = pacing
        self._fixed_frame_timeout = frame_timeout_s
        self._fixed_bias_timeout = bias_timeout_s
        self.frame_timeout_bounds_s = (
            float(frame_timeout_bounds_s[0]),
            float(frame_timeout_bounds_s[1]),
        )
        self.bias_timeout_bounds_s = (
            float(bias_timeout_bounds_s[0]),
            float(bias_timeout_bounds_s[1]),
        )
        self.frame_timeout_s = float(frame_timeout_s or self.frame_timeout_bounds_s[0])
        self.bias_timeout_s = float(bias_timeout_s or self.bias_timeout_bounds_s[0])
        self.low_latency = bool(low_latency)
        self.slow_round_trip_s = float(slow_round_trip_s)
        self.probe_quiet_s = float(probe_quiet_s)
        self.check_link = bool(check_link)
        self.stale_after_s = float(stale_after_s)
        self._backoff_min, self._backoff_max = (float(x) for x in reconnect_backoff_s)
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
        self._bias_t0 = 0.0
        self._backoff = self._backoff_min
        self._stats = SUNTouchStats()
        self._round_trips: collections.deque[float] = collections.deque(maxlen=256)
        self._serial: serial.Serial | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._connected_at = 0.0
        self._down_since: float | None = None
        self._down_reason = ""
        self._rate_t0 = 0.0
        self._rate_n0 = 0
        self._resync = True  # confirm the next answer ends quiet (after connect or a fault)
        self._pending: tuple[bytes, float, float] | None = None  # (answer, stamp, read end)
        # how long the line must stay quiet after an answer before it is accepted
        self._fixed_tail_guard = tail_guard_s
        self.tail_guard_s = 0.0 if tail_guard_s is None else float(tail_guard_s)
        self._pieces_seen = False  # an answer came in pieces (at connect or since)
        # the finger's median round trip (at connect, then over the last answers); inf:
        # not known yet, so an answer that overran its slot is taken as the finger's pace
        self._round_trip_s = math.inf
        self.link: LinkReport | None = None  # what connect() found; None before

    # -- life cycle (Device) -------------------------------------------------------
    @property
    def device_name(self) -> str:
        return f"SUNTouch {self.port}"

    @property
    def is_connected(self) -> bool:
        return self._thread is not None

    def _open(self) -> None:
        """Open the port, check the link, start the reader thread and a first bias."""
        try:
            ser, low_latency = self._open_serial()
        except _LINK_ERRORS as exc:
            raise ConnectionError(f"cannot open SUNTouch port {self.port}: {exc}") from exc
        try:
            self.link = self._check_link(ser, *low_latency)
        except BaseException:
            with contextlib.suppress(Exception):
                ser.close()
            raise
        for warning in self.link.warnings:
            log.warning(warning)
        self._serial = ser
        self._connected_at = self._clock.now()
        self._down_since = None
        self._stop.clear()
        self.request_bias()
        self._thread = threading.Thread(target=self._run, name=f"suntouch:{self.port}", daemon=True)
        self._thread.start()

    def _close(self) -> None:
        """Stop the reader thread and close the port."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_serial()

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
            TactileFrame(
                timestamp=float(ts[k]),
                volts=volts[k],
                deformation_m=deformation[k],
                raw_volts=raw[k],
            )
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

    def compute_bias(self, timeout_s: float | None = None) -> None:
        """Estimate a new bias and wait for it; TimeoutError after ``timeout_s``.

        ``None`` waits the derived ``bias_timeout_s`` (three times what the bias takes at
        the measured round trip, within its bounds).
        """
        self.require_connected("compute_bias")
        self.request_bias()
        self.wait_bias(timeout_s)

    def wait_bias(self, timeout_s: float | None = None) -> None:
        """Wait until every requested bias is ready (e.g. the one ``connect()`` starts)."""
        timeout = self.bias_timeout_s if timeout_s is None else float(timeout_s)
        with self._bias_cv:
            target = self._bias_requested
            ok = self._bias_cv.wait_for(lambda: self._bias_completed >= target, timeout)
        if not ok:
            s = self.stats()
            raise TimeoutError(
                f"SUNTouch {self.port}: bias not ready after {timeout} s "
                f"({s.frames} frames, {s.rate_hz:.0f} frames/s, {s.timeouts} timeouts, "
                f"down={self._down_since is not None})"
            )

    @property
    def bias(self) -> np.ndarray | None:
        with self._lock:
            return None if self._chain.bias is None else self._chain.bias.copy()

    @property
    def bias_noise_v(self) -> np.ndarray | None:
        """Per-taxel standard deviation (V) of the samples of the last bias estimate."""
        with self._lock:
            noise = self._chain.bias_estimator.noise_v
            return None if noise is None else noise.copy()

    def stats(self) -> SUNTouchStats:
        """A snapshot of the reader's counters."""
        with self._lock:
            return dataclasses.replace(self._stats)

    # -- connect-time link check ----------------------------------------------------
    def _open_serial(self) -> tuple[serial.Serial, tuple[bool, str]]:
        ser = serial.Serial()
        ser.port = self.port
        ser.baudrate = self.baudrate
        ser.timeout = self.frame_timeout_s
        # pyserial raises a write timeout when the thread was merely descheduled past it,
        # so the poll byte gets a generous one (a full output buffer: a hung device)
        ser.write_timeout = max(_WRITE_TIMEOUT_S, 10 * self.frame_timeout_bounds_s[1])
        ser.open()
        result = (False, "not requested")
        if self.low_latency:
            result = linkcheck.request_low_latency(ser)
        ser.reset_input_buffer()
        return ser, result

    def _check_link(self, ser: serial.Serial, low_latency: bool, detail: str) -> LinkReport:
        timer = linkcheck.ftdi_latency_timer_ms(self.port)
        bias_samples = self._chain.bias_estimator.discard + self._chain.bias_estimator.average
        answer, rtts = self.frame_bytes, np.full(1, np.nan)
        if self.check_link:
            answers, pieces = [], 1
            for _ in range(_SHAPE_PROBES):  # until two answers agree (a loaded host may cut one)
                n, _t, _gap, k = linkcheck.probe_answer(ser, self.probe_quiet_s)
                answers.append(n)
                if n == self.frame_bytes:
                    pieces = max(pieces, k)
                if n and answers.count(n) >= 2:
                    break
            got = [n for n in answers if n]
            if not got:
                raise ConnectionError(
                    f"SUNTouch {self.port}: no answer to {len(answers)} polls at "
                    f"{self.baudrate} baud (tactile.baud; wired fingers run at 1000000): "
                    "is the finger powered and on this port?"
                )
            answer, hits = collections.Counter(got).most_common(1)[0]
            if hits < 2:
                raise linkcheck.FrameShapeError(
                    f"SUNTouch {self.port}: the answers to {len(answers)} polls vary "
                    f"({', '.join(map(str, answers))} bytes; tactile.rows / tactile.cols = "
                    f"{self.rows} x {self.cols} needs {self.frame_bytes}): check tactile.baud "
                    "and the cable"
                )
            if answer != self.frame_bytes:
                raise linkcheck.shape_error(self.port, self.rows, self.cols, answer)
            rtts, split = linkcheck.measure_round_trip(
                ser, self.frame_bytes, _LATENCY_PROBES, self.frame_timeout_bounds_s[1]
            )
            if split:
                pieces = max(pieces, 2)
            rtts = rtts[np.isfinite(rtts)]
            if len(rtts) == 0:
                raise ConnectionError(
                    f"SUNTouch {self.port}: no whole frame within "
                    f"{self.frame_timeout_bounds_s[1]} s (tactile.frame_timeout_bounds_s)"
                )
        rtt = float(np.median(rtts)) if self.check_link else float("nan")
        p95 = float(np.percentile(rtts, 95)) if self.check_link else float("nan")
        p25 = float(np.percentile(rtts, 25)) if self.check_link else float("nan")
        frame_t, bias_t = self.frame_timeout_s, self.bias_timeout_s
        if self.check_link:
            frame_t, bias_t = linkcheck.derive_timeouts(
                p95,
                self.period_s if self.pacing == "schedule" else 0.0,
                bias_samples,
                self.frame_timeout_bounds_s,
                self.bias_timeout_bounds_s,
            )
        if self._fixed_frame_timeout is not None:
            frame_t = float(self._fixed_frame_timeout)
        if self._fixed_bias_timeout is not None:
            bias_t = float(self._fixed_bias_timeout)
        self.frame_timeout_s, self.bias_timeout_s = frame_t, bias_t
        if self.check_link and pieces > 1:
            self._guard_pieces(rtt)
        ser.timeout = frame_t
        self._round_trip_s = rtt if math.isfinite(rtt) else math.inf
        warnings = []
        if self.check_link and p25 > self.slow_round_trip_s:  # judged on the adapter's floor
            warnings.append(linkcheck.slow_link_warning(self.port, p25, detail, timer))
        return LinkReport(
            self.port,
            self.frame_bytes,
            answer,
            low_latency,
            detail,
            timer,
            rtt,
            p95,
            p25,
            frame_t,
            bias_t,
            self.tail_guard_s,
            tuple(warnings),
        )

    # -- reader thread ------------------------------------------------------------
    def _close_serial(self) -> None:
        ser, self._serial = self._serial, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def _run(self) -> None:
        tighten_timer_slack()  # sleeps and read deadlines of this thread wake on time
        next_t = time.perf_counter()
        self._rate_t0, self._rate_n0 = next_t, 0
        while not self._stop.is_set():
            t_poll = time.perf_counter()
            whole = False
            try:
                if self._serial is None:
                    if not self._reopen():
                        continue
                    next_t = t_poll = time.perf_counter()
                whole = self._poll_once(self._serial)
            except _LINK_ERRORS as exc:
                self._link_down(f"{type(exc).__name__}: {exc}")
                with self._lock:
                    self._stats.rate_hz = 0.0
                continue
            except Exception as exc:  # never let anything escape the reader
                with self._lock:
                    self._stats.errors += 1
                    self._stats.last_error = f"{type(exc).__name__}: {exc}"
            now = time.perf_counter()
            self._update_rate(now)
            if self.pacing == "on-answer":
                continue
            next_t = self._next_slot(next_t, now, now - t_poll, whole)
            delay = next_t - now
            if delay > 0:
                time.sleep(delay)

    def _next_slot(self, next_t: float, now: float, took_s: float, whole: bool) -> float:
        """The schedule's next poll time after a poll that took ``took_s``."""
        period = self.period_s
        next_t += period
        behind = now - next_t
        if took_s > period and behind > 0:
            if whole and self._round_trip_s < period and behind <= _CATCH_UP_PERIODS * period:
                # the finger answers within a slot (its median round trip): this poll was
                # late through the host (the reader descheduled), so catch up
                return next_t
            # the poll itself overran its slot: poll again at once, re-anchored; a whole
            # answer means the finger set the pace (not lost), a failed one is counted
            missed = int(behind / period)
            if whole:
                with self._lock:
                    self._stats.finger_limited += missed
            return next_t + missed * period
        if behind > _CATCH_UP_PERIODS * period:
            # the loop itself fell too far behind to catch up with back-to-back polls
            missed = int(behind / period)
            with self._lock:
                self._stats.skipped_polls += missed
            return next_t + missed * period
        return next_t

    def _poll_once(self, ser: serial.Serial) -> bool:
        """One poll; True when a whole answer came (held until the line is seen quiet)."""
        held = self._check_line(ser)
        if held is not None:
            # (before the poll, not while the finger answers it: an emulator in this
            # process needs the interpreter to answer, and a reader descheduled while
            # processing would hold it)
            self._commit(*held)
        if self._bias_requested > self._bias_completed and not self._chain.bias_running:
            self._chain.request_bias()
            self._bias_started = self._bias_requested
            self._bias_t0 = time.perf_counter()
        try:
            ser.write(POLL)
        except serial.SerialTimeoutException:
            self._stats.timeouts += 1  # the device does not take our bytes: not an unplug
            ser.reset_output_buffer()
            self._resync = True
            return False
        t0 = time.perf_counter()
        self._stats.polls += 1
        payload, pieces = read_by(ser, self.frame_bytes, t0 + self.frame_timeout_s)
        if len(payload) < self.frame_bytes:
            self._stats.timeouts += 1
            if payload:
                self._stats.partial_frames += 1
            self._drain(ser)
            self._resync = True
            return False
        round_trip = time.perf_counter() - t0
        extra = ser.in_waiting
        if extra:
            if extra % self.frame_bytes:
                self._garbled(ser, extra)
                return False
            # whole frames queued behind: the late answer to a timed-out poll came first;
            # the newest answer is the last frame on the line
            payload = ser.read(extra)[-self.frame_bytes :]
            self._stats.stray_flushes += 1
            self._stats.stray_bytes += extra
        if self._resync:
            # after a fault the count may have started inside an earlier answer: the
            # answer is one poll's only if the line stays quiet for a deadline after it
            late = ser.read(1)
            if late:
                self._garbled(ser, 1 + ser.in_waiting)
                self._drain(ser)
                return False
            self._resync = False
            self._stats.resyncs += 1
        self._round_trips.append(round_trip)
        if pieces > 1:
            self._stats.split_answers += 1
            if not self._pieces_seen:
                # (this answer's round trip spans its gaps; a loaded host only lengthens it)
                median = float(np.median(np.fromiter(self._round_trips, float)))
                self._guard_pieces(max(round_trip, median))
                log.warning(
                    "SUNTouch %s: an answer came in pieces; the line must now stay quiet "
                    "%.2f ms after each answer (tail guard)",
                    self.port,
                    1e3 * self.tail_guard_s,
                )
        # held until the line is seen quiet after it (_check_line, before the next poll)
        self._pending = (payload, self._clock.now(), time.perf_counter())
        return True

    def _guard_pieces(self, round_trip_s: float) -> None:
        """Answers come in pieces: hold each one until the line stays quiet a round trip.

        A count that started one piece early is followed by the rest within one gap
        between pieces, which is shorter than a round trip (the gaps a loaded host sees
        are unreliable both ways; the median round trip is not).
        """
        self._pieces_seen = True
        if self._fixed_tail_guard is None:  # (a fixed guard stays as it was given)
            self.tail_guard_s = min(round_trip_s + 0.0002, self.frame_timeout_s)

    def _check_line(self, ser: serial.Serial) -> tuple[bytes, float] | None:
        """Before a poll: the held answer if nothing followed it for ``tail_guard_s``.

        Bytes on the line drop the held answer (a tail: its count started inside an
        earlier answer) or, with none held, are strays; either way they are flushed.
        """
        held, self._pending = self._pending, None
        if held is not None:
            wait = held[2] + self.tail_guard_s - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        waiting = ser.in_waiting
        if not waiting:
            return None if held is None else (held[0], held[1])
        if held is not None:
            self._garbled(ser, waiting)
            return None
        ser.reset_input_buffer()
        self._stats.stray_flushes += 1
        self._stats.stray_bytes += waiting
        self._resync = True
        return None

    def _commit(self, payload: bytes, t: float) -> None:
        counts = (np.frombuffer(payload, dtype="<u2") & COUNT_MASK).reshape(self.rows, self.cols)
        raw = counts * VOLTS_PER_COUNT
        chain = self._chain
        with self._lock:
            outcome = chain.process(raw)
            if not outcome.accepted:
                self._stats.glitches += 1
                return
            self._stats.frames += 1
            if outcome.bias_updated:
                self._bias_completed = self._bias_started
                self._stats.last_bias_s = time.perf_counter() - self._bias_t0
                noise = chain.bias_estimator.noise_v
                self._stats.bias_noise_v = float(np.max(noise)) if noise is not None else 0.0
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

    def _garbled(self, ser: serial.Serial, extra: int) -> None:
        self._stats.garbage += 1
        self._stats.stray_bytes += extra
        ser.reset_input_buffer()
        self._resync = True

    def _drain(self, ser: serial.Serial) -> None:
        """After a short read: read until the line is quiet for one frame deadline."""
        for _ in range(8):  # a babbling line is a fault for the next polls to count
            late = ser.read(4096)
            if not late:
                return
            self._stats.stray_bytes += len(late)

    def _update_rate(self, now: float) -> None:
        if now - self._rate_t0 >= 0.5:
            rtts = np.fromiter(self._round_trips, float) if self._round_trips else None
            with self._lock:
                self._stats.rate_hz = (self._stats.frames - self._rate_n0) / (now - self._rate_t0)
                if rtts is not None:
                    self._stats.round_trip_s = self._round_trip_s = float(np.median(rtts))
                    self._stats.round_trip_p95_s = float(np.percentile(rtts, 95))
            self._rate_t0, self._rate_n0 = now, self._stats.frames

    def _link_down(self, reason: str) -> None:
        self._pending = None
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
            ser, _ = self._open_serial()
        except _LINK_ERRORS as exc:
            with self._lock:
                self._down_reason = f"reopening: {type(exc).__name__}: {exc}"
            self._backoff = min(2.0 * self._backoff, self._backoff_max)
            return False
        ser.timeout = self.frame_timeout_s
        self._serial = ser
        self._resync = True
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
