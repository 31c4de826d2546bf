"""A SUNTouch finger behind a USB serial adapter, on a pseudo-terminal.

Written from the laboratory's public host driver (marcocostanzo/tactile_sensor_ros,
``read_tactile_serial_node.cpp``; its ROS 2 port Vanvitelli-Robotics/uclv_tactile_sensor)
and what USB serial adapters do, not from this project's driver:

* the host writes ``a``; the finger answers with ``rows * cols * 2`` bytes, no header,
  checksum or terminator (:mod:`robot.suntouch.protocol`). The public driver's finger is
  5 x 5 (50 bytes, its default ``rows``/``cols``), the paper's and the ROS 2 port's default
  is 6 x 2 (24 bytes); :data:`robot.suntouch.link.FINGER_VARIANTS` lists the variants.
* a poll arriving while the finger is still answering the previous one waits in its
  UART: answers go out one after the other (the finger's own rate is ``1 /
  answer_latency_s`` at most). Its README: "to use the wired finger at full speed
  (500Hz) you need ... setserial" — the adapter, not the finger, is the usual limit.
* the bytes take ``10 / baud`` s each on the wire (8N1).
* an FTDI adapter holds received bytes in its chip until its *latency timer* expires
  (16 ms by default; 1 ms once the host's ``ASYNC_LOW_LATENCY`` request —
  ``setserial DEV low_latency`` or pyserial's ``set_low_latency_mode(True)`` — took
  effect) or until a 62-byte USB packet is full (``latency_timer_s``). A pty refuses
  that request (``ENOTTY``), so the emulator plays both states by configuration.
* other adapters (CDC-ACM, CH340) forward the answer in pieces as they arrive
  (``chunk_bytes``, ``chunk_gap_s``); a busy finger answers late by a varying amount
  (``jitter_s``, uniform in ``[0, jitter_s]`` on top of ``answer_latency_s``).

:data:`TIMING_MODES` names the combinations the tests and ``bench/bench_tactile.py`` run.

The map comes from a *source*: a scripted sequence of ``(rows, cols)`` volt maps (one
per poll, cycling or holding the last) or a callable returning the volts now. The
driver opens :attr:`path`, a symlink that always points at the current pty slave, so
after :meth:`disconnect` + :meth:`reconnect` (a re-enumerated adapter) the driver finds
the device again by the same path.

Faults: :meth:`inject_garbage`, :meth:`short_frame`, :meth:`delay` (a late answer),
:meth:`stall` (no answers), :meth:`disconnect`, :meth:`reconnect`.

Decoding across driver revisions (``docs/suntouch.md``): the finger sends ``low byte,
high nibble`` per taxel in every version. The earlier stored revision of the public
driver decodes ``b[2i] + (b[2i+1] & 0x0F) * 255``, the later one (the issue's 2023
revision, which also runs ``setserial low_latency``) and the ROS 2 port ``* 256``; the
older formula reads up to 15 counts (12 mV) low. The emulator encodes what the finger
sends; the project decodes with ``* 256`` (the exact 12-bit count).
"""

from __future__ import annotations

import collections
import contextlib
import heapq
import math
import os
import select
import shutil
import tempfile
import threading
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from robot.suntouch.protocol import POLL, encode_counts, frame_size, volts_to_counts
from robot.timer_slack import tighten_timer_slack

MapSource = Sequence[np.ndarray] | Callable[[], np.ndarray]
REST_VOLTS = 2.5  # a pad in the air reads around here
USB_PACKET_PAYLOAD = 62  # an FTDI full-speed packet: 64 bytes less 2 status bytes


