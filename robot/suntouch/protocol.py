"""The SUNTouch wire protocol: one poll byte, one fixed-size answer.

The host writes ``a`` (0x61); the sensor answers with exactly
``rows * cols * 2`` bytes, no header, checksum or terminator. Taxel ``k``
(row-major: ``k = row * cols + col``) occupies bytes ``2k`` and ``2k + 1``
as a little-endian 12-bit count, ``counts = b[2k] + (b[2k+1] & 0x0F) * 256``;
the upper nibble of the second byte is not data. ``volts = counts * 3.3 / 4096``.
"""

from __future__ import annotations

import numpy as np

POLL = b"a"
FULL_SCALE_V = 3.3
COUNTS = 4096
VOLTS_PER_COUNT = FULL_SCALE_V / COUNTS
COUNT_MASK = 0x0FFF


def frame_size(rows: int, cols: int) -> int:
    """Bytes in one answer of a ``rows`` x ``cols`` sensor."""
    if rows < 1 or cols < 1:
        raise ValueError(f"SUNTouch rows and cols must be >= 1, got {rows} x {cols}")
    return rows * cols * 2


def decode_counts(payload: bytes | bytearray | memoryview, rows: int, cols: int) -> np.ndarray:
    """Decode one answer into a ``(rows, cols)`` array of 12-bit counts (uint16)."""
    n = frame_size(rows, cols)
    if len(payload) != n:
        raise ValueError(
            f"SUNTouch frame must be {n} bytes for {rows} x {cols}, got {len(payload)}"
        )
    return (np.frombuffer(payload, dtype="<u2") & COUNT_MASK).reshape(rows, cols)


def counts_to_volts(counts: np.ndarray) -> np.ndarray:
    """Counts to volts (float64)."""
    return np.asarray(counts, dtype=np.float64) * VOLTS_PER_COUNT


def volts_to_counts(volts: np.ndarray) -> np.ndarray:
    """Volts to the nearest 12-bit count, clipped to ``[0, 4095]`` (uint16)."""
    v = np.asarray(volts, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise ValueError("SUNTouch volts must be finite")
    return np.clip(np.rint(v / VOLTS_PER_COUNT), 0, COUNTS - 1).astype(np.uint16)


def encode_counts(counts: np.ndarray, upper_nibbles: np.ndarray | None = None) -> bytes:
    """Encode counts as the sensor sends them (row-major, little-endian).

    ``upper_nibbles`` (same shape, values 0..15) fills the non-data upper nibble
    of each taxel's second byte, as a real sensor may; zero when omitted.
    """
    c = np.asarray(counts)
    if c.ndim != 2:
        raise ValueError(f"SUNTouch counts must be a (rows, cols) array, got shape {c.shape}")
    if np.any(c < 0) or np.any(c > COUNT_MASK):
        raise ValueError("SUNTouch counts must lie in [0, 4095]")
    words = c.astype("<u2").ravel()
    if upper_nibbles is not None:
        nib = np.asarray(upper_nibbles, dtype=np.uint16).ravel()
        if nib.shape != words.shape or np.any(nib > 15):
            raise ValueError("upper_nibbles must match counts' shape with values in 0..15")
        words = words | (nib << 12).astype("<u2")
    return words.astype("<u2").tobytes()
