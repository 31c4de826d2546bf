"""The geometry of the seed's Algorithm 2 (gradient-based tactile exploration).

Pure numpy; every vector is in the world frame, metres and radians.

* :func:`orientation_from` -- ``ComputeEEOrientation``: the pad's z along the
  plane normal ẑ, its y along the cable direction (previous point -> point,
  projected on the plane), x = y × z.
* :func:`exploration_point` -- ``ComputeExplorationPoint(Δy)``: Δy ahead along
  the pad's y axis.
* :func:`rotate_about_normal` -- ``R_d ← R_d R_z(θ)``.
* :class:`RotationSchedule` -- the bounded rotation search after a "no cable"
  touch (the seed is silent on when to give up; see the class).
* :func:`within` -- the stop test: ``p_new`` within ``d_min`` of an endpoint.
* :func:`predict_direction` -- the ``default`` mode's next direction, from the
  curve explored so far and, across a gap, toward the matching endpoint.
* :func:`tactile_point_to_world` -- a tactile centroid (pad frame) to a world
  point projected on the plane.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "RotationSchedule",
    "exploration_point",
    "orientation_from",
    "predict_direction",
    "project_on_plane",
    "rotate_about_normal",
    "rotation_z",
    "tactile_point_to_world",
    "within",
]

_EPS = 1e-9


def _vec3(value: object, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < _EPS:
        raise ValueError(f"{name} has zero length")
    return v / n


def _in_plane(direction: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
    """Component of ``direction`` orthogonal to the unit normal ``z_hat``."""
    return direction - float(direction @ z_hat) * z_hat


def squared_distances_in_plane(
    points: np.ndarray, point: np.ndarray, z_hat: np.ndarray
) -> np.ndarray:
    """Squared distances (N,) from ``point`` to each of ``points`` (N, 3), measured in the
    plane of the unit normal ``z_hat`` (the heights above it ignored)."""
    d = np.asarray(points, float) - point
    d -= np.outer(d @ z_hat, z_hat)
    return np.einsum("ij,ij->i", d, d)


def rotation_z(theta: float) -> np.ndarray:
    """The elementary rotation R_z(θ) (3 × 3)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def orientation_from(z_hat: object, previous_point: object, point: object) -> np.ndarray:
    """The pad orientation R_d (world_R_pad, 3 × 3) for exploring past ``point``.

    Columns: x = y × z, y = the unit direction previous_point -> point projected
    on the plane of normal ``z_hat``, z = ``z_hat`` (normalised).

    Raises:
        ValueError: if a vector is not a finite 3-vector, ``z_hat`` is zero, or
            the two points coincide once projected on the plane.
    """
    z = _unit(_vec3(z_hat, "z_hat"), "z_hat")
    d = _vec3(point, "point") - _vec3(previous_point, "previous_point")
    return orientation_along(z, d)


