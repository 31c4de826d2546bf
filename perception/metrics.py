"""Metrics of a reconstruction against a reference (ground truth or a cloud).

* ICP RMSE (the seed's number): open3d point-to-point ``registration_icp``
  of the reconstruction onto the reference, ``inlier_rmse`` after alignment.
* Symmetric mean point-to-polyline distance (TrackDLO's measure): half the sum
  of the mean distance from reconstruction to reference polyline and back;
  its maximum is the (symmetric) Hausdorff distance.
* Completeness: fraction of the true length within ``tol`` (3 mm) of the
  reconstruction; hidden completeness: the same over the samples flagged hidden.
  Hidden parts split by what a tactile pad could reach: *feelable* (under a
  see-through occluder, or in the open and missed by vision) and *solid*
  (under a solid occluder: no pad can reach it). Feelable completeness, the
  goal figure, counts the length a camera or a pad could reach (everything
  but the solid parts); hidden feelable / hidden solid completeness are the
  same over each kind of hidden part.
* Topology: right cable count, each cable one curve, ends within 10 mm.
* Mask IoU with a pixel tolerance (thin cables).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import open3d as o3d
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree


def point_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance (N,) of each point to an ordered polyline (M, 3), segments included."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    line = np.asarray(polyline, dtype=np.float64).reshape(-1, 3)
    if line.shape[0] == 0:
        return np.full(pts.shape[0], np.inf)
    if line.shape[0] == 1:
        return np.linalg.norm(pts - line[0], axis=1)
    _, idx = cKDTree(line).query(pts)
    best = np.linalg.norm(pts - line[idx], axis=1)
    for seg_start in (idx - 1, idx):
        ok = (seg_start >= 0) & (seg_start < line.shape[0] - 1)
        a = line[np.clip(seg_start, 0, line.shape[0] - 2)]
        b = line[np.clip(seg_start + 1, 1, line.shape[0] - 1)]
        ab = b - a
        t = np.clip(
            np.sum((pts - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-18), 0, 1
        )
        d = np.linalg.norm(pts - (a + t[:, None] * ab), axis=1)
        best = np.where(ok, np.minimum(best, d), best)
    return best


def _segment_weights(line: np.ndarray) -> np.ndarray:
    """Length (M,) each polyline sample stands for (half of each adjacent segment)."""
    if line.shape[0] < 2:
        return np.ones(line.shape[0])
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    w = np.zeros(line.shape[0])
    w[:-1] += seg / 2
    w[1:] += seg / 2
    return w


def icp_rmse(
    source: np.ndarray, target: np.ndarray, max_correspondence_m: float = 0.01
) -> tuple[float, float]:
    """The seed's ICP figure: (inlier RMSE m, fitness) of point-to-point ICP of
    ``source`` onto ``target``, starting from the identity."""
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(source, float)))
    tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(target, float)))
    reg = o3d.pipelines.registration.registration_icp(
        src,
        tgt,
        max_correspondence_m,
        np.eye(4),
        o3d.pipelines.registration.TransformationEstimationPointToPoint(),
    )
    return float(reg.inlier_rmse), float(reg.fitness)


def curve_errors(
    recon: np.ndarray,
    truth: np.ndarray,
    truth_hidden: np.ndarray | None = None,
    tol_m: float = 0.003,
    truth_solid: np.ndarray | None = None,
) -> dict:
    """Distances between one reconstructed polyline and one true polyline.

    ``truth_solid`` (bool per true sample): the hidden samples under a solid
    occluder; the other hidden samples are feelable. A completeness over an
    empty set of samples is None.
    """
    d_rt = point_to_polyline(recon, truth)
    d_tr = point_to_polyline(truth, recon)
    w = _segment_weights(truth)
    within = d_tr <= tol_m
    n = len(w)
    hidden = (
        np.asarray(truth_hidden, dtype=bool)
        if truth_hidden is not None
        else np.zeros(n, dtype=bool)
    )
    solid = (
        np.asarray(truth_solid, dtype=bool) if truth_solid is not None else np.zeros(n, dtype=bool)
    )
    for name, flags in (("truth_hidden", hidden), ("truth_solid", solid)):
        if flags.shape != (n,):
            raise ValueError(
                f"{name} must have one flag per true sample ({n}), got shape {flags.shape}"
            )

    def share(flags: np.ndarray) -> float | None:
        return float(w[flags & within].sum() / w[flags].sum()) if w[flags].sum() > 0 else None

    feelable = ~solid
    return {
        "centerline_mean_m": 0.5 * (float(d_rt.mean()) + float(d_tr.mean())),
        "hausdorff_m": float(max(d_rt.max(), d_tr.max())),
        "completeness": float(w[within].sum() / w.sum()) if w.sum() > 0 else 0.0,
        "feelable_completeness": share(feelable),
        "hidden_completeness": share(hidden) if truth_hidden is not None else None,
        "hidden_feelable_completeness": (
            share(hidden & feelable) if truth_hidden is not None else None
        ),
        "hidden_solid_completeness": share(hidden & solid) if truth_hidden is not None else None,
        "feelable_length_m": float(w[feelable].sum()),
        "hidden_feelable_length_m": float(w[hidden & feelable].sum()),
        "hidden_solid_length_m": float(w[hidden & solid].sum()),
    }


def _hidden_lengths(
    truth: list[np.ndarray],
    truth_hidden: list[np.ndarray] | None,
    truth_solid: list[np.ndarray] | None,
) -> np.ndarray:
    """(n_t, 3) per true cable: feelable length, hidden feelable length, hidden solid length."""
    if truth_solid is not None and len(truth_solid) != len(truth):
        raise ValueError(
            f"truth_solid must have one entry per true cable ({len(truth)}), got {len(truth_solid)}"
        )
    out = np.zeros((len(truth), 3))
    for j, t in enumerate(truth):
        w = _segment_weights(t)
        h = (
            np.asarray(truth_hidden[j], dtype=bool)
            if truth_hidden is not None
            else np.zeros(len(w), dtype=bool)
        )
        s = (
            np.asarray(truth_solid[j], dtype=bool)
            if truth_solid is not None
            else np.zeros(len(w), dtype=bool)
        )
        if h.shape != (len(w),) or s.shape != (len(w),):
            raise ValueError(
                f"true cable {j}: hidden/solid flags must have one entry per "
                f"sample ({len(w)}), got {h.shape} and {s.shape}"
            )
        out[j] = w[~s].sum(), w[h & ~s].sum(), w[h & s].sum()
    return out


def _weighted(values: list[float], weights: np.ndarray) -> float | None:
    """Mean of ``values`` weighted by ``weights`` (None when they sum to zero)."""
    total = float(np.sum(weights))
    return float(np.dot(values, weights) / total) if total > 0 else None


def evaluate_reconstruction(
    recon: list[np.ndarray],
    truth: list[np.ndarray],
    truth_hidden: list[np.ndarray] | None = None,
    truth_endpoints: list[np.ndarray] | None = None,
    tol_m: float = 0.003,
    end_tol_m: float = 0.010,
    icp_max_correspondence_m: float = 0.01,
    truth_solid: list[np.ndarray] | None = None,
) -> dict:
    """Compare reconstructed cables (ordered polylines, one per found curve) with the truth.

    Reconstructed curves are matched to true cables by least symmetric mean
    distance (Hungarian). Returns ``icp_rmse_m, centerline_mean_m,
    hausdorff_m, completeness, hidden_completeness, topology_ok,
    cable_count`` (aggregates: length-weighted means, maxima),
    ``feelable_completeness`` (the share of what a camera or a pad could
    reach: all but the hidden samples ``truth_solid`` flags, under a solid
    occluder), ``hidden_feelable_completeness`` and
    ``hidden_solid_completeness`` (over each kind of hidden part; None
    where there is none; an unmatched true cable counts 0 in these three),
    ``topology_feelable_ok`` (as ``topology_ok``, but an end that lies under a
    solid occluder is sought where the cable goes under it, the outermost
    sample a pad or a camera could reach: :func:`feelable_ends`) and
    ``per_cable`` (one dict per true cable).
    """
    rec = [np.asarray(r, dtype=np.float64).reshape(-1, 3) for r in recon]
    rec = [r for r in rec if r.shape[0] > 0]
    tru = [np.asarray(t, dtype=np.float64).reshape(-1, 3) for t in truth]
    n_t, n_r = len(tru), len(rec)
    reach = _hidden_lengths(tru, truth_hidden, truth_solid)
    result: dict = {"cable_count": n_r, "true_cable_count": n_t, "per_cable": []}
    if n_r == 0 or n_t == 0:
        zero = [0.0] * n_t
        result.update(
            icp_rmse_m=None,
            centerline_mean_m=None,
            hausdorff_m=None,
            completeness=0.0,
            hidden_completeness=0.0 if truth_hidden else None,
            feelable_completeness=0.0 if n_t else None,
            hidden_feelable_completeness=_weighted(zero, reach[:, 1]),
            hidden_solid_completeness=_weighted(zero, reach[:, 2]),
            topology_ok=n_r == n_t == 0,
            topology_feelable_ok=n_r == n_t == 0,
        )
        return result
    cost = np.zeros((n_r, n_t))
    for i, r in enumerate(rec):
        for j, t in enumerate(tru):
            cost[i, j] = point_to_polyline(r, t).mean() + point_to_polyline(t, r).mean()
    rows, cols = linear_sum_assignment(cost)
    match = dict(zip(cols.tolist(), rows.tolist(), strict=True))
    lengths = np.array([_segment_weights(t).sum() for t in tru])
    topology_ok = n_r == n_t
    topology_feelable_ok = n_r == n_t
    per: list[dict[str, Any]] = []  # one record per true cable (curve_errors + matching)
    for j, t in enumerate(tru):
        hidden = truth_hidden[j] if truth_hidden is not None else None
        solid = truth_solid[j] if truth_solid is not None else None
        if j not in match:
            per.append(
                {
                    "matched": False,
                    "completeness": 0.0,
                    "feelable_completeness": 0.0,
                    "hidden_feelable_completeness": 0.0 if reach[j, 1] > 0 else None,
                    "hidden_solid_completeness": 0.0 if reach[j, 2] > 0 else None,
                    "ends_ok": False,
                    "ends_feelable_ok": False,
                }
            )
            topology_ok = topology_feelable_ok = False
            continue
        r = rec[match[j]]
        e = curve_errors(r, t, hidden, tol_m, solid)
        e["icp_rmse_m"], e["icp_fitness"] = icp_rmse(r, t, icp_max_correspondence_m)
        ends_true = (
            np.asarray(truth_endpoints[j]).reshape(2, 3)
            if truth_endpoints is not None
            else t[[0, -1]]
        )
        ends_rec = r[[0, -1]]
        d_end = _end_errors(ends_rec, ends_true)
        e["end_errors_m"] = d_end.tolist()
        e["ends_ok"] = bool(d_end.max() <= end_tol_m)
        d_feel = _end_errors(ends_rec, feelable_ends(t, ends_true, solid))
        e["feelable_end_errors_m"] = d_feel.tolist()
        e["ends_feelable_ok"] = bool(d_feel.max() <= end_tol_m)
        e["matched"] = True
        e["recon_index"] = match[j]
        topology_ok &= e["ends_ok"]
        topology_feelable_ok &= e["ends_feelable_ok"]
        per.append(e)
    matched = [p for p in per if p["matched"]]
    wts = np.array([lengths[j] for j, p in enumerate(per) if p["matched"]])

    def wmean(key: str) -> float:
        return float(np.sum([p[key] * w for p, w in zip(matched, wts, strict=True)]) / wts.sum())

    hidden_vals = [
        (p["hidden_completeness"], lengths[j])
        for j, p in enumerate(per)
        if p.get("hidden_completeness") is not None
    ]
    result.update(
        icp_rmse_m=wmean("icp_rmse_m"),
        centerline_mean_m=wmean("centerline_mean_m"),
        hausdorff_m=float(max(p["hausdorff_m"] for p in matched)),
        completeness=float(
            np.sum([p["completeness"] * lengths[j] for j, p in enumerate(per)]) / lengths.sum()
        ),
        hidden_completeness=(
            float(sum(v * w for v, w in hidden_vals) / sum(w for _, w in hidden_vals))
            if hidden_vals
            else None
        ),
        feelable_completeness=_weighted(
            [p["feelable_completeness"] or 0.0 for p in per], reach[:, 0]
        ),
        hidden_feelable_completeness=_weighted(
            [p["hidden_feelable_completeness"] or 0.0 for p in per], reach[:, 1]
        ),
        hidden_solid_completeness=_weighted(
            [p["hidden_solid_completeness"] or 0.0 for p in per], reach[:, 2]
        ),
        topology_ok=bool(topology_ok),
        topology_feelable_ok=bool(topology_feelable_ok),
        per_cable=per,
    )
    return result


def _end_errors(ends_rec: np.ndarray, ends_true: np.ndarray) -> np.ndarray:
    """Distances (2,) of a model's two ends from two true ends, in whichever pairing
    makes the larger of the two smaller."""
    d_same = np.linalg.norm(ends_rec - ends_true, axis=1)
    d_swap = np.linalg.norm(ends_rec[::-1] - ends_true, axis=1)
    return d_same if d_same.max() <= d_swap.max() else d_swap


def feelable_ends(
    centerline: np.ndarray, endpoints: np.ndarray, solid: np.ndarray | None
) -> np.ndarray:
    """The two ends (2, 3) of a true cable that a pad or a camera could find: each true
    end, or, where the samples at that end lie under a solid occluder, the first sample
    from that end that does not (where the cable goes under). A cable under a solid
    occluder from end to end keeps its true ends."""
    ends = np.asarray(endpoints, dtype=np.float64).reshape(2, 3).copy()
    if solid is None:
        return ends
    s = np.asarray(solid, dtype=bool)
    pts = np.asarray(centerline, dtype=np.float64)
    if s.shape != (len(pts),) or s.all():
        return ends
    # which true end lies at the centreline's first sample
    first = 0 if np.linalg.norm(ends[0] - pts[0]) <= np.linalg.norm(ends[1] - pts[0]) else 1
    if s[0]:
        ends[first] = pts[int(np.argmax(~s))]
    if s[-1]:
        ends[1 - first] = pts[len(s) - 1 - int(np.argmax(~s[::-1]))]
    return ends


def hidden_boundaries(centerline: np.ndarray, hidden: np.ndarray) -> np.ndarray:
    """Points (B, 3) where a cable disappears from view: the last visible sample
    next to each run of hidden samples (one per side of each hidden part)."""
    h = np.asarray(hidden, dtype=bool)
    pts = np.asarray(centerline, dtype=np.float64)
    out = []
    change = np.flatnonzero(np.diff(h.astype(np.int8)))
    for i in change:
        out.append(pts[i] if not h[i] else pts[i + 1])
    return np.asarray(out).reshape(-1, 3)


def gap_endpoint_errors(
    endpoints: np.ndarray, centerline: np.ndarray, hidden: np.ndarray
) -> np.ndarray:
    """For each place where the cable disappears, the distance (m) to the nearest
    detected endpoint (inf when none was detected)."""
    b = hidden_boundaries(centerline, hidden)
    e = np.asarray(endpoints, dtype=np.float64).reshape(-1, 3)
    if b.shape[0] == 0:
        return np.zeros(0)
    if e.shape[0] == 0:
        return np.full(b.shape[0], np.inf)
    d, _ = cKDTree(e).query(b)
    return d


def mask_iou(pred: np.ndarray, truth: np.ndarray, tolerance_px: int = 2) -> float:
    """IoU of two bool masks where a pixel within ``tolerance_px`` of the other
    mask counts as agreeing: TP = mean of the two tolerant hits, IoU = TP /
    (TP + FP + FN)."""
    p = np.asarray(pred, dtype=bool)
    t = np.asarray(truth, dtype=bool)
    if p.shape != t.shape:
        raise ValueError(f"shape mismatch: prediction {p.shape} vs truth {t.shape}")
    if not p.any() and not t.any():
        return 1.0
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * tolerance_px + 1,) * 2)
    t_d = cv2.dilate(t.astype(np.uint8), k) > 0
    p_d = cv2.dilate(p.astype(np.uint8), k) > 0
    hit_p = int((p & t_d).sum())
    hit_t = int((t & p_d).sum())
    fp = int(p.sum()) - hit_p
    fn = int(t.sum()) - hit_t
    tp = 0.5 * (hit_p + hit_t)
    return float(tp / (tp + fp + fn))


def hidden_runs(hidden: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) sample index of each run of True in ``hidden``."""
    h = np.asarray(hidden, dtype=bool)
    if not h.any():
        return []
    edges = np.diff(np.concatenate([[0], h.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def hidden_part_report(
    endpoints: np.ndarray,
    recon: list[np.ndarray],
    centerline: np.ndarray,
    hidden: np.ndarray,
    covered_tol_m: float = 0.003,
    covered_fraction: float = 0.9,
) -> list[dict]:
    """Per hidden part of one true cable: whether vision reconstructed it anyway
    (``covered``: at least ``covered_fraction`` of it within ``covered_tol_m`` of
    the reconstruction) and the distance from each side where the cable
    disappears (the visible sample next to the run) to the nearest endpoint."""
    pts = np.asarray(centerline, dtype=np.float64)
    e = np.asarray(endpoints, dtype=np.float64).reshape(-1, 3)
    rec = [np.asarray(r, dtype=np.float64).reshape(-1, 3) for r in recon]
    rec = [r for r in rec if r.shape[0]]
    out = []
    for first, last in hidden_runs(hidden):
        part = pts[first : last + 1]
        if rec:
            d = np.min([point_to_polyline(part, r) for r in rec], axis=0)
            covered = bool(np.mean(d <= covered_tol_m) >= covered_fraction)
        else:
            covered = False
        sides = [pts[i] for i in (first - 1, last + 1) if 0 <= i < len(pts)]
        errs = [
            float(np.linalg.norm(e - s, axis=1).min()) if e.shape[0] else float("inf")
            for s in sides
        ]
        out.append({"first": first, "last": last, "covered": covered, "side_errors_m": errs})
    return out
