"""Touch-to-vision registration: correct the visual cloud by where the pad felt the cable.

The camera sees the cable through the hand-eye calibration (flange → camera);
the pad feels it through the flange → pad transform. A small rotation error of
the camera mount (0.3° at 0.4 m is 2 mm) shifts every visual point the same way,
while the pad, 8.5 cm from the flange, is off by much less. Where the pad felt
the cable right next to what the camera saw (the first touches past an
endpoint, the last ones before the endpoint a walk reached), the felt axis and
the visual curve should coincide; their offset *across* the curve measures the
camera error. :func:`estimate_planar_offset` solves for the in-plane translation
that best explains those across-curve offsets (least squares, outliers
dropped, ICP-style re-association), only along the directions the data
constrain: with all normals parallel (a straight cable) it corrects across the
cable only.

This is one of the ``default`` mode's ideas (``touch_registration``); the paper
merges the clouds as they are.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

ProbeGroup = tuple[np.ndarray, np.ndarray]
"""(visual curve piece (2, 3), felt point (1, 3)) of one registration probe."""


@dataclass(frozen=True)
class PlanarOffset:
    """The translation to add to the visual points (world, metres, in the plane)."""

    offset: np.ndarray  # (3,)
    used: int  # tactile points that constrained it
    rank: int  # 0: no correction, 1: across one direction only, 2: full in-plane
    rms_before_m: float  # RMS across-curve offset of the felt points, before the shift
    rms_after_m: float  # and after

    @property
    def applied(self) -> bool:
        return self.rank > 0


def _densify(polyline: np.ndarray, extend_m: float, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples along a polyline (extended straight past both ends) and their unit tangents."""
    p = np.asarray(polyline, dtype=float)
    if len(p) < 2:
        return np.zeros((0, 3)), np.zeros((0, 3))
    pts, tans = [], []
    for a, b in zip(p[:-1], p[1:], strict=True):
        d = b - a
        n = np.linalg.norm(d)
        if n < 1e-9:
            continue
        k = max(1, int(np.ceil(n / step_m)))
        s = np.linspace(0.0, 1.0, k, endpoint=False)[:, None]
        pts.append(a + s * d)
        tans.append(np.broadcast_to(d / n, (k, 3)))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3))
    pts.append(p[-1:])
    tans.append(tans[-1][-1:])
    samples, tangents = np.vstack(pts), np.vstack(tans)
    if extend_m > 0:
        k = max(1, int(np.ceil(extend_m / step_m)))
        s = np.linspace(step_m, extend_m, k)[:, None]
        head = samples[0] - s * tangents[0]
        tail = samples[-1] + s * tangents[-1]
        samples = np.vstack([head[::-1], samples, tail])
        tangents = np.vstack(
            [np.broadcast_to(tangents[0], (k, 3)), tangents, np.broadcast_to(tangents[-1], (k, 3))]
        )
    return samples, tangents


def _consensus(
    A: np.ndarray,
    r: np.ndarray,
    inlier_m: float,
    isotropy: float,
    min_points: int,
    min_points_2d: int,
) -> tuple[np.ndarray, int, int] | None:
    """The in-plane shift t most constraints agree on (|A t - r| < inlier_m), RANSAC over pairs.

    Every pair of non-parallel constraints gives a candidate (full 2-D
    shift); every single constraint a candidate along its own direction. The
    candidate with most inliers is refined by least squares on its inliers.
    Returns (t, rank, inliers) or None when fewer than ``min_points`` agree.
    """
    n = len(r)
    best: tuple[int, int, np.ndarray] | None = None  # (inliers, rank, t)
    for i in range(n):
        for j in range(i + 1, n):
            M = A[[i, j]]
            if abs(np.linalg.det(M)) < isotropy:
                continue
            t = np.linalg.solve(M, r[[i, j]])
            k = int((np.abs(A @ t - r) < inlier_m).sum())
            if k >= min_points_2d and (best is None or (k, 2) > best[:2]):
                best = (k, 2, t)
    if best is None:  # only one direction is constrained: correct along it
        for i in range(n):
            t = A[i] * r[i]
            k = int((np.abs(A @ t - r) < inlier_m).sum())
            if k >= min_points and (best is None or k > best[0]):
                best = (k, 1, t)
    if best is None:
        return None
    _, rank, t = best
    inl = np.abs(A @ t - r) < inlier_m
    if rank == 2:
        t = np.linalg.lstsq(A[inl], r[inl], rcond=None)[0]
    else:
        v = t / max(np.linalg.norm(t), 1e-12)
        t = v * float(np.mean(r[inl] / (A[inl] @ v)))
    return t, rank, int(inl.sum())


