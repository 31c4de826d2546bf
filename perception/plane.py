"""The support plane: RANSAC fit (open3d) and the geometry everything else needs.

A :class:`Plane` is a point on it and a unit normal ẑ oriented toward the
camera (up, away from the support), so signed heights of things lying on the
support are positive.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d


@dataclass(frozen=True)
class Plane:
    """A plane through ``point`` with unit ``normal`` (ẑ, toward the camera)."""

    point: np.ndarray  # (3,) m
    normal: np.ndarray  # (3,) unit
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Height of each point above the plane along ẑ (m), shape (N,)."""
        return (np.asarray(points, dtype=np.float64) - self.point) @ self.normal

    def project(self, points: np.ndarray, offset_m: float | np.ndarray = 0.0) -> np.ndarray:
        """Project points on the plane along ẑ, then lift them by ``offset_m`` (a scalar or
        one offset per point)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        h = self.signed_distance(pts)
        return pts - np.outer(h - offset_m, self.normal)

    def intersect_rays(
        self, origin: np.ndarray, directions: np.ndarray, offset_m: float | np.ndarray = 0.0
    ) -> np.ndarray:
        """Points where rays ``origin + t d`` meet the plane lifted by ``offset_m``
        (a scalar or one offset per ray).

        Rays parallel to the plane or meeting it behind the origin give NaN rows.
        """
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        o = np.asarray(origin, dtype=np.float64).reshape(3)
        denom = d @ self.normal
        num = (self.point - o) @ self.normal + np.asarray(offset_m, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / denom
        t = np.where((np.abs(denom) > 1e-12) & (t > 0), t, np.nan)
        return o + d * t[:, None]

    def transformed(self, a_T_b: np.ndarray) -> Plane:
        """The same plane expressed in frame a, given this plane in frame b."""
        R, p = a_T_b[:3, :3], a_T_b[:3, 3]
        return Plane(R @ self.point + p, R @ self.normal, self.inliers)


def orient_toward(plane: Plane, viewpoint: np.ndarray) -> Plane:
    """Flip the normal, if needed, so it points toward ``viewpoint``."""
    n = plane.normal
    if float((np.asarray(viewpoint, dtype=np.float64) - plane.point) @ n) < 0:
        n = -n
    return Plane(plane.point, n, plane.inliers)


def fit_plane(
    points: np.ndarray,
    distance_threshold_m: float = 0.003,
    ransac_n: int = 3,
    num_iterations: int = 500,
    viewpoint: np.ndarray | None = None,
    seed: int = 0,
    probability: float = 0.99999999,
) -> Plane:
    """Fit the dominant plane of ``points`` (N, 3) with open3d RANSAC.

    RANSAC stops early once ``probability`` is reached that one of its samples was all
    inliers (open3d's adaptive bound, from the best inlier ratio so far; the default is
    open3d's own), at most after ``num_iterations``.

    The inliers are refined by a least-squares fit (SVD). The normal is
    oriented toward ``viewpoint`` (the camera centre, in the points' frame);
    the origin is used when it is not given. ``inliers`` holds the indices of
    the RANSAC inliers into ``points``. Reproducible: the same points and
    ``seed`` give the same plane.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"fit_plane: points must have shape (N, 3), got {pts.shape}")
    finite = np.isfinite(pts)
    all_finite = bool(finite.all())  # the usual case: no row to drop, no copy
    idx_finite = np.arange(len(pts)) if all_finite else np.flatnonzero(finite.all(axis=1))
    if idx_finite.size < max(ransac_n, 3):
        raise ValueError(f"fit_plane: need at least 3 finite points, got {idx_finite.size}")
    o3d.utility.random.seed(seed)
    # the tensor cloud's segment_plane runs the legacy one on the same float64 points and
    # hands the inliers back as an int64 tensor: no list of Python ints to convert
    cloud = o3d.t.geometry.PointCloud(
        o3d.core.Tensor(
            np.ascontiguousarray(pts) if all_finite else pts[idx_finite],
            dtype=o3d.core.float64,
            device=o3d.core.Device("CPU:0"),
        )
    )
    # open3d's RANSAC runs its iterations on several threads and then is not reproducible
    # with a seed (two planes ~1e-5 apart, run to run); one thread is, and no slower here
    threads = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(1)
    try:
        _, inliers = cloud.segment_plane(
            distance_threshold=distance_threshold_m,
            ransac_n=ransac_n,
            num_iterations=num_iterations,
            probability=probability,
        )
    finally:
        o3d.utility.set_max_threads(threads)
    inl = inliers.numpy()
    sel = pts[inl] if all_finite else pts[idx_finite[inl]]
    centroid = sel.mean(axis=0)
    vt = _right_singular_vectors(sel - centroid)
    normal = vt[2] / np.linalg.norm(vt[2])
    plane = Plane(centroid, normal, idx_finite[inl])
    vp = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)
    return orient_toward(plane, vp)


# LAPACK's dgesdd (numpy's svd) takes a matrix with at least this many rows per column
# (MNTHR = 11 N / 6, 5 rows for 3 columns) through a QR factorisation first
_QR_FIRST_ROWS = 5


def _right_singular_vectors(a: np.ndarray) -> np.ndarray:
    """``np.linalg.svd(a, full_matrices=False)[2]`` of an (N, 3) array, the same numbers.

    For N >= 5 rows dgesdd factors ``a = QR`` (Householder, dgeqrf), takes the SVD of
    the 3 x 3 R and only multiplies Q into U afterwards: V comes from R alone. Here
    ``np.linalg.qr(a, mode="r")`` (the same dgeqrf) gives that R and its SVD the same V,
    without forming Q and U (N x 3 each: 32 k support points, 1.0 -> 0.35 ms). Fewer rows:
    the plain SVD, as dgesdd does them."""
    if a.shape[0] < _QR_FIRST_ROWS:
        return np.linalg.svd(a, full_matrices=False)[2]
    return np.linalg.svd(np.linalg.qr(a, mode="r"), full_matrices=False)[2]
