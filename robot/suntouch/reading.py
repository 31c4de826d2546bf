"""Reading one answer off the serial line by a deadline, counting the pieces it came in.

pyserial's ``Serial.read(n)`` joins what arrives until ``n`` bytes or its timeout, and
restarts the timeout on every call; the driver needs two things it does not give: a
deadline fixed to the poll (the answer must be whole within the frame deadline *of the
poll*, however late the reader started reading), and whether the answer came in one
piece or several (an adapter that forwards answers in pieces needs the driver to wait
for quiet after each one: see ``SUNTouchDriver`` on the tail guard). The loop is
pyserial's own (``serialposix.Serial.read``: ``select`` on the descriptor, then one
``os.read`` of what is still missing), with the same error handling: a descriptor that
reports readiness but reads nothing is an unplugged device (``SerialException``).
"""

from __future__ import annotations

import errno
import os
import select
import time

import serial

_RETRY = (errno.EAGAIN, errno.EALREADY, errno.EWOULDBLOCK, errno.EINPROGRESS, errno.EINTR)


def read_by(ser: serial.Serial, size: int, deadline: float) -> tuple[bytes, int]:
    """Up to ``size`` bytes that arrive before ``deadline`` (``time.perf_counter``), and
    how many reads they took (the pieces the host saw; 0 when nothing came).

    Returns early, with fewer bytes, at the deadline; bytes already waiting are read even
    when the call comes after it. ``serial.SerialException`` when the
    port reads nothing after reporting data (the adapter was unplugged) or fails.
    """
    if not ser.is_open or ser.fd is None:
        raise serial.PortNotOpenError()
    fd = ser.fd
    got = bytearray()
    pieces = 0
    while len(got) < size:
        # what is on the line is read even when the reader comes late to it
        left = max(0.0, deadline - time.perf_counter())
        try:
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                break
            piece = os.read(fd, size - len(got))
        except OSError as exc:
            if exc.errno in _RETRY:
                continue
            raise serial.SerialException(f"read failed: {exc}") from exc
        if not piece:
            raise serial.SerialException(
                "device reports readiness to read but returned no data "
                "(device disconnected or multiple access on port?)"
            )
        got += piece
        pieces += 1
        if time.perf_counter() >= deadline:
            break
    return bytes(got), pieces
