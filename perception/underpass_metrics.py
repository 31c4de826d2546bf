"""Scores of the samples a 2-D method infers *under* another cable, against labels.

Instance labels of a photo hold only the cable on top at a crossing, so the lower
cable's label is cut there and its skeleton stops short of the cut (and curls into
the cut's corners). A method that carries the lower cable on under the upper one
(``visible`` False, :func:`perception.instances.crossing_layers`) is then off that
skeleton even where it is right. :func:`score_underpasses` checks such hidden
samples against what the labels do say:

- *on another cable*: the hidden sample lies on another cable's label pixel (the
  inference "it passes under that cable" agrees with the photo);
- *joins the right pieces*: the visible samples on both sides of the hidden span
  (the first ones off the other cable's label, past at most ``tol_px`` unlabelled
  pixels of a seam) lie on the matched cable's own label: the span joins two pieces
  of the right cable.

and splits the samples off their matched skeleton (farther than ``tol_px``) by where
they lie, first match wins: on another cable's label; beside a cut (within a radius
plus ``tol_px`` of another cable's label); at a tip (within two radii of an end of
the prediction); on the matched cable's own label elsewhere (self-crossings, strands
merged side by side); on the background (outside every label: off the cable). The
matched skeleton pixels farther than ``tol_px`` from their prediction (what coverage
misses) are split likewise: beside a cut; near an end of the skeleton (two radii
plus ``tol_px``: a tip's skeleton forks into its corners); near a fork of the
skeleton (three radii: a self-crossing's merged strands); elsewhere.

The plain precision (:func:`perception.instance_metrics.score_instances`) is not
changed by this module; :attr:`UnderpassScore.precision_checked` is the plain
precision with each hidden sample scored by the check above instead of its distance
to the cut skeleton.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial import cKDTree

from perception.instance_metrics import densify

OFF_KINDS = ("other_label", "beside_cut", "tip", "own_label", "background")
MISS_KINDS = ("beside_cut", "skeleton_end", "skeleton_fork", "elsewhere")


@dataclass(frozen=True)
class UnderpassScore:
    """Sample counts of one image (1 px apart along each prediction)."""

    n_samples: int  # every prediction's samples (the plain precision's denominator)
    n_on: int  # within tol of the matched skeleton (the plain precision's numerator)
    n_hidden: int  # matched predictions' samples the method marks as not visible
    n_hidden_on: int  # of those, within tol of the matched skeleton all the same
    n_hidden_on_other: int  # hidden, on another cable's label pixel
    n_hidden_joined: int  # hidden, in a span whose two sides lie on the matched label
    n_hidden_agree: int  # hidden and (on the skeleton, or on another label) and joined
    n_spans: int  # hidden spans of matched predictions
    n_spans_joined: int
    n_seen: int  # matched predictions' visible samples
    n_seen_on: int
    off_seen: dict[str, int] = field(default_factory=dict)  # visible samples off, by kind
    off_all: dict[str, int] = field(default_factory=dict)  # every sample off, by kind
    missed: dict[str, int] = field(default_factory=dict)  # matched skeleton px not covered

    @property
    def precision(self) -> float:
        """The plain precision (as :func:`score_instances`)."""
        return self.n_on / max(self.n_samples, 1)

    @property
    def precision_checked(self) -> float:
        """Plain precision with each hidden sample counted on when it agrees with the
        labels (on the skeleton, or on another cable's label in a span that joins two
        pieces of the matched cable), off otherwise; visible samples as plain."""
        on = self.n_on - self.n_hidden_on + self.n_hidden_agree
        return on / max(self.n_samples, 1)


def _skeleton_nodes(pixels: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(ends, forks) ``(u, v)`` of a skeleton given as pixels: 1 and >= 3 neighbours."""
    img = np.zeros(shape, np.uint8)
    img[pixels[:, 1], pixels[:, 0]] = 1
    nb = cv2.filter2D(img, -1, np.ones((3, 3), np.float32), borderType=cv2.BORDER_CONSTANT) - 1
    count = nb[pixels[:, 1], pixels[:, 0]]
    return pixels[count == 1], pixels[count >= 3]


def _near(points: np.ndarray, nodes: np.ndarray, dist: float) -> np.ndarray:
    if nodes.shape[0] == 0:
        return np.zeros(points.shape[0], bool)
    return cKDTree(nodes).query(points)[0] <= dist


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    f = np.concatenate([[False], flags, [False]]).astype(np.int8)
    e = np.flatnonzero(np.diff(f))
    return list(zip(e[::2].tolist(), e[1::2].tolist(), strict=True))


def _flank_label(
    lab: np.ndarray, other: np.ndarray, start: int, step: int, reach: int, seam: int
) -> int | None:
    """The label at the first sample from ``start`` (going ``step``, within ``reach``
    samples) on a cable but not on another cable's label, stepping over at most
    ``seam`` background samples (labels leave a pixel or two unlabelled between two
    cables); 0 when more background comes first, None past the line's end."""
    i, n_background = start, 0
    for _ in range(reach):
        if i < 0 or i >= lab.shape[0]:
            return None
        if lab[i] == 0:
            n_background += 1
            if n_background > seam:
                return 0
        elif not other[i]:
            return int(lab[i])
        i += step
    return None


