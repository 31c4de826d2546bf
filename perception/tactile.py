"""Tactile-map processing: the paper's curvature indicator, touch, centroid and decision.

The tactile map ``T`` is a ``(rows, cols)`` array (6 x 2 on the SUNTouch pad)
of deformation in metres, compression positive; row ``i`` lies at
``x = (i - (rows - 1) / 2) * pitch`` and column ``j`` at
``y = (j - (cols - 1) / 2) * pitch`` in the pad frame. During exploration the
pad's y axis follows the cable, so a cable shows as a ridge across the six
rows, i.e. a narrow bump along x.

Hessian of a map only two taxels wide (what ``hessian_norms`` computes)
-----------------------------------------------------------------------
Derivatives are taken in *taxel units* (grid step 1, not divided by
``pitch**2``), so every second derivative, every ``H_ij`` and the indicator
``||H||`` are in metres like ``T`` itself; that is what makes the paper's
``t_H = 0.0011 m`` a length. (Per metre**2 values are ``H / pitch**2``.)

* ``T_xx`` (along the 6 rows): the central second difference
  ``T[i-1] - 2 T[i] + T[i+1]`` at interior rows; at the two end rows the
  one-sided three-point stencil ``T[0] - 2 T[1] + T[2]`` (and its mirror), which
  is exact for quadratics and has the same noise gain as the central one.
* ``T_y`` (across the 2 columns): the one difference ``T[:, 1] - T[:, 0]``,
  exact for a map linear in y, given to both columns. ``T_xy`` is the
  derivative of ``T_y`` along x: central ``(T_y[i+1] - T_y[i-1]) / 2``, one
  sided ``T_y[1] - T_y[0]`` (and mirror) at the end rows. A cable crossing the
  pad at an angle tilts the ridge and shows up here.
* ``T_yy``: two samples cannot define a second derivative, and no fit or
  interpolation can invent one, so it is taken as **zero**. This is
  consistent with how the pad is used: y is laid along the cable, whose
  curvature therefore lies along x; a flat support gives zero in every term.
  (For maps with >= 3 columns the x stencil is applied along y as well.)

``H_ij = ||[[T_xx, T_xy], [T_xy, T_yy]]||_F = sqrt(T_xx**2 + 2 T_xy**2 + T_yy**2)``
and the indicator is the Frobenius norm of the ``(rows, cols)`` matrix ``H``.
Constants and planes (a tilted pad on the support) vanish exactly under
every stencil, so the indicator of a plane contact is sensor noise and
per-taxel calibration error only.

What makes ``t_H = 0.0011 m`` separate a plane from a cable: ``||H||`` grows
linearly with how hard the pad is pressed. On the simulated pad (pitch 4 mm,
elastic spread sigma 2 mm, 2 mV noise, 1 % calibration error; cables of
radius 2-8 mm at +-30 deg, ``bench/tactile_confusion.py``) a cable gives
``||H||`` of about 0.6-3 x the largest taxel deformation and the bare plane
about 0.13 x. Read at a 2 mm press of the most compressed taxel, 1000 contacts
give cable >= 1.26 mm and plane <= 0.27 mm: 100 % correct. At a 1.5 mm press
98.7 %, at 1 mm 94.8 %, at 0.5 mm 87 %, and just past a 0.2 mm touch
threshold 50 % (no cable reaches t_H: ||H|| <= 0.7 mm). So with the paper's
t_H the map must be read at a ~2 mm press of the most compressed taxel (or
t_H scaled to ~0.55 x the press at which it is read).
A step (the pad half over the support's edge) reads as a cable: the test
measures curvature, whatever causes it.

Centroid: the deformation above a baseline (the plane's share, estimated as
the lowest taxel) weights the taxel positions across the columns (y). Along x
the row profile of a cable is a smooth ridge (the elastomer spreads the line
load), so its axis is found by fitting ``b + a exp(-(x - x0)**2 / (2 s**2))``
to the six rows (``scipy.optimize.curve_fit``); that also places a cable lying
over an end row, where a plain weighted mean is pulled toward the pad centre.
On 500 simulated cable contacts the fit keeps the centroid within 0.55 mm of
the cable axis when the cable is within 8 mm of the pad centre and 0.85 mm
when it lies over an end row (a parabola through the peak row and its
neighbours: 0.8 and 1.5 mm). See :func:`contact_centroid`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.optimize import curve_fit

Decision = Literal["cable", "plane", "none"]
T_H_DEFAULT = 0.0011  # m, the seed's curvature threshold
TOUCH_THRESHOLD_DEFAULT = 0.0002  # m of compression on the most deformed taxel


def _check_map(tactile_map: np.ndarray) -> np.ndarray:
    T = np.asarray(tactile_map, dtype=np.float64)
    if T.ndim != 2 or T.shape[0] < 3 or T.shape[1] < 1:
        raise ValueError(
            f"tactile map must be a 2-D (rows >= 3, cols >= 1) array, got shape {T.shape}"
        )
    if not np.all(np.isfinite(T)):
        raise ValueError("tactile map contains non-finite values")
    return T


def _second_difference(T: np.ndarray, axis: int) -> np.ndarray:
    """Central second difference along ``axis``, one-sided 3-point at both ends."""
    T = np.moveaxis(T, axis, 0)
    d2 = np.empty_like(T)
    d2[1:-1] = T[:-2] - 2.0 * T[1:-1] + T[2:]
    d2[0] = d2[1]  # T0 - 2 T1 + T2
    d2[-1] = d2[-2]  # T[n-3] - 2 T[n-2] + T[n-1]
    return np.moveaxis(d2, 0, axis)


def _first_difference(T: np.ndarray, axis: int) -> np.ndarray:
    """Central first difference along ``axis``, one-sided at the ends (np.gradient, step 1)."""
    if T.shape[axis] == 1:
        return np.zeros_like(T)
    return np.gradient(T, axis=axis, edge_order=1)


def hessian_components(tactile_map: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(T_xx, T_xy, T_yy)`` per taxel in taxel units (metres), as the module doc says."""
    T = _check_map(tactile_map)
    txx = _second_difference(T, 0)
    ty = _first_difference(T, 1)
    txy = _first_difference(ty, 0)
    tyy = _second_difference(T, 1) if T.shape[1] >= 3 else np.zeros_like(T)
    return txx, txy, tyy