def orientation_along(z_hat: object, direction: object) -> np.ndarray:
    """R_d whose z is ``z_hat`` and whose y is ``direction`` projected on the plane."""
    z = _unit(_vec3(z_hat, "z_hat"), "z_hat")
    d = _in_plane(_vec3(direction, "direction"), z)
    if np.linalg.norm(d) < 1e-6:
        raise ValueError("direction is parallel to the plane normal (or the points coincide)")
    y = d / np.linalg.norm(d)
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def rotate_about_normal(R_d: np.ndarray, theta: float) -> np.ndarray:
    """The seed's R_d ← R_d R_z(θ): rotate the pad about its own z axis (ẑ)."""
    R = np.asarray(R_d, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R_d must be 3 x 3, got shape {R.shape}")
    return R @ rotation_z(theta)


def exploration_point(point: object, R_d: np.ndarray, delta_y: float) -> np.ndarray:
    """``ComputeExplorationPoint(Δy)``: ``point`` moved Δy along R_d's y axis."""
    if not delta_y > 0:
        raise ValueError(f"delta_y must be > 0, got {delta_y}")
    R = np.asarray(R_d, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R_d must be 3 x 3, got shape {R.shape}")
    return _vec3(point, "point") + delta_y * R[:, 1]


def within(
    p_new: object,
    endpoints: Sequence[object] | np.ndarray,
    d_min: float,
    exclude: Sequence[int] = (),
) -> int | None:
    """The stop test: index of the nearest endpoint closer than ``d_min``, else None.

    ``exclude`` lists indices not to consider (the endpoint the exploration
    started from, endpoints already reached).
    """
    p = _vec3(p_new, "p_new")
    E = np.asarray(endpoints, dtype=float).reshape(-1, 3) if len(endpoints) else np.zeros((0, 3))
    best, best_d = None, float(d_min)
    skip = set(exclude)
    for i, e in enumerate(E):
        if i in skip:
            continue
        dist = float(np.linalg.norm(p - e))
        if dist < best_d:
            best, best_d = i, dist
    return best


def project_on_plane(point: object, plane_point: object, normal: object) -> np.ndarray:
    """Orthogonal projection of ``point`` on the plane (``plane_point``, ``normal``)."""
    n = _unit(_vec3(normal, "normal"), "normal")
    p = _vec3(point, "point")
    return p - float((p - _vec3(plane_point, "plane_point")) @ n) * n


def tactile_point_to_world(
    world_T_pad: np.ndarray,
    centroid_pad: object,
    plane_point: object,
    normal: object,
) -> np.ndarray:
    """A tactile-map centroid ``(x, y)`` in the pad frame -> world point on the plane."""
    T = np.asarray(world_T_pad, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"world_T_pad must be 4 x 4, got shape {T.shape}")
    c = np.asarray(centroid_pad, dtype=float).ravel()
    if c.shape not in ((2,), (3,)):
        raise ValueError(f"centroid_pad must be (x, y) or (x, y, z), got shape {c.shape}")
    local = np.array([c[0], c[1], c[2] if c.size == 3 else 0.0, 1.0])
    return project_on_plane((T @ local)[:3], plane_point, normal)


class RotationSchedule:
    """The bounded rotation search after a "no cable" touch.

    The seed rotates R_d by R_z(θ) after every "no cable" and says nothing on
    when to give up. Here the search is bounded to a cone of half-angle
    ``cone`` about the base direction (the direction of the last good step), so
    it never turns back along the known cable; when the cone is exhausted the
    endpoint is a true end of the cable.

    * ``paper``: the seed's rule, cumulative R_d R_z(θ) in one sense: θ, 2θ, …
      up to the cone, then (continuing round the circle past the backward
      cone) -cone … -θ.
    * ``default``: closest directions first, alternating: +θ, -θ, +2θ, -2θ, …
      up to ±cone.

    :meth:`next` returns the next R_d (base R_d rotated about its z), or None
    when the search is exhausted; :meth:`reset` starts over from a new base.
    """

    def __init__(self, theta: float, cone: float, mode: str = "default") -> None:
        if not 0 < theta < math.pi:
            raise ValueError(f"theta must be in (0, pi) rad, got {theta}")
        if not 0 < cone <= math.pi:
            raise ValueError(f"cone must be in (0, pi] rad, got {cone}")
        if mode not in ("paper", "default"):
            raise ValueError(f"mode must be 'paper' or 'default', got {mode!r}")
        self.theta = float(theta)
        self.cone = float(cone)
        self.mode = mode
        self.angles = self._angles()
        self._base: np.ndarray | None = None
        self._i = 0

    def _angles(self) -> list[float]:
        n = int(math.floor(self.cone / self.theta + 1e-9))
        steps = [k * self.theta for k in range(1, n + 1)]
        if self.mode == "default":
            out: list[float] = []
            for a in steps:
                out += [a, -a]
            return out
        # paper: keep rotating by +θ round the circle, skipping the backward cone
        return steps + [-a for a in reversed(steps)]

    def reset(self, R_base: np.ndarray) -> None:
        R = np.asarray(R_base, dtype=float)
        if R.shape != (3, 3):
            raise ValueError(f"R_base must be 3 x 3, got shape {R.shape}")
        self._base = R.copy()
        self._i = 0

    @property
    def tries(self) -> int:
        """How many rotated directions have been handed out since the last reset."""
        return self._i

    @property
    def base(self) -> np.ndarray | None:
        """The R_d the search rotates about (the direction of the last good step)."""
        return None if self._base is None else self._base.copy()

    @property
    def exhausted(self) -> bool:
        return self._i >= len(self.angles)

    def next(self) -> np.ndarray | None:
        if self._base is None:
            raise RuntimeError("RotationSchedule.next() before reset(R_base)")
        if self.exhausted:
            return None
        angle = self.angles[self._i]
        self._i += 1
        return rotate_about_normal(self._base, angle)


def predict_direction(
    history: np.ndarray,
    z_hat: object,
    target: object | None = None,
    target_tangent: object | None = None,
    step: float = 0.01,
    fit_points: int = 4,
) -> np.ndarray:
    """The ``default`` mode's next exploration direction (unit, in the plane).

    ``history`` is the curve explored so far, ordered, the current point last
    (visual points of the segment, then tactile points).

    * Without a target: the heading of the last segment turned by the mean turn
      per step of the last ``fit_points`` points (a constant-curvature
      extrapolation); with two points it is the last segment's direction.
    * With ``target`` (the matching endpoint across a gap) and optionally its
      ``target_tangent`` (the direction the cable leaves the gap there): the
      chord of the cubic Hermite curve from the current point (current
      heading) to the target, evaluated ``step`` ahead.

    Raises:
        ValueError: fewer than two distinct points in ``history``.
    """
    z = _unit(_vec3(z_hat, "z_hat"), "z_hat")
    H = np.asarray(history, dtype=float)
    if H.ndim != 2 or H.shape[1] != 3 or len(H) < 2:
        raise ValueError(f"history must be (N >= 2, 3), got shape {H.shape}")
    H = H[-max(2, fit_points) :]
    segs = np.array([_in_plane(b - a, z) for a, b in zip(H[:-1], H[1:], strict=True)])
    keep = np.linalg.norm(segs, axis=1) > 1e-6
    segs = segs[keep]
    if len(segs) == 0:
        raise ValueError("history has no two distinct points in the plane")
    heading = segs[-1] / np.linalg.norm(segs[-1])
    if len(segs) >= 2:
        turns = []
        for a, b in zip(segs[:-1], segs[1:], strict=True):
            turns.append(math.atan2(float(np.cross(a, b) @ z), float(a @ b)))
        mean_turn = float(np.clip(np.mean(turns), -math.pi / 4, math.pi / 4))
        heading = _rodrigues(heading, z, mean_turn)
    if target is None:
        return heading
    p0 = H[-1]
    t = _vec3(target, "target")
    chord = _in_plane(t - p0, z)
    dist = float(np.linalg.norm(chord))
    if dist < 1e-6:
        return heading
    m1 = (
        _unit(_in_plane(_vec3(target_tangent, "target_tangent"), z), "target_tangent")
        if target_tangent is not None
        else chord / dist
    )
    s = min(step / dist, 1.0)
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    p_s = h00 * p0 + h10 * dist * heading + h01 * (p0 + chord) + h11 * dist * m1
    d = _in_plane(p_s - p0, z)
    if np.linalg.norm(d) < 1e-9:
        return heading
    return d / np.linalg.norm(d)


def _rodrigues(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * float(axis @ v) * (1 - c)
