"""Pixel listings of bool images, fast.

``np.nonzero`` on a 2-D array walks a multi-index and costs ~15 times more here
than ``np.flatnonzero`` on the same pixels; :func:`nonzero_rc` gives the very
same (rows, cols), in the same row-major order, from the flat indices.
"""

from __future__ import annotations

import numpy as np


def nonzero_rc(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the non-zero pixels of a 2-D array, row-major: ``np.nonzero``'s
    result, computed from the flat indices."""
    a = np.asarray(image)
    if a.ndim != 2:
        raise ValueError(f"nonzero_rc: image must be 2-D, got shape {a.shape}")
    flat = np.flatnonzero(a)
    rows = flat // a.shape[1]
    return rows, flat - rows * a.shape[1]