def hessian_norms(tactile_map: np.ndarray) -> np.ndarray:
    """The matrix ``H``: Frobenius norm of the Hessian at every taxel (metres)."""
    txx, txy, tyy = hessian_components(tactile_map)
    return np.sqrt(txx**2 + 2.0 * txy**2 + tyy**2)


def indicator(tactile_map: np.ndarray) -> float:
    """The paper's indicator ``||H||`` (Frobenius norm of ``H``), metres."""
    return float(np.linalg.norm(hessian_norms(tactile_map)))


def is_touch(tactile_map: np.ndarray, threshold_m: float = TOUCH_THRESHOLD_DEFAULT) -> bool:
    """True when the most compressed taxel exceeds ``threshold_m``."""
    return bool(np.max(_check_map(tactile_map)) > threshold_m)


def taxel_positions(rows: int, cols: int, pitch_m: float) -> tuple[np.ndarray, np.ndarray]:
    """x of every row and y of every column in the pad frame (metres)."""
    if not pitch_m > 0:
        raise ValueError(f"taxel pitch_m must be > 0, got {pitch_m}")
    xs = (np.arange(rows) - (rows - 1) / 2.0) * pitch_m
    ys = (np.arange(cols) - (cols - 1) / 2.0) * pitch_m
    return xs, ys


CentroidMethod = Literal["gaussian", "parabola", "weighted"]


