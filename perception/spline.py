"""B-spline model of a cable (scipy ``splprep``), sampled every millimetre.

The parameter is the cumulative chord length of the ordered points (metres),
so a gap (a hidden part) counts with its true length, as in DLOFTBs. The
smoothing factor is chosen from the point noise, estimated from the second
differences of the ordered points. A :class:`Floor` (the support, and the
cable's radius above it) keeps the curve out of the support: a smoothing spline
overshoots where a cable lying on another drops to the support.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import splev, splprep


@dataclass(frozen=True)
class Floor:
    """The lowest a cable's axis can lie: ``height_m`` above the plane through ``point``
    with unit normal ``normal`` (the support, and the cable's radius)."""

    point: np.ndarray  # (3,) m
    normal: np.ndarray  # (3,) unit, up
    height_m: float

    def raise_to(self, points: np.ndarray) -> np.ndarray:
        """``points`` (N, 3) with those lower than the floor moved up onto it, along the
        normal; the others as they are."""
        pts = np.asarray(points, dtype=np.float64)
        below = self.height_m - (pts - self.point) @ self.normal
        return pts + np.outer(np.maximum(below, 0.0), self.normal)

    def to_dict(self) -> dict:
        return {
            "point": np.asarray(self.point).tolist(),
            "normal": np.asarray(self.normal).tolist(),
            "height_m": float(self.height_m),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Floor:
        """The floor :meth:`to_dict` wrote (``result.json``'s ``spline.floor``)."""
        return cls(
            np.asarray(d["point"], dtype=np.float64),
            np.asarray(d["normal"], dtype=np.float64),
            float(d["height_m"]),
        )


@dataclass(frozen=True)
class CableSpline:
    """A parametric B-spline ``(t, c, k)`` over the chord-length parameter (m), raised
    onto its ``floor`` (when it has one) wherever it would pass under it."""

    knots: np.ndarray  # (n_knots,)
    coefficients: np.ndarray  # (n_coefficients, 3)
    degree: int
    samples: np.ndarray  # (M, 3) at ~1 mm spacing along the curve
    smoothing: float
    u_range: tuple[float, float]
    floor: Floor | None = None

    def evaluate(self, u: np.ndarray) -> np.ndarray:
        """Points (len(u), 3) at parameters ``u`` (m of chord length)."""
        tck = (self.knots, list(self.coefficients.T), self.degree)
        pts = np.column_stack(splev(np.asarray(u, dtype=np.float64), tck))
        return pts if self.floor is None else self.floor.raise_to(pts)

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.samples, axis=0), axis=1).sum())

    def to_dict(self) -> dict:
        return {
            "knots": self.knots.tolist(),
            "coefficients": self.coefficients.tolist(),
            "degree": self.degree,
            "smoothing": self.smoothing,
            "u_range": list(self.u_range),
            **({"floor": self.floor.to_dict()} if self.floor is not None else {}),
        }


def estimate_noise(points: np.ndarray) -> float:
    """Robust standard deviation (m) of the noise of ordered points.

    For i.i.d. noise of variance σ² per point, the second difference
    ``p[i] - (p[i-1] + p[i+1]) / 2`` has variance 1.5 σ²; the median is used
    so that a few corners do not dominate.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[0] < 3:
        return 0.0
    r = pts[1:-1] - 0.5 * (pts[:-2] + pts[2:])
    return float(np.sqrt(np.median(np.sum(r * r, axis=1)) / 1.5))


def fit_bspline(
    points: np.ndarray,
    smoothing: float | None = None,
    degree: int = 3,
    sample_step_m: float = 0.001,
    floor: Floor | None = None,
) -> CableSpline:
    """Fit a B-spline through ordered points (N, 3) of one cable.

    ``smoothing`` is splprep's ``s``; by default ``N * σ²`` with σ from
    :func:`estimate_noise`. The degree drops to N - 1 for very few points.
    ``floor``: the curve (samples and :meth:`CableSpline.evaluate`) is raised onto it
    where it passes under it. Raises ``ValueError`` for fewer than 2 distinct points.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"fit_bspline: points must have shape (N, 3), got {pts.shape}")
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0]:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        pts = pts[keep]
    if pts.shape[0] < 2:
        raise ValueError(f"fit_bspline: need at least 2 distinct points, got {pts.shape[0]}")
    k = int(min(degree, pts.shape[0] - 1))
    u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    s = float(pts.shape[0] * estimate_noise(pts) ** 2) if smoothing is None else float(smoothing)
    tck, _ = splprep(list(pts.T), u=u, k=k, s=s)
    n = max(2, int(np.ceil(u[-1] / sample_step_m)) + 1)
    uu = np.linspace(u[0], u[-1], n)
    samples = np.column_stack(splev(uu, tck))
    if floor is not None:
        samples = floor.raise_to(samples)
    return CableSpline(
        np.asarray(tck[0]),
        np.column_stack(tck[1]),
        k,
        samples,
        s,
        (float(u[0]), float(u[-1])),
        floor,
    )