@dataclass(frozen=True)
class EmulatorTiming:
    """How the finger and its adapter deliver an answer (all seconds)."""

    answer_latency_s: float = 0.0  # poll in -> first answer byte out of the finger
    jitter_s: float = 0.0  # extra latency, uniform in [0, jitter_s]
    baud: int | None = None  # time on the wire 10 / baud per byte; None: none
    chunk_bytes: int | None = None  # the adapter forwards pieces of this many bytes
    chunk_gap_s: float = 0.0  # ... this far apart
    latency_timer_s: float | None = None  # FTDI latency timer; None: forwards at once

    def __post_init__(self) -> None:
        for name in ("answer_latency_s", "jitter_s", "chunk_gap_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ValueError(f"EmulatorTiming.{name} must be in [0, 1] s, got {v}")
        if self.baud is not None and self.baud < 300:
            raise ValueError(f"EmulatorTiming.baud must be >= 300, got {self.baud}")
        if self.chunk_bytes is not None and self.chunk_bytes < 1:
            raise ValueError(f"EmulatorTiming.chunk_bytes must be >= 1, got {self.chunk_bytes}")
        lt = self.latency_timer_s
        if lt is not None and not (math.isfinite(lt) and 0.001 <= lt <= 0.255):
            raise ValueError(f"EmulatorTiming.latency_timer_s must be in [0.001, 0.255], got {lt}")


TIMING_MODES: dict[str, EmulatorTiming] = {
    # answers at once in one write (the old emulator; unit tests of the protocol)
    "instant": EmulatorTiming(),
    # low latency in effect on an adapter that forwards each answer as it comes
    "low-latency": EmulatorTiming(answer_latency_s=0.0002, baud=1_000_000),
    # an FTDI adapter with ASYNC_LOW_LATENCY in effect: its latency timer at 1 ms
    "ftdi-1ms": EmulatorTiming(answer_latency_s=0.0002, baud=1_000_000, latency_timer_s=0.001),
    # the same adapter when the low-latency request failed: the 16 ms default timer
    "ftdi-16ms": EmulatorTiming(answer_latency_s=0.0002, baud=1_000_000, latency_timer_s=0.016),
    # an adapter forwarding 8-byte pieces 0.5 ms apart
    "chunked": EmulatorTiming(
        answer_latency_s=0.0002, baud=1_000_000, chunk_bytes=8, chunk_gap_s=0.0005
    ),
    # a finger whose scan takes 0.5-2 ms (its own rate ~ 800 Hz on average)
    "jittered": EmulatorTiming(answer_latency_s=0.0005, jitter_s=0.0015, baud=1_000_000),
    # the wired finger at its own "full speed (500Hz)"
    "finger-500hz": EmulatorTiming(answer_latency_s=0.00175, baud=1_000_000),
}


def timing_mode(name: str, **overrides: Any) -> EmulatorTiming:
    """A named :data:`TIMING_MODES` entry, optionally with some fields changed."""
    if name not in TIMING_MODES:
        raise ValueError(f"unknown emulator timing mode {name!r}; one of {sorted(TIMING_MODES)}")
    return replace(TIMING_MODES[name], **overrides)


class SUNTouchEmulator:
    """Serves the SUNTouch polling protocol on a pty from a map source; see the module doc."""

    def __init__(
        self,
        rows: int = 6,
        cols: int = 2,
        source: MapSource | None = None,
        loop: bool = True,
        upper_nibble_noise: bool = True,
        history: int = 4096,
        seed: int = 0,
        timing: EmulatorTiming | str = "instant",
    ) -> None:
        self.rows, self.cols = int(rows), int(cols)
        self.frame_bytes = frame_size(self.rows, self.cols)
        self.loop = loop
        self.upper_nibble_noise = upper_nibble_noise
        self.timing = timing_mode(timing) if isinstance(timing, str) else timing
        self._rng = np.random.default_rng(seed)
        rest = [np.full((rows, cols), REST_VOLTS)]
        self._source: MapSource = source if source is not None else rest
        self._check_source(self._source)
        self._script_index = 0
        self._history: collections.deque[np.ndarray] = collections.deque(maxlen=history)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._dir: str | None = None
        self.device = ""  # the current pty slave (/dev/pts/N)
        self._garbage = 0
        self._short: int | None = None
        self._stall_until = 0.0
        self._hold_until = 0.0  # delay(): no answer byte leaves before this
        self._busy_until = 0.0  # the finger is sending the previous answer until then
        self._outbox: list[tuple[float, int, bytes]] = []  # (due, seq, bytes), a heap
        self._seq = 0
        self._chip = bytearray()  # bytes held in the adapter's chip (latency-timer mode)
        self._chip_tick = 0.0  # when the latency timer next expires with bytes in the chip
        self._t0 = time.perf_counter()
        self.polls = 0
        self.frames_sent = 0
        self.ignored_polls = 0  # polls dropped while stalled
        self.writes = 0  # os.write calls towards the host (pieces of answers)
        self.errors = 0
        self.last_error = ""

    # -- life cycle ---------------------------------------------------------------
    @property
    def path(self) -> str:
        """The stable device path the driver opens."""
        if self._dir is None:
            raise RuntimeError("SUNTouchEmulator not started: call start() first")
        return os.path.join(self._dir, "ttySUNTouch")

    def start(self) -> str:
        """Create the pty and the answering thread; returns :attr:`path`."""
        if self._thread is not None:
            return self.path
        self._dir = tempfile.mkdtemp(prefix="suntouch-")
        self._open_pty()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="suntouch-emulator", daemon=True)
        self._thread.start()
        return self.path

    def stop(self) -> None:
        """Stop answering, close the pty and remove the temp folder (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        with self._lock:
            self._close_pty()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

    def __enter__(self) -> SUNTouchEmulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- map source ---------------------------------------------------------------
    def set_source(self, source: MapSource, loop: bool | None = None) -> None:
        """Replace the map source; a scripted sequence restarts at its first map."""
        self._check_source(source)
        with self._lock:
            self._source = source
            self._script_index = 0
            if loop is not None:
                self.loop = loop

    def sent_counts(self) -> list[np.ndarray]:
        """Counts of the complete frames sent, oldest first (bounded history)."""
        with self._lock:
            return list(self._history)

    # -- faults -------------------------------------------------------------------
    def inject_garbage(self, n: int) -> None:
        """Prefix the next answer with ``n`` random bytes."""
        with self._lock:
            self._garbage += int(n)

    def short_frame(self, n_bytes: int | None = None) -> None:
        """Send only ``n_bytes`` (default half a frame) of the next answer."""
        n = self.frame_bytes // 2 if n_bytes is None else int(n_bytes)
        if not 0 <= n < self.frame_bytes:
            raise ValueError(f"short_frame n_bytes must be in [0, {self.frame_bytes}), got {n}")
        with self._lock:
            self._short = n

    def delay(self, seconds: float) -> None:
        """Hiccup: no answer byte leaves for ``seconds``; polls meanwhile are answered after."""
        with self._lock:
            self._hold_until = time.perf_counter() + float(seconds)

    def stall(self, seconds: float) -> None:
        """Ignore every poll for ``seconds`` (a hung sensor)."""
        with self._lock:
            self._stall_until = time.perf_counter() + float(seconds)

    def disconnect(self) -> None:
        """Unplug: close the pty (the driver's reads fail) and remove the device path."""
        with self._lock:
            self._close_pty()

    def reconnect(self) -> None:
        """Plug back in: a new pty, the device path re-pointed to it."""
        with self._lock:
            if self._master is None:
                self._open_pty()

    @property
    def connected(self) -> bool:
        return self._master is not None

    # -- internals ----------------------------------------------------------------
    def _check_source(self, source: MapSource) -> None:
        if callable(source):
            return
        if len(source) == 0:
            raise ValueError("SUNTouchEmulator scripted source needs at least one map")
        for k, m in enumerate(source):
            if np.shape(m) != (self.rows, self.cols):
                raise ValueError(
                    f"SUNTouchEmulator scripted map {k} has shape {np.shape(m)}, "
                    f"expected {(self.rows, self.cols)}"
                )

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        self._master, self._slave = master, slave
        self.device = os.ttyname(slave)
        link = self.path
        tmp = link + ".new"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(self.device, tmp)
        os.replace(tmp, link)
        self._outbox.clear()  # a re-plugged adapter starts empty
        self._chip.clear()

    def _close_pty(self) -> None:
        if self._dir is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None

    def _next_map(self) -> np.ndarray:
        src = self._source
        if callable(src):
            return np.asarray(src(), dtype=np.float64)
        i = self._script_index
        self._script_index += 1
        i = i % len(src) if self.loop else min(i, len(src) - 1)
        return np.asarray(src[i], dtype=np.float64)

    def _answer_bytes(self) -> bytes | None:
        """The bytes the finger sends for one poll (None: stalled)."""
        self.polls += 1
        if time.perf_counter() < self._stall_until:
            self.ignored_polls += 1
            return None
        counts = volts_to_counts(self._next_map())
        if counts.shape != (self.rows, self.cols):
            raise ValueError(
                f"map source gave shape {counts.shape}, expected {(self.rows, self.cols)}"
            )
        nibbles = self._rng.integers(0, 16, counts.shape) if self.upper_nibble_noise else None
        out = encode_counts(counts, nibbles)
        if self._short is not None:
            out, self._short = out[: self._short], None
        else:
            self._history.append(counts)
            self.frames_sent += 1
        if self._garbage:
            out = self._rng.integers(0, 256, self._garbage, dtype=np.uint8).tobytes() + out
            self._garbage = 0
        return out

    def _schedule(self, out: bytes, t_poll: float) -> None:
        """Queue one answer's pieces at the times the finger puts them on the wire."""
        tm = self.timing
        latency = tm.answer_latency_s
        if tm.jitter_s:
            latency += float(self._rng.uniform(0.0, tm.jitter_s))
        start = max(t_poll, self._busy_until) + latency
        byte_s = 10.0 / tm.baud if tm.baud else 0.0
        step = tm.chunk_bytes or len(out) or 1
        t = start
        for k in range(0, len(out), step):
            piece = out[k : k + step]
            t += len(piece) * byte_s + (tm.chunk_gap_s if k else 0.0)
            self._push(max(t, self._hold_until), piece)
        self._busy_until = t

    def _push(self, due: float, piece: bytes) -> None:
        self._seq += 1
        heapq.heappush(self._outbox, (due, self._seq, piece))

    def _next_tick(self, now: float) -> float:
        lt = self.timing.latency_timer_s
        assert lt is not None
        return self._t0 + (math.floor((now - self._t0) / lt) + 1) * lt

    def _deliver(self, fd: int, now: float) -> float:
        """Write what is due; returns when something is due next (inf: nothing queued)."""
        lt = self.timing.latency_timer_s
        while self._outbox and self._outbox[0][0] <= now:
            _, _, piece = heapq.heappop(self._outbox)
            if lt is None:
                os.write(fd, piece)
                self.writes += 1
                continue
            if not self._chip:  # the chip sends what it holds at the timer's next expiry
                self._chip_tick = self._next_tick(now)
            self._chip += piece  # reached the adapter's chip; a full packet goes at once
            while len(self._chip) >= USB_PACKET_PAYLOAD:
                os.write(fd, bytes(self._chip[:USB_PACKET_PAYLOAD]))
                del self._chip[:USB_PACKET_PAYLOAD]
                self.writes += 1
        next_due = self._outbox[0][0] if self._outbox else math.inf
        if lt is not None and self._chip:
            tick = self._chip_tick
            if tick <= now:  # the latency timer expired: the chip sends what it holds
                os.write(fd, bytes(self._chip))
                self._chip.clear()
                self.writes += 1
            else:
                next_due = min(next_due, tick)
        return next_due

    def _run(self) -> None:
        # the modelled latencies are fractions of a millisecond: wake on time for them,
        # not up to the default 50 us timer slack late
        tighten_timer_slack()
        poll = POLL[0]
        while not self._stop.is_set():
            fd = self._master
            if fd is None:
                self._stop.wait(0.005)
                continue
            with self._lock:
                try:
                    next_due = self._deliver(fd, time.perf_counter())
                except OSError:
                    next_due = math.inf  # closed under us by disconnect()
            wait = min(0.02, max(0.0, next_due - time.perf_counter()))
            try:
                ready, _, _ = select.select([fd], [], [], wait)
            except (OSError, ValueError):
                continue  # closed under us by disconnect()
            if not ready:
                continue
            with self._lock:
                if self._master != fd:
                    continue
                try:
                    data = os.read(fd, 4096)
                    now = time.perf_counter()
                    for _ in range(data.count(poll)):
                        out = self._answer_bytes()
                        if out:
                            self._schedule(out, now)
                except Exception as exc:  # a bad source must not kill the emulator
                    self.errors += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"


def contact_source(
    contact_model: Any, pad_pose_source: Callable[[], np.ndarray], seed: int = 0
) -> Callable[[], np.ndarray]:
    """A map source serving the contact model's noisy volts at the current pad pose.

    ``contact_model`` is a :class:`robot.sim.contact.ContactModel` (anything with
    ``deformation(world_T_pad)`` and ``volts(deformation, rng)``).
    """
    rng = np.random.default_rng([seed, 11])

    def source() -> np.ndarray:
        return contact_model.volts(contact_model.deformation(pad_pose_source()), rng)

    return source
