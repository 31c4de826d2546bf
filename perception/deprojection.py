"""Pixels to 3-D points: pinhole deprojection with depth, or ray ∩ plane.

Pixel coordinates are ``(u, v)`` = (column, row). Camera points are in the
OpenCV optical frame; ``camera_pose`` is ``world_T_camera`` and the returned
points are in the world frame. :func:`crossing_lift` reads from the depth how
much higher than usual a cable's pass lies where it crosses over a cable.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from perception.mask_distance import MaskDistance
from perception.pixels import nonzero_rc
from perception.plane import Plane

# a crossing lifts a cable by at most this many of its radii: a thin cable over a thick one
# (2.8 mm over 4.7 mm: 3.4 r) or over two stacked cables
MAX_LIFT_RADII = 4.0
# a raised stretch at a chain end this many times as wide as the rest of the chain is a
# connector (cs1's: 6 mm on a 4 mm cable), not the cable lying over another
CONNECTOR_WIDTH_RATIO = 1.25


class InvalidDepthError(ValueError):
    """The depth image holds no valid (finite, positive) value where one is needed."""


@dataclass(frozen=True)
class Deprojection:
    """World points of a list of pixels and where each one came from."""

    points: np.ndarray  # (N, 3) world, m
    from_plane: np.ndarray  # (N,) bool: True where the ray was intersected with the plane


def check_intrinsics(K: np.ndarray) -> np.ndarray:
    """Return K as a float (3, 3) array or raise naming the bad shape."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"intrinsics K must have shape (3, 3), got {K.shape}")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"intrinsics K has non-positive focal lengths fx={K[0, 0]}, fy={K[1, 1]}")
    return K