def contact_centroid(
    tactile_map: np.ndarray, pitch_m: float, method: CentroidMethod = "gaussian"
) -> np.ndarray:
    """Centroid of the contact in the pad frame, ``(x, y, 0)`` metres.

    Weights are ``w = T - min(T)`` (the plane's uniform share removed); y is
    the weighted mean of the column positions. x from the row profile
    ``p_i = sum_j w_ij``:

    * ``"weighted"``: the weighted mean of the row positions (the paper's
      plain centroid);
    * ``"parabola"``: the vertex of the parabola through the peak row and its
      neighbours, within half a pitch of the peak row (weighted mean when the
      peak is an end row or the parabola is not concave);
    * ``"gaussian"`` (default): the centre ``x0`` of a Gaussian ridge
      ``b + a exp(-(x - x0)**2 / (2 s**2))`` fitted to the profile, with
      ``x0`` within one pitch beyond the end rows and ``s`` in 0.25-2.5 pitches;
      falls back to ``"parabola"`` when the fit does not converge.

    Raises ValueError when the map has no contact at all.
    """
    T = _check_map(tactile_map)
    rows, cols = T.shape
    xs, ys = taxel_positions(rows, cols, pitch_m)
    w = T - T.min()
    total = w.sum()
    if not total > 0:
        raise ValueError("tactile map is uniform: no contact to take a centroid of")
    y = float((w.sum(axis=0) * ys).sum() / total)
    profile = w.sum(axis=1)
    if method == "weighted":
        x = float((profile * xs).sum() / total)
    elif method == "parabola":
        x = _parabola_peak(profile, xs, pitch_m)
    elif method == "gaussian":
        x = _gaussian_peak(profile, xs, pitch_m)
    else:
        raise ValueError(f"centroid method must be gaussian, parabola or weighted, got {method!r}")
    return np.array([x, y, 0.0])


def _parabola_peak(profile: np.ndarray, xs: np.ndarray, pitch_m: float) -> float:
    x = float((profile * xs).sum() / profile.sum())
    k = int(np.argmax(profile))
    if 0 < k < len(profile) - 1:
        a, b, c = profile[k - 1], profile[k], profile[k + 1]
        curvature = a - 2.0 * b + c
        if curvature < 0:
            shift = float(np.clip(0.5 * (a - c) / curvature, -0.5, 0.5))
            x = float(xs[k] + shift * pitch_m)
    return x


def _ridge(x: np.ndarray, b: float, a: float, x0: float, s: float) -> np.ndarray:
    return b + a * np.exp(-0.5 * ((x - x0) / s) ** 2)


def _gaussian_peak(profile: np.ndarray, xs: np.ndarray, pitch_m: float) -> float:
    k = int(np.argmax(profile))
    peak = float(profile[k])
    reach = float(xs[-1]) + pitch_m
    lower = [-peak, 0.0, -reach, 0.25 * pitch_m]
    upper = [peak, 4.0 * peak, reach, 2.5 * pitch_m]
    start = [0.0, peak, float(xs[k]), 0.75 * pitch_m]
    try:
        params, _ = curve_fit(_ridge, xs, profile, p0=start, bounds=(lower, upper), maxfev=400)
    except (RuntimeError, ValueError):
        return _parabola_peak(profile, xs, pitch_m)
    return float(params[2])


def classify(
    tactile_map: np.ndarray,
    t_H: float = T_H_DEFAULT,
    touch_threshold_m: float = TOUCH_THRESHOLD_DEFAULT,
) -> Decision:
    """``"none"`` without touch, ``"cable"`` when ``||H|| > t_H``, else ``"plane"``."""
    if not is_touch(tactile_map, touch_threshold_m):
        return "none"
    return "cable" if indicator(tactile_map) > t_H else "plane"


@dataclass(frozen=True)
class TactileAnalysis:
    """Everything the exploration needs from one tactile map."""

    touched: bool
    indicator: float  # ||H||, metres
    decision: Decision
    centroid_pad: np.ndarray | None  # (3,) pad frame, metres; None without touch
    max_deformation_m: float
    hessian_norms: np.ndarray  # (rows, cols) H, metres


def analyse_tactile_map(
    tactile_map: np.ndarray,
    pitch_m: float,
    t_H: float = T_H_DEFAULT,
    touch_threshold_m: float = TOUCH_THRESHOLD_DEFAULT,
) -> TactileAnalysis:
    """Touch, indicator, decision and centroid of one map in one call."""
    T = _check_map(tactile_map)
    H = hessian_norms(T)
    ind = float(np.linalg.norm(H))
    touched = bool(T.max() > touch_threshold_m)
    decision: Decision = "none" if not touched else ("cable" if ind > t_H else "plane")
    centroid = contact_centroid(T, pitch_m) if touched and np.ptp(T) > 0 else None
    if touched and centroid is None:  # uniform contact: the pad's centre
        centroid = np.zeros(3)
    return TactileAnalysis(touched, ind, decision, centroid, float(T.max()), H)
