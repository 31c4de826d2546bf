"""The pad mount (flange -> pad) from where a fixed point was felt: pure numpy/scipy.

* :func:`locate_peg` -- a small raised block standing on the support, found in a
  point cloud (world frame) as the one compact blob of points at the block's
  height over the plane; its top face's centroid. Only aims the pad.
* :func:`solve_pad_offset` -- the mount's in-plane offset from presses on one
  fixed point at several yaws (the industrial "TCP from a fixed point" method):
  press ``i`` is made at the told pad pose ``P_i`` (forward kinematics with the
  told mount) and the contact centroid ``c_i`` on the tactile map is where, in
  the true pad frame, the point was felt. With the true pad frame ``P_i`` moved
  by ``e`` (in the pad frame, the mount's error) every press meets the same
  world point ``f``: ``P_i (c_i + e) = f``. Linear least squares in ``e_x, e_y``
  and ``f``; ``e_z`` (along the yaw axis, which rotations about it cannot see) is
  given, measured by presses on the plane. The point comes out of the touches,
  so the result does not carry the camera's error in locating it.

The mount's rotation is taken as told: 0.3 degrees moves a contact 12 mm from
the pad's centre by 0.06 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


class PadMountError(ValueError):
    """The data do not determine the pad mount or the peg (the message says why)."""


@dataclass(frozen=True)
class PegSighting:
    """Where the camera saw the peg's top face (world, metres)."""

    top_center: np.ndarray  # (3,)
    points: int  # cloud points on the top face
    extent_m: tuple[float, float]  # the blob's size along its two in-plane principal axes


def locate_peg(
    points_world: np.ndarray,
    plane_point: np.ndarray,
    normal: np.ndarray,
    height_m: float,
    size_m: tuple[float, float],
    link_m: float = 0.002,
    min_points: int = 8,
) -> PegSighting:
    """The top face of the one raised block ``height_m`` tall with a ``size_m`` top.

    Points within ``max(2 mm, height / 6)`` of the block's height over the plane are
    linked (closer than ``link_m``) into blobs; a blob whose mean height is within half
    that band of the block's and whose in-plane extent is within 2 mm of the top's size
    is the block (a cable's top seen through a slightly tilted plane, pieces of it
    between dropouts, is lower). Raises :class:`PadMountError` when there is none or
    more than one (naming what was found).
    """
    pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(pts)):
        raise PadMountError("the point cloud has non-finite points")
    z = np.asarray(normal, dtype=float)
    z = z / np.linalg.norm(z)
    h = (pts - np.asarray(plane_point, dtype=float)) @ z
    band = max(0.002, height_m / 6)
    near = np.abs(h - height_m) < band
    top, top_h = pts[near], h[near]
    if len(top) < min_points:
        raise PadMountError(
            f"no points {height_m * 1e3:.1f} +- {band * 1e3:.1f} mm over the plane: "
            "the camera does not see the peg"
        )
    pairs = cKDTree(top).query_pairs(link_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), (len(top), len(top)))
    n, labels = connected_components(graph, directed=False)
    found = []
    sizes = sorted(size_m)
    for k in range(n):
        blob = top[labels == k]
        if len(blob) < min_points or abs(top_h[labels == k].mean() - height_m) > band / 2:
            continue
        flat = blob - np.outer(blob @ z, z)
        centred = flat - flat.mean(axis=0)
        axes = np.linalg.svd(centred, full_matrices=False)[2][:2]
        ext = np.sort(np.ptp(centred @ axes.T, axis=0))
        if abs(ext[0] - sizes[0]) < 0.002 and abs(ext[1] - sizes[1]) < 0.002:
            found.append(PegSighting(blob.mean(axis=0), len(blob), (float(ext[0]), float(ext[1]))))
    if len(found) != 1:
        raise PadMountError(
            f"{len(found)} blobs of {sizes[0] * 1e3:.0f} x {sizes[1] * 1e3:.0f} mm at "
            f"{height_m * 1e3:.1f} mm over the plane ({n} blobs at that height): need exactly one"
        )
    return found[0]


@dataclass(frozen=True)
class PadOffset:
    """The mount's error in the told pad frame, and the point the presses felt."""

    offset_pad: np.ndarray  # (3,) e: true pad origin = told pad pose applied to e
    point_world: np.ndarray  # (3,) f: the felt point (the peg's top, pressed)
    residuals_m: np.ndarray  # (N,) distance of each press's felt point from f
    yaw_span_rad: float  # largest yaw difference between presses

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_m**2)))


def solve_pad_offset(
    pad_poses_told: list[np.ndarray] | np.ndarray,
    centroids_pad: list[np.ndarray] | np.ndarray,
    offset_z_m: float,
    min_yaw_span_rad: float = np.radians(60.0),
) -> PadOffset:
    """``e_x, e_y`` and ``f`` from ``P_i (c_i + e) = f`` (see the module doc), ``e_z`` given.

    ``pad_poses_told``: (N, 4, 4) told pad poses of the presses (all with their z
    along one axis, yawed about it); ``centroids_pad``: (N, 3) or (N, 2) contact
    centroids in the pad frame. Needs 3 presses spanning ``min_yaw_span_rad``
    (with one yaw, ``e`` and ``f`` cannot be told apart).
    """
    P = np.asarray(pad_poses_told, dtype=float)
    c = np.asarray(centroids_pad, dtype=float)
    if P.ndim != 3 or P.shape[1:] != (4, 4):
        raise PadMountError(f"pad poses must be (N, 4, 4), got {P.shape}")
    if c.ndim != 2 or c.shape[0] != len(P) or c.shape[1] not in (2, 3):
        raise PadMountError(f"centroids must be ({len(P)}, 2 or 3), got {c.shape}")
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(c)) and np.isfinite(offset_z_m)):
        raise PadMountError("pad poses, centroids and offset_z_m must be finite")
    if len(P) < 3:
        raise PadMountError(f"need at least 3 presses, got {len(P)}")
    if c.shape[1] == 2:
        c = np.column_stack([c, np.zeros(len(c))])
    R, p = P[:, :3, :3], P[:, :3, 3]
    axis = R[0, :, 2]
    if np.any(R[:, :, 2] @ axis < np.cos(np.radians(2.0))):
        raise PadMountError("the presses' pad z axes differ by more than 2 degrees")
    x0 = R[0, :, 0]
    yaws = np.array([np.arctan2(Ri[:, 0] @ np.cross(axis, x0), Ri[:, 0] @ x0) for Ri in R])
    span = float(np.max(np.abs(np.angle(np.exp(1j * (yaws[:, None] - yaws[None, :]))))))
    if span < min_yaw_span_rad:
        raise PadMountError(
            f"the presses span {np.degrees(span):.0f} degrees of yaw: need "
            f"{np.degrees(min_yaw_span_rad):.0f} to tell the mount from the point"
        )
    felt_told = np.einsum("nij,nj->ni", R, c) + p  # P_i c_i
    A = np.zeros((3 * len(P), 5))
    b = np.zeros(3 * len(P))
    for i in range(len(P)):
        A[3 * i : 3 * i + 3, 0] = R[i, :, 0]
        A[3 * i : 3 * i + 3, 1] = R[i, :, 1]
        A[3 * i : 3 * i + 3, 2:] = -np.eye(3)
        b[3 * i : 3 * i + 3] = -felt_told[i] - R[i, :, 2] * offset_z_m
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    e = np.array([sol[0], sol[1], offset_z_m])
    f = sol[2:]
    felt = felt_told + np.einsum("nij,j->ni", R, e)
    return PadOffset(e, f, np.linalg.norm(felt - f, axis=1), span)