def score_underpasses(
    predictions: list[np.ndarray],
    hidden: list[np.ndarray],
    truths: list[np.ndarray],
    labels: np.ndarray,
    label_ids: list[int],
    matches: list[tuple[int, int]],
    radius_px: float,
    tol_px: float = 3.0,
) -> UnderpassScore:
    """Check the hidden samples of matched predictions against the labels.

    ``predictions``: ordered (N, 2) ``(u, v)`` polylines; ``hidden``: per prediction a
    bool per vertex (True: inferred under another cable); ``truths``: per labelled
    cable its skeleton pixels (M, 2) ``(u, v)``; ``labels``: (H, W) int label image;
    ``label_ids[j]``: the label of truth j; ``matches``: (prediction, truth) pairs
    (:attr:`InstanceScore.matches`); ``radius_px``: the cables' half-width.
    """
    lab_img = np.asarray(labels)
    if lab_img.ndim != 2:
        raise ValueError(f"labels must be 2-D (H, W), got shape {lab_img.shape}")
    if len(hidden) != len(predictions) or len(label_ids) != len(truths):
        raise ValueError("one hidden array per prediction and one label id per truth")
    if not np.isfinite(radius_px) or radius_px <= 0:
        raise ValueError(f"radius_px must be finite and > 0, got {radius_px}")
    h, w = lab_img.shape
    r = float(radius_px)
    reach = int(np.ceil(3 * r)) + 4
    tip_n = int(np.ceil(2 * r))
    seam = int(np.ceil(tol_px))
    kinds = {k: 0 for k in OFF_KINDS}
    off_seen, off_all = dict(kinds), dict(kinds)
    missed = {k: 0 for k in MISS_KINDS}
    n_samples = n_on = 0
    c = dict(hid=0, hid_on=0, other=0, joined=0, agree=0, spans=0, spans_j=0, seen=0, seen_on=0)
    dense_all = {}
    for i, p in enumerate(predictions):
        if np.asarray(p).size >= 2:
            dense_all[i] = densify(p, 1.0, hidden[i])
            n_samples += dense_all[i][0].shape[0]
    trees = [cKDTree(np.asarray(t, float).reshape(-1, 2)) for t in truths]
    for i, j in matches:
        pts, hid = dense_all[i]
        d = trees[j].query(pts)[0]
        on = d <= tol_px
        n_on += int(on.sum())
        uv = np.clip(np.rint(pts).astype(int), 0, [w - 1, h - 1])
        lab = lab_img[uv[:, 1], uv[:, 0]]
        other = (lab != 0) & (lab != label_ids[j])
        others_mask = ((lab_img != 0) & (lab_img != label_ids[j])).astype(np.uint8)
        near_other = np.zeros(pts.shape[0], bool)
        truth = np.asarray(truths[j]).reshape(-1, 2).astype(int)
        miss = truth[cKDTree(pts).query(truth)[0] > tol_px]
        miss_cut = np.zeros(miss.shape[0], bool)
        if others_mask.any():
            dist = cv2.distanceTransform(1 - others_mask, cv2.DIST_L2, 5)
            near_other = dist[uv[:, 1], uv[:, 0]] <= r + tol_px
            miss_cut = dist[miss[:, 1], miss[:, 0]] <= r + tol_px
        if miss.shape[0]:
            ends, forks = _skeleton_nodes(truth, (h, w))
            miss_kind = np.select(
                [miss_cut, _near(miss, ends, 2 * r + tol_px), _near(miss, forks, 3 * r)],
                [0, 1, 2],
                default=3,
            )
            for k, name in enumerate(MISS_KINDS):
                missed[name] += int((miss_kind == k).sum())
        joined = np.zeros(pts.shape[0], bool)
        for a, b in _runs(hid):
            c["spans"] += 1
            left = _flank_label(lab, other, a - 1, -1, reach, seam)
            right = _flank_label(lab, other, b, 1, reach, seam)
            if left == label_ids[j] and right == label_ids[j]:
                joined[a:b] = True
                c["spans_j"] += 1
        c["hid"] += int(hid.sum())
        c["hid_on"] += int((hid & on).sum())
        c["other"] += int((hid & other).sum())
        c["joined"] += int((hid & joined).sum())
        c["agree"] += int((hid & joined & (on | other)).sum())
        c["seen"] += int((~hid).sum())
        c["seen_on"] += int((~hid & on).sum())
        idx = np.arange(pts.shape[0])
        at_tip = (idx < tip_n) | (idx >= pts.shape[0] - tip_n)
        kind = np.select([other, near_other, at_tip, lab == label_ids[j]], [0, 1, 2, 3], default=4)
        for k, name in enumerate(OFF_KINDS):
            sel = ~on & (kind == k)
            off_all[name] += int(sel.sum())
            off_seen[name] += int((sel & ~hid).sum())
    return UnderpassScore(
        n_samples,
        n_on,
        c["hid"],
        c["hid_on"],
        c["other"],
        c["joined"],
        c["agree"],
        c["spans"],
        c["spans_j"],
        c["seen"],
        c["seen_on"],
        off_seen,
        off_all,
        missed,
    )
