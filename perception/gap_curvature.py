"""Curvature continuity across a gap between two cable ends (pixels).

A cable bends smoothly: where it disappears under an occluder with some
curvature, it comes out with about the same. The evidence for bridging the gap
from end a to end b is then:

* each end's own tangent and signed curvature at its tip, from its last few
  pixels of skeleton (:func:`end_shape`, a circle fitted to them);
* whether each end's own arc, carried on across the gap with that tangent and
  curvature, reaches the other end (:func:`arc_residuals_rad`: the angle by which
  it misses it). Two ends of one arc give residuals near 0 though their plain
  angles to the chord are not (half the arc's turn each); a bending end facing
  a straight one head-on gives about half the turn its arc would make over the
  gap, though its plain angle to the chord is 0: there direction alone pairs
  wrongly.

Signs follow the image's cross product ``u' v'' - v' u''`` along the direction of
travel; an end's tangent and curvature are for travel *out* of its line.
"""

from __future__ import annotations

import numpy as np

from perception.pixels import row_norms


def end_shape(
    line: np.ndarray,
    last: bool,
    span_px: float,
    measured: np.ndarray | None = None,
    skip_px: float = 0.0,
    min_samples: int = 5,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The tip of an ordered pixel line (N, 2) ``(u, v)`` on the fitted circle, the
    unit tangent out of the line there, and the signed curvature (1/px) there for
    travel out of it.

    A circle (algebraic least squares, ``A |x|^2 + B x + C y + D = 0`` by SVD, which
    holds lines too) is fitted to the ``measured`` samples
    (bool per sample; all by default: pass False for samples drawn straight on past
    the skeleton's end, which would flatten the fit) from ``skip_px`` to ``span_px``
    from the tip (the skeleton curls into the corners of a cut for about a radius);
    a line where the circle is flatter than 1/10^4 px. None where fewer than
    ``min_samples`` samples are measured there."""
    p = np.asarray(line, dtype=np.float64)
    ok = np.ones(p.shape[0], bool) if measured is None else np.asarray(measured, bool)
    if not last:
        p, ok = p[::-1], ok[::-1]
    tip = p[-1]
    dist = row_norms(p - tip)
    near = p[(dist <= span_px) & (dist >= skip_px) & ok]
    if near.shape[0] < min_samples:
        return None
    out = near[-1] - near[0]  # roughly along the travel out
    if float(np.linalg.norm(out)) < 1e-9:
        return None
    scale = max(span_px, 1.0)
    q = (near - tip) / scale  # the tip at the origin
    # A (x^2 + y^2) + B x + C y + D = 0: a circle, or a line where A = 0
    m = np.column_stack([(q * q).sum(axis=1), q, np.ones(q.shape[0])])
    A, B, C, D = np.linalg.svd(m, full_matrices=False)[2][-1]
    disc = B * B + C * C - 4.0 * A * D
    if disc <= 0:
        return None
    kappa = 2.0 * abs(A) / np.sqrt(disc) / scale
    if kappa < 1e-4:  # a line: B x + C y + D = 0
        normal = np.array([B, C]) / np.hypot(B, C)
        tangent = np.array([-normal[1], normal[0]])
        point = tip - (D / np.hypot(B, C)) * scale * normal
        return point, tangent if tangent @ out >= 0 else -tangent, 0.0
    c = tip + scale * np.array([-B, -C]) / (2.0 * A)
    radial = tip - c
    point = c + radial / (kappa * np.linalg.norm(radial))
    tangent = np.array([-radial[1], radial[0]]) / np.linalg.norm(radial)
    if tangent @ out < 0:
        tangent = -tangent
    to_c = c - point
    return point, tangent, float(np.sign(tangent[0] * to_c[1] - tangent[1] * to_c[0]) * kappa)


def _signed_angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1]))


def arc_residuals_rad(
    pa: np.ndarray,
    ta: np.ndarray,
    kappa_a: float,
    pb: np.ndarray,
    tb: np.ndarray,
    kappa_b: float,
) -> tuple[float, float]:
    """How far (rad) each end's own arc misses the other end: the circular arc leaving
    a along ``ta`` with curvature ``kappa_a`` meets its chord of length L at
    ``arcsin(kappa_a * L / 2)`` from the tangent; the residual at a is the difference between
    that and the angle from ``ta`` to the chord a -> b, and likewise at b (``tb``,
    ``kappa_b`` out of b's line, chord b -> a). Two ends of one arc give 0 at both; a
    bending end facing a straight one head-on gives ``kappa * L / 2`` at the bending
    one, though the plain angles to the chord are 0."""
    chord = np.asarray(pb, float) - np.asarray(pa, float)
    length = float(np.linalg.norm(chord))
    if length < 1e-9:
        return 0.0, 0.0
    half_a = np.arcsin(np.clip(0.5 * kappa_a * length, -1.0, 1.0))  # the arc's chord angle
    half_b = np.arcsin(np.clip(0.5 * kappa_b * length, -1.0, 1.0))
    ra = _signed_angle(np.asarray(ta, float), chord) - half_a
    rb = _signed_angle(np.asarray(tb, float), -chord) - half_b
    return abs(ra), abs(rb)