def estimate_planar_offset(
    groups: list[tuple[np.ndarray, np.ndarray]],
    normal: np.ndarray,
    *,
    extend_m: float = 0.015,
    max_distance_m: float = 0.006,
    inlier_m: float = 0.002,
    min_points: int = 2,
    iterations: int = 3,
    isotropy: float = 0.25,
    max_offset_m: float = 0.005,
    min_points_2d: int = 3,
    min_gain: float = 0.9,
) -> PlanarOffset:
    """The in-plane shift that moves the visual curves onto the felt points.

    ``groups`` pairs a visual polyline with the tactile points felt next to it
    (e.g. a segment and the first touches past its endpoint): a point is only
    ever compared with its own polyline, extended straight by ``extend_m``
    past its ends, so a touch near a crossing is not matched to the other
    strand. Points farther than ``max_distance_m`` from their polyline do not
    take part. With fewer than ``min_points`` left, or an estimate beyond
    ``max_offset_m`` (that is no calibration error), no correction is made
    (rank 0), and likewise when the shift does not bring the points closer
    (RMS across-curve offset after > ``min_gain`` × before). The shift is the one most
    across-curve offsets agree on within ``inlier_m`` (:func:`_consensus`): a
    full 2-D shift needs ``min_points_2d`` agreeing touches on curves at
    least ``asin(isotropy)`` apart in direction; otherwise only the
    constrained direction is corrected (rank 1).
    """
    z = np.asarray(normal, dtype=float)
    z = z / np.linalg.norm(z)
    zero = PlanarOffset(np.zeros(3), 0, 0, float("nan"), float("nan"))
    prepared = []
    for polyline, points in groups:
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        samples, tangents = _densify(np.asarray(polyline, dtype=float), extend_m, 0.0005)
        if len(pts) and len(samples):
            prepared.append((cKDTree(samples), samples, tangents, pts))
    if sum(len(g[3]) for g in prepared) < min_points:
        return zero
    e1 = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(z, e1)

    def associate(shift: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        rows: list[np.ndarray] = []
        res: list[np.ndarray] = []
        dist: list[np.ndarray] = []
        for tree, samples, tangents, pts in prepared:
            d, idx = tree.query(pts - shift)
            keep = d < max_distance_m
            if not keep.any():
                continue
            q, tan = samples[idx[keep]] + shift, tangents[idx[keep]]
            across = np.cross(z, tan)
            across /= np.linalg.norm(across, axis=1, keepdims=True)
            res.append(np.einsum("ij,ij->i", pts[keep] - q, across))
            rows.append(np.column_stack([across @ e1, across @ e2]))
            dist.append(d[keep])
        if not rows:
            return None
        return np.vstack(rows), np.concatenate(res), np.concatenate(dist)

    t = np.zeros(2)
    got = associate(np.zeros(3))
    if got is None or len(got[1]) < min_points:
        return zero
    rms_before = float(np.sqrt(np.mean(got[1] ** 2)))  # across the curves
    used = rank = 0
    for _ in range(iterations):
        A, r, _d = got
        fit = _consensus(A, r, inlier_m, isotropy, min_points, min_points_2d)
        if fit is None:
            return PlanarOffset(np.zeros(3), len(r), 0, rms_before, rms_before)
        t, rank, used = fit
        got = associate(t[0] * e1 + t[1] * e2)
        if got is None:
            return zero
        # residuals are measured from the shifted curve: add the shift back
        A_new, r_new, d_new = got
        got = (A_new, r_new + A_new @ t, d_new)
    offset = t[0] * e1 + t[1] * e2
    if np.linalg.norm(offset) > max_offset_m:
        return zero
    got = associate(offset)
    if got is None:
        return zero
    rms_after = float(np.sqrt(np.mean(got[1] ** 2)))
    if rms_after > min_gain * rms_before:
        return PlanarOffset(np.zeros(3), used, 0, rms_before, rms_before)
    return PlanarOffset(offset, used, rank, rms_before, rms_after)


def probe_groups(
    registration_pairs: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    half_length_m: float = 0.005,
) -> list[ProbeGroup]:
    """One (visual curve piece, felt point) group per registration probe.

    Each probe touched the seen cable just before an endpoint (``registration_pairs``:
    seen point, felt point, unit tangent there); the piece is the visual curve there,
    a straight ±``half_length_m`` along the tangent, so only the felt point's offset
    *across* the cable counts in :func:`estimate_planar_offset`.
    """
    groups = []
    for visual, felt, tangent in registration_pairs:
        v, t = np.asarray(visual, dtype=float), np.asarray(tangent, dtype=float)
        piece = np.vstack([v - half_length_m * t, v + half_length_m * t])
        groups.append((piece, np.asarray(felt, dtype=float).reshape(1, 3)))
    return groups


def across_offsets(groups: Sequence[ProbeGroup], normal: np.ndarray) -> list[float]:
    """Each group's felt point's signed offset across its visual piece (m; positive
    to the left of the piece's direction seen from ``normal``)."""
    z = np.asarray(normal, dtype=float)
    out = []
    for piece, felt in groups:
        d = (piece[1] - piece[0]) / np.linalg.norm(piece[1] - piece[0])
        out.append(float(np.cross(z, d) @ (felt[0] - piece.mean(axis=0))))
    return out