def pixel_rays(pixels_uv: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame ray directions (z = 1) through pixels (N, 2) ``(u, v)``."""
    K = check_intrinsics(K)
    uv = np.asarray(pixels_uv, dtype=np.float64).reshape(-1, 2)
    rays = np.empty((uv.shape[0], 3))  # filled column by column: no stacking copy
    np.divide(uv[:, 0] - K[0, 2], K[0, 0], out=rays[:, 0])
    np.divide(uv[:, 1] - K[1, 2], K[1, 1], out=rays[:, 1])
    rays[:, 2] = 1.0
    return rays


def to_world(points_camera: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """Transform camera points (N, 3) to the world with ``world_T_camera``."""
    T = np.asarray(camera_pose, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"camera_pose must have shape (4, 4), got {T.shape}")
    return points_camera @ T[:3, :3].T + T[:3, 3]


def valid_depth(depth_m: np.ndarray) -> np.ndarray:
    """Bool mask of valid depth pixels (finite and > 0)."""
    d = np.asarray(depth_m)
    return np.isfinite(d) & (d > 0)


def has_valid_depth(depth_m: np.ndarray) -> bool:
    """``valid_depth(depth_m).any()``: a sparse grid of the image first (one valid pixel
    there is enough, the usual case), the whole image only when it has none."""
    d = np.asarray(depth_m)
    return bool(valid_depth(d[::16, ::16]).any()) or bool(valid_depth(d).any())


def depth_to_camera_points(
    depth_m: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None, step: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Camera points of the valid depth pixels (inside ``mask``), every ``step`` pixels.

    Returns ``(points (N, 3), pixels_uv (N, 2) int)``.
    """
    grid = np.asarray(depth_m)[::step, ::step]  # the sampled pixels only: no full-image pass
    valid = valid_depth(grid)
    if mask is not None:
        valid &= np.asarray(mask)[::step, ::step]
    v, u = nonzero_rc(valid)
    z = grid[v, u].astype(np.float64)
    v, u = v * step, u * step
    rays = pixel_rays(np.column_stack([u, v]), K)
    return rays * z[:, None], np.column_stack([u, v])


def deproject_pixels(
    pixels_uv: np.ndarray,
    depth_m: np.ndarray,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane | None = None,
    use_depth: bool = True,
    plane_offset_m: float | np.ndarray = 0.0,
) -> Deprojection:
    """World points of pixels ``(u, v)`` (N, 2).

    With ``use_depth`` a pixel with valid depth is deprojected with it; a pixel
    without depth (or every pixel when ``use_depth`` is False) takes the
    intersection of its ray with ``plane`` (world frame) lifted by
    ``plane_offset_m`` along ẑ (scalar or one per pixel). Raises
    :class:`InvalidDepthError` when depth is needed, the image has no valid
    value at all and no plane is given.
    """
    uv = np.asarray(pixels_uv, dtype=np.float64).reshape(-1, 2)
    depth = np.asarray(depth_m)
    if depth.ndim != 2:
        raise ValueError(f"depth_m must be a 2-D image, got shape {depth.shape}")
    T = np.asarray(camera_pose, dtype=np.float64)
    rays_c = pixel_rays(uv, K)
    n = uv.shape[0]
    points = np.full((n, 3), np.nan)
    from_plane = np.zeros(n, dtype=bool)
    if use_depth:
        if plane is None and not has_valid_depth(depth):
            raise InvalidDepthError(
                "depth image is entirely invalid (no finite value > 0) "
                "and no plane is given to intersect the rays with"
            )
        iu = np.clip(np.rint(uv[:, 0]).astype(int), 0, depth.shape[1] - 1)
        iv = np.clip(np.rint(uv[:, 1]).astype(int), 0, depth.shape[0] - 1)
        z = depth[iv, iu].astype(np.float64)
        ok = np.isfinite(z) & (z > 0)
        points[ok] = to_world(rays_c[ok] * z[ok, None], T)
    else:
        ok = np.zeros(n, dtype=bool)
    missing = ~ok
    if missing.any():
        if plane is None:
            raise InvalidDepthError(
                f"{int(missing.sum())} pixels have no valid depth and no plane is given"
            )
        dirs_w = rays_c[missing] @ T[:3, :3].T
        off = np.broadcast_to(np.asarray(plane_offset_m, dtype=np.float64), (n,))[missing]
        points[missing] = plane.intersect_rays(T[:3, 3], dirs_w, off)
        from_plane[missing] = True
    return Deprojection(points, from_plane)


def crossing_lift(
    chain_px: np.ndarray,
    depth_m: np.ndarray,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane,
    radius_m: float,
    window: int = 7,
    min_run_radii: float = 4.0,
    min_excess_radii: float = 0.5,
    widths: MaskDistance | None = None,
    min_end_run_radii: float = 2.0,
    cable_half_px: float | Callable[[], float | None] | None = None,
) -> np.ndarray:
    """Extra height (m, one per chain pixel) where the cable passes over a cable.

    ``chain_px`` is one ordered skeleton chain ``(u, v)`` (N, 2). The depth says
    how high each chain pixel's surface is above the plane (median over
    ``window`` pixels along the chain); where it is more than ``min_excess_radii``
    radii above the chain's usual height over a stretch of at least
    ``min_run_radii`` radii of arc, that pass lies on top of another and its top
    is lifted by the measured excess (at most ``MAX_LIFT_RADII`` r). The usual
    height is the chain's median, or the cable's top (2 r, the radius being half
    the cluster's median height) where that is lower: a short chain over a
    crossing is raised for most of its length. Half a radius, not a whole one: a
    thick cable over a thin one is raised by the thin one's diameter, less than
    its own radius near the flanks of the pass (a 4.7 mm cable over a 3.1 mm one:
    only the top 20 mm of the 36 mm pass exceeded 4.7 mm, and none was lifted).
    A pass under a crossing reads high only across the upper cable's width
    (shorter: 4 radii for a cable as thick crossing at 30°; 4.7 mm over 3.1 mm, the
    pass 8 mm from its tip read high over 20 mm). A raised stretch at a chain end
    is lifted too (a tip lying on another cable, a chain cut where the mask stops on
    top of a crossing) unless it is a connector: ``CONNECTOR_WIDTH_RATIO`` times as
    wide in the cable's mask (``widths``) as the cable (``cable_half_px``, its
    half-width along all its chains, or a function giving it, called only when a raised
    end needs it; else the rest of this chain), or any raised end
    when no widths are given. The cable's own half-width, not the rest of the chain's:
    a chain whose raised part runs into glare, or that lies wholly on another cable,
    has no rest with a width to compare (random_1020: the 26 mm of a cable's tip seen
    on another cable, its other 12 pixels in glare, stayed 8 mm low). Such an end
    needs only ``min_end_run_radii`` radii of arc, a diameter: no under-pass reads
    high there, and a chain's end lies short of the cable's tip (random_1023: a
    4.3 mm cable's last 18 mm lie on another cable, 14 mm of them raised in its
    chain). Zero where the depth says nothing.
    """
    px = np.asarray(chain_px, dtype=np.float64).reshape(-1, 2)
    n = len(px)
    lift = np.zeros(n)
    if n < 2 * window or radius_m <= 0:
        return lift
    d = deproject_pixels(px, depth_m, K, camera_pose, plane)
    h = plane.signed_distance(d.points)
    h[d.from_plane | ~np.isfinite(h)] = np.nan
    if np.isfinite(h).sum() < window:
        return lift
    win = np.lib.stride_tricks.sliding_window_view(np.pad(h, window // 2, mode="edge"), window)
    if np.isfinite(h).all():  # no NaN: the plain median is the same, without masked arrays
        hf = np.median(win, axis=1)
    else:
        hf = _row_nanmedian(win)
    base = min(float(np.nanmedian(h)), 2.0 * radius_m)
    excess = np.nan_to_num(hf - base, nan=0.0)
    high = excess > min_excess_radii * radius_m
    top = deproject_pixels(
        px, np.zeros((1, 1)), K, camera_pose, plane, use_depth=False, plane_offset_m=2.0 * radius_m
    ).points
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(top, axis=0), axis=1))])
    edges = np.flatnonzero(np.diff(np.concatenate([[0], high.astype(np.int8), [0]])))
    for i, j in zip(edges[::2], edges[1::2], strict=True):  # each run [i, j) of high pixels
        inside = i > 0 and j < n
        run_radii = min_run_radii if inside else min_end_run_radii
        if arc[j - 1] - arc[i] >= run_radii * radius_m and (
            inside or not _connector(px, i, j, widths, window, cable_half_px)
        ):
            lift[i:j] = np.clip(excess[i:j], 0.0, MAX_LIFT_RADII * radius_m)
    return lift


