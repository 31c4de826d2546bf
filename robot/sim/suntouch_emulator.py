"""A SUNTouch pad on a pseudo-terminal, for the real driver to talk to.

The emulator owns the pty master and answers every poll byte ``a`` at once
with ``rows * cols * 2`` bytes in the sensor's encoding (12-bit counts, random
upper nibbles as a real pad may send). The map comes from a *source*: a
scripted sequence of ``(rows, cols)`` volt maps (one per poll, cycling or
holding the last) or a callable returning the volts now, e.g.
``lambda: contact.volts(contact.deformation(pad_pose()), rng)``.

The driver opens :attr:`path`, a symlink in a private temp folder that always
points at the current pty slave, so after :meth:`disconnect` +
:meth:`reconnect` (a new pty, like a re-enumerated USB adapter) the driver
finds the device again by the same path.

Fault injection: :meth:`inject_garbage`, :meth:`short_frame`, :meth:`delay`
(a late answer), :meth:`stall` (no answers), :meth:`disconnect`, :meth:`reconnect`.
"""

from __future__ import annotations

import collections
import contextlib
import os
import select
import shutil
import tempfile
import threading
import time
import tty
from collections.abc import Callable, Sequence

import numpy as np

from robot.suntouch.protocol import POLL, encode_counts, frame_size, volts_to_counts

MapSource = Sequence[np.ndarray] | Callable[[], np.ndarray]
REST_VOLTS = 2.5  # a pad in the air reads around here


class SUNTouchEmulator:
    """Serves the SUNTouch polling protocol on a pty from a map source."""

    def __init__(
        self,
        rows: int = 6,
        cols: int = 2,
        source: MapSource | None = None,
        loop: bool = True,
        upper_nibble_noise: bool = True,
        history: int = 4096,
        seed: int = 0,
    ) -> None:
        self.rows, self.cols = int(rows), int(cols)
        self.frame_bytes = frame_size(self.rows, self.cols)
        self.loop = loop
        self.upper_nibble_noise = upper_nibble_noise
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
        self._delay = 0.0
        self.polls = 0
        self.frames_sent = 0
        self.ignored_polls = 0  # polls dropped while stalled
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
        """Hiccup: wait ``seconds`` before answering, then answer every poll queued meanwhile."""
        with self._lock:
            self._delay = float(seconds)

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

    def _answer(self, fd: int) -> None:
        self.polls += 1
        if time.perf_counter() < self._stall_until:
            self.ignored_polls += 1
            return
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
        os.write(fd, out)

    def _run(self) -> None:
        poll = POLL[0]
        while not self._stop.is_set():
            fd = self._master
            if fd is None:
                self._stop.wait(0.005)
                continue
            try:
                ready, _, _ = select.select([fd], [], [], 0.02)
            except (OSError, ValueError):
                continue  # closed under us by disconnect()
            if not ready:
                continue
            if self._delay:
                delay, self._delay = self._delay, 0.0
                self._stop.wait(delay)
            with self._lock:
                if self._master != fd:
                    continue
                try:
                    data = os.read(fd, 4096)
                    for _ in range(data.count(poll)):
                        self._answer(fd)
                except Exception as exc:  # a bad source must not kill the emulator
                    self.errors += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"


def contact_source(
    contact_model: object, pad_pose_source: Callable[[], np.ndarray], seed: int = 0
) -> Callable[[], np.ndarray]:
    """A map source serving the contact model's noisy volts at the current pad pose.

    ``contact_model`` is a :class:`robot.sim.contact.ContactModel` (anything with
    ``deformation(world_T_pad)`` and ``volts(deformation, rng)``).
    """
    rng = np.random.default_rng([seed, 11])

    def source() -> np.ndarray:
        return contact_model.volts(contact_model.deformation(pad_pose_source()), rng)

    return source