def _connector(
    px: np.ndarray,
    i: int,
    j: int,
    widths: MaskDistance | None,
    min_rest: int,
    cable_half_px: float | Callable[[], float | None] | None = None,
) -> bool:
    """Whether the raised run ``[i, j)`` at an end of the chain ``px`` may be a connector:
    no widths to tell, or a mask ``CONNECTOR_WIDTH_RATIO`` times as wide there as the
    cable (``cable_half_px``; without it the rest of the chain, and a connector when
    fewer than ``min_rest`` chain pixels lie outside the run)."""
    if widths is None:
        return True
    half = widths.along(px)
    if callable(cable_half_px):
        cable_half_px = cable_half_px()
    if cable_half_px is None:
        rest = np.ones(len(px), dtype=bool)
        rest[i:j] = False
        if rest.sum() < min_rest:
            return True
        cable_half_px = float(np.median(half[rest]))
    return bool(np.median(half[i:j]) > CONNECTOR_WIDTH_RATIO * cable_half_px)


def _row_nanmedian(rows: np.ndarray) -> np.ndarray:
    """``np.nanmedian(rows, axis=1)`` (NaN for an all-NaN row, without its warning), by one
    sort of the rows (NaNs sort last) and the middle one or two of each row's finite
    values: the same numbers, without the masked-array path numpy takes for short rows."""
    s = np.sort(rows, axis=1)
    k = np.count_nonzero(~np.isnan(rows), axis=1)
    lo = np.take_along_axis(s, (np.maximum(k - 1, 0) // 2)[:, None], axis=1)[:, 0]
    hi = np.take_along_axis(s, np.minimum(k // 2, rows.shape[1] - 1)[:, None], axis=1)[:, 0]
    out = (lo + hi) / 2
    out[k == 0] = np.nan
    return out
