"""Crossing-aware tracing of a skeleton into ordered pixel chains (mBEST style).

Written with numpy/scipy (no skan): junction pixels are found by a 3 × 3
neighbour count; the skeleton around them is cut away, leaving *branches*
(simple pixel paths) whose ends either are free (cable ends) or touch a
*crossing* (a cluster of junction pixels). Spurs are pruned, pairs of
Y-junctions joined by a short branch are merged into one X-crossing, and at
each crossing the branch ends are paired so that the summed bending is least.
Paired ends are bridged by a cubic Hermite curve and the branches walked
from a free end give one chain per cable curve, so a cable that crosses itself,
even at a shallow angle, stays one chain with its two true ends.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from perception.pixels import as_uint8, nonzero_rc
from perception.skeleton import bounding_box


@dataclass(frozen=True)
class SkeletonTrace:
    """Chains of one skeleton, each ordered end to end, in pixel ``(u, v)``.

    ``bridged[i]`` flags the samples of chain i that are not skeleton pixels:
    interpolated across a crossing, or extended from a free end of the
    skeleton to the cable's tip (about a half-width, more through a fork).
    """

    chains: list[np.ndarray]  # each (N, 2) float (u, v)
    bridged: list[np.ndarray]  # each (N,) bool
    crossings: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (C, 2) (u, v)


@dataclass
class _Branch:
    path: np.ndarray  # (N, 2) int (row, col), ordered
    cluster: list[int]  # cluster id at end 0 and end 1, -1 when free
    steps: np.ndarray  # (N - 1,) the path's _step_lengths (walked back: the same, reversed)
    alive: bool = True

    @functools.cached_property
    def steps_back(self) -> np.ndarray:
        """:attr:`steps` of the path walked from its end 1 (a contiguous copy: summed in
        that order)."""
        return self.steps[::-1].copy()

    @functools.cached_property
    def length(self) -> float:
        """Arc length (px) of the path: the sum of its steps, measured once."""
        return float(self.steps.sum()) if self.path.shape[0] >= 2 else 0.0

    def end_pose(self, end: int, direction_px: float) -> _Pose:
        """:func:`_end_pose` of the path at ``end``, from the steps measured once."""
        return _end_pose(self.path, end, direction_px, self.steps)


def _neighbour_counts(mask: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The number of set 8-neighbours (outside the image: none) of the pixels (rows,
    cols) of a bool or 0/1 mask: eight gathers at those pixels, not a filter over the
    whole image (what a 3 x 3 ring filter gives there)."""
    pad = cv2.copyMakeBorder(as_uint8(mask), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    w = pad.shape[1]
    at = (np.asarray(rows, dtype=np.intp) + 1) * w + np.asarray(cols, dtype=np.intp) + 1
    ring = np.array([-w - 1, -w, -w + 1, -1, 1, w - 1, w, w + 1], dtype=np.intp)
    return pad.ravel()[ring[:, None] + at].sum(axis=0, dtype=np.uint8)  # (8, N) gathered


def _dilate_pixels(
    shape: tuple[int, int], rows: np.ndarray, cols: np.ndarray, kernel: np.ndarray
) -> np.ndarray:
    """``cv2.dilate`` of the image holding only pixels (rows, cols) by ``kernel``
    (anchor at its centre), stamped at those pixels instead of swept over the image."""
    kr, kc = np.nonzero(kernel)
    dr, dc = (kernel.shape[0] // 2) - kr, (kernel.shape[1] // 2) - kc  # reflected, as dilate
    out = np.zeros(shape, np.uint8)
    if rows.size * kr.size > out.size // 4:  # many pixels: the sweep is cheaper
        out[rows, cols] = 1
        return cv2.dilate(out, kernel)
    r = (rows[:, None] + dr[None, :]).ravel()
    c = (cols[:, None] + dc[None, :]).ravel()
    ok = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
    out[r[ok], c[ok]] = 1
    return out


def _branch_paths(branch_mask: np.ndarray) -> list[np.ndarray]:
    """Ordered pixel path (row, col) of each 8-connected simple branch.

    OpenCV's border following (``findContours``, no approximation) walks a
    one-pixel-wide open path there and back; the walk from one end pixel (one
    neighbour) to the other is the path, in order. A closed loop is walked once.
    """
    m = as_uint8(branch_mask)  # (findContours leaves its input as it is)
    if not m.any():
        return []
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    walked = (
        np.concatenate([c[:, 0, ::-1] for c in contours]) if contours else np.zeros((0, 2), int)
    )
    nb_all = _neighbour_counts(m, walked[:, 0], walked[:, 1])  # at the contours' pixels only
    start = 0
    paths = []
    walks = []  # (index in paths) of the walks between two ends
    for c in contours:
        rc = c[:, 0, ::-1]  # (K, 2) row, col
        nb = nb_all[start : start + rc.shape[0]]
        start += rc.shape[0]
        if rc.shape[0] <= 2:
            paths.append(rc[:1] if rc.shape[0] == 1 or (rc[0] == rc[-1]).all() else rc)
            continue
        ends = np.flatnonzero(nb <= 1)
        if ends.size == 0:  # a closed loop
            paths.append(rc)
            continue
        e0 = int(ends[0])
        if ends.size == 1:  # a single pixel or a degenerate path
            paths.append(rc[e0 : e0 + 1])
            continue
        other = int((ends[1] - ends[0]) % rc.shape[0])
        # the walk from end e0 to the other end, wrapping round the contour's start
        walk = rc[e0 : e0 + other + 1]
        if walk.shape[0] < other + 1:
            walk = np.concatenate([walk, rc[: other + 1 - walk.shape[0]]])
        walks.append(len(paths))
        paths.append(walk)
    for k in _with_corners([paths[k] for k in walks]):
        paths[walks[k]] = _shortcut(paths[walks[k]])
    return _raster_ordered(paths, m.shape[1])


def _with_corners(walks: list[np.ndarray]) -> list[int]:
    """Which walks have a pixel :func:`_shortcut` may drop (its two neighbours along
    the walk touch), found in one pass over all walks (a skeleton's seldom have)."""
    long = [k for k, w in enumerate(walks) if w.shape[0] >= 3]
    if not long:
        return []
    walked = np.concatenate([walks[k] for k in long])
    sizes = np.array([walks[k].shape[0] for k in long])
    starts = np.cumsum(sizes) - sizes
    corner = np.abs(walked[2:] - walked[:-2]).max(axis=1) <= 1  # [g]: pixel g + 1 may go
    corner[np.concatenate([starts[1:] - 2, starts[1:] - 1])] = False  # across two walks
    found = np.logical_or.reduceat(corner, starts)
    return [long[k] for k in np.flatnonzero(found).tolist()]


def _shortcut(path: np.ndarray) -> np.ndarray:
    """Drop the pixels a walk visits needlessly (their two neighbours along it touch
    each other: a corner of a staircase), as the shortest path would."""
    if path.shape[0] < 3:
        return path
    skip = np.abs(path[2:] - path[:-2]).max(axis=1) <= 1
    if not skip.any():
        return path
    keep = np.ones(path.shape[0], dtype=bool)
    pts = path.tolist()
    # walk the candidates only (skip[i - 1]); every other pixel is kept
    last_kept = 0
    prev = 0
    for i in (np.flatnonzero(skip) + 1).tolist():
        if i - 1 > prev:  # the pixel before is no candidate: kept
            last_kept = i - 1
        (r1, c1), (r0, c0) = pts[i + 1], pts[last_kept]
        if abs(r1 - r0) <= 1 and abs(c1 - c0) <= 1:
            keep[i] = False
        else:
            last_kept = i
        prev = i
    return path[keep]


def _raster_ordered(paths: list[np.ndarray], width: int) -> list[np.ndarray]:
    """Paths in the raster order of their first pixel, each running from the end
    farther along it from that pixel (a stable order, independent of how they
    were found). The first pixels of all paths are found in one pass."""
    if not paths:
        return []
    sizes = np.array([p.shape[0] for p in paths])
    starts = np.cumsum(sizes) - sizes
    walked = np.concatenate(paths)
    total = walked.shape[0]
    flat = walked[:, 0].astype(np.int64) * width + walked[:, 1]
    # the raster-first pixel of each path, the first along it of equal ones (argmin's)
    first = np.minimum.reduceat(flat * total + np.arange(total), starts)
    flat_first, at = np.divmod(first, total)
    moves = (walked[np.minimum(starts + 1, total - 1)] != walked[starts]).any(axis=1)
    steps = np.hypot(*np.diff(walked, axis=0).T)  # along each path (and across two: unused)
    keyed = []
    for p, i, f, moved, start in zip(
        paths,
        (at - starts).tolist(),
        flat_first.tolist(),
        moves.tolist(),
        starts.tolist(),
        strict=True,
    ):
        if p.shape[0] > 1 and i == 0 and moved:
            p = p[::-1]  # the arc length is 0 at that pixel and positive at the far end
        elif 0 < i < p.shape[0] - 1:  # (at the last pixel the path already runs to it)
            s = np.cumsum(steps[start : start + p.shape[0] - 1])  # the arc length at 1..
            if s[i - 1] < s[-1] - s[i - 1]:
                p = p[::-1]
        keyed.append((f, p))
    keyed.sort(key=lambda kp: kp[0])
    return [p for _, p in keyed]


def _touching_labels(labels: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Label of the region each branch end pixel (row, col) touches: the nearest
    labelled pixel in its 3 x 3, else 5 x 5, neighbourhood (the first in raster order
    of those equally near; 0 when none), so a short branch between two close junctions
    gets both of them. All ends at once."""
    h, w = labels.shape
    found = np.zeros(pixels.shape[0], labels.dtype)
    for dr, dc, d2 in _NEAREST_FIRST:
        r = pixels[:, :1] + dr
        c = pixels[:, 1:] + dc
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        near = np.where(inside, labels[r.clip(0, h - 1), c.clip(0, w - 1)], 0)
        k = np.argmin(np.where(near > 0, d2, np.inf), axis=1)  # the first of the nearest
        found = np.where(found > 0, found, near[np.arange(near.shape[0]), k])
    return found


def _window_offsets(half: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(row, col) offsets of a (2 half + 1)^2 window in raster order, and their squared
    lengths."""
    dr, dc = (a.ravel() for a in np.mgrid[-half : half + 1, -half : half + 1])
    return dr, dc, (dr * dr + dc * dc).astype(float)


_NEAREST_FIRST = (_window_offsets(1), _window_offsets(2))  # the 3 x 3, then the 5 x 5


def _junction_regions(junction: np.ndarray, cut_radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Regions around the junction pixels: their dilation by a disk of ``cut_radius``,
    one label per 8-connected piece (0 outside, 1..n), and the (n, 2) (row, col)
    centroid of each."""
    labels, cents, _ = _regions_around(junction.shape, *nonzero_rc(junction), cut_radius)
    return labels, cents


def _regions_around(
    shape: tuple[int, int], rows: np.ndarray, cols: np.ndarray, cut_radius: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_junction_regions` of the junction pixels (rows, cols), and the flat
    indices of the region pixels. The pieces come from the junction pixels, not from
    labelling the image: two disks touch (8-connected) when their centres are apart by
    an offset of the disk dilated by itself and a 3 x 3 square; a piece whose disks
    the image's edge cuts is checked by labelling its own small window. (Which label
    a piece gets is not OpenCV's order; nothing downstream depends on it.)"""
    disk, dr, dc = _disk_offsets(cut_radius)
    if rows.size > 400:  # many junction pixels: label the image
        region = _dilate_pixels(shape, rows, cols, disk)
        n, labels = cv2.connectedComponents(region, connectivity=8)
        flat = np.flatnonzero(region)
        return labels, _centroids(labels, flat, shape[1], n), flat
    h, w = shape
    labels = np.zeros(shape, np.int32)
    if rows.size == 0:
        return labels, np.zeros((0, 2)), np.zeros(0, np.intp)
    n, group_of = _touching_groups(rows, cols, _touch_table(cut_radius))
    r = rows[:, None] + dr[None, :]
    c = cols[:, None] + dc[None, :]
    ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    flat, first = np.unique((r * w + c)[ok], return_index=True)
    lab = np.broadcast_to(group_of[:, None], r.shape)[ok][first]
    size = np.bincount(group_of, minlength=n + 1)
    clipped = ~ok.all(axis=1) & (size[group_of] > 1)
    # disks cut by the edge: the group may be pieces; label its window
    for k in np.unique(group_of[clipped]).tolist() if clipped.any() else []:
        pieces = _split_window(flat[lab == k], w)
        for piece in pieces[1:]:
            n += 1
            lab[np.isin(flat, piece)] = n
    labels.ravel()[flat] = lab
    return labels, _centroids(labels, flat, w, n + 1), flat


@functools.cache
def _disk_offsets(cut_radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The disk of ``cut_radius`` (OpenCV's ellipse) and the (row, col) offsets from a
    centre to its pixels, in raster order (cached: shared by every call)."""
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * cut_radius + 1,) * 2)
    kr, kc = np.nonzero(disk)
    offsets = (disk, cut_radius - kr, cut_radius - kc)
    for a in offsets:
        a.flags.writeable = False
    return offsets


def _centroids(labels: np.ndarray, flat: np.ndarray, width: int, n: int) -> np.ndarray:
    """(n - 1, 2) (row, col) centroid of labels 1..n-1 over the pixels ``flat``
    (sums of integer coordinates: exact in any order)."""
    lab = labels.ravel()[flat]
    rows = flat // width
    cols = flat - rows * width
    area = np.bincount(lab, minlength=n)[1:]
    cents = np.column_stack(
        [
            np.bincount(lab, rows, minlength=n)[1:] / area,
            np.bincount(lab, cols, minlength=n)[1:] / area,
        ]
    )
    return cents.reshape(-1, 2)


@functools.cache
def _touch_table(cut_radius: int) -> np.ndarray:
    """Bool (4R + 3)^2 table, centre at (2R + 1, 2R + 1): the offsets between two disk
    centres at which the disks overlap or touch (8-connected)."""
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * cut_radius + 1,) * 2)
    size = 4 * cut_radius + 3
    img = np.zeros((size, size), np.uint8)
    img[cut_radius + 1 : 3 * cut_radius + 2, cut_radius + 1 : 3 * cut_radius + 2] = disk
    table = cv2.dilate(cv2.dilate(img, disk), np.ones((3, 3), np.uint8)) > 0
    table.flags.writeable = False  # cached: shared by every call
    return table


def _touching_groups(
    rows: np.ndarray, cols: np.ndarray, table: np.ndarray
) -> tuple[int, np.ndarray]:
    """The number of groups of junction pixels whose disks touch (transitively), and
    each pixel's group, 1..n, numbered in the order of the groups' first pixels."""
    half = table.shape[0] // 2
    dr = rows[None, :] - rows[:, None]
    dc = cols[None, :] - cols[:, None]
    near = (np.abs(dr) <= half) & (np.abs(dc) <= half)
    ii, jj = np.nonzero(near)
    touch = table[dr[ii, jj] + half, dc[ii, jj] + half] & (ii < jj)
    # a union-find in plain Python: a few tens of pairs (scipy's csgraph costs ~0.5 ms)
    parent = list(range(rows.size))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in zip(ii[touch].tolist(), jj[touch].tolist(), strict=True):
        a, b = find(i), find(j)
        if a != b:
            parent[max(a, b)] = min(a, b)
    number: dict[int, int] = {}
    group = [number.setdefault(find(i), len(number) + 1) for i in range(rows.size)]
    return len(number), np.asarray(group, np.int32)


def _split_window(flat: np.ndarray, width: int) -> list[np.ndarray]:
    """The 8-connected pieces of the pixels ``flat`` (flat indices, image ``width``
    wide), labelled on their bounding box."""
    rows = flat // width
    cols = flat - rows * width
    r0, c0 = int(rows.min()), int(cols.min())
    win = np.zeros((int(rows.max()) - r0 + 1, int(cols.max()) - c0 + 1), np.uint8)
    win[rows - r0, cols - c0] = 1
    n, lab = cv2.connectedComponents(win, connectivity=8)
    if n <= 2:
        return [flat]
    at = lab[rows - r0, cols - c0]
    return [flat[at == k] for k in range(1, n)]


def _other_label(labels: np.ndarray, path: np.ndarray, label: int) -> int:
    """A region label other than ``label`` in the 5 x 5 neighbourhood of a path's
    pixels (0 when none)."""
    for rc in path:
        win = labels[max(0, rc[0] - 2) : rc[0] + 3, max(0, rc[1] - 2) : rc[1] + 3]
        found = win[(win > 0) & (win != label)]
        if found.size:
            return int(found[0])
    return 0


_SQRT_OF_INT = np.sqrt(np.arange(9.0))  # the length of an integer step (dr, dc), |d| <= 2


def _step_lengths(path: np.ndarray) -> np.ndarray:
    """Length (px) of each step of a pixel path: ``norm(diff(path.astype(float)))``;
    for an integer path with steps of at most 2 px, read from a table (the same
    correctly rounded square roots, without the float arrays)."""
    d = np.diff(path, axis=0)
    if path.dtype.kind in "iu" and d.shape[0]:
        sq = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
        if int(sq.max()) <= 8:
            return _SQRT_OF_INT[sq]
    return np.linalg.norm(d.astype(float), axis=1)


def _steps_of_paths(paths: list[np.ndarray]) -> list[np.ndarray]:
    """:func:`_step_lengths` of each path, read from the table in one pass over all the
    paths' steps (path by path where a path is not integer or has a longer step)."""
    if not paths or any(p.dtype.kind != "i" for p in paths):
        return [_step_lengths(p) for p in paths]
    walked = np.concatenate(paths)
    d = np.diff(walked, axis=0)
    sq = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    sizes = np.array([p.shape[0] for p in paths])
    ends = np.cumsum(sizes)
    sq[ends[:-1] - 1] = 0  # the step from one path to the next is none
    if int(sq.max(initial=0)) > 8:
        return [_step_lengths(p) for p in paths]
    steps = _SQRT_OF_INT[sq]
    starts = ends - sizes
    return [steps[a : b - 1] for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]


def _end_pose(
    path: np.ndarray, end: int, direction_px: float, steps: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """End position (row, col) and unit direction pointing *out* of the branch there:
    from the pixel ``direction_px`` of arc length before the end (``steps``: the
    path's :func:`_step_lengths`, when the caller has them)."""
    n = path.shape[0]
    tip_at = n - 1 if end == 1 else 0
    inner_at = tip_at
    if n > 1:
        if steps is None:
            steps = _step_lengths(path)
        # arc length along the walk out (from the other end), summed in that order
        s = np.cumsum(steps if end == 1 else steps[::-1])
        back = float(s[-1]) - direction_px
        k = 0 if back <= 0.0 else 1 + int(np.searchsorted(s, back))  # index along the walk
        inner_at = k if end == 1 else n - 1 - k
    if path.dtype.kind in "iu":  # integer coordinates: exact, as np.linalg.norm
        (r0, c0), (r1, c1) = path[tip_at].tolist(), path[inner_at].tolist()
        d0, d1 = float(r0 - r1), float(c0 - c1)
        nrm = math.sqrt(d0 * d0 + d1 * d1)
        tip = np.array([r0, c0], dtype=float)
        return tip, (np.array([d0 / nrm, d1 / nrm]) if nrm > 0 else np.zeros(2))
    tip = path[tip_at].astype(float)
    d = tip - path[inner_at].astype(float)
    nrm = float(np.linalg.norm(d))
    return tip, (d / nrm if nrm > 0 else np.zeros(2))


def _angle(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> float:
    """Angle (rad) between two 2-D vectors (arrays or, cheaper to index, tuples);
    pi / 2 when either is zero."""
    na, nb = math.hypot(a[0], a[1]), math.hypot(b[0], b[1])
    if na == 0 or nb == 0:
        return np.pi / 2
    return math.acos(max(-1.0, min(1.0, float(a[0] * b[0] + a[1] * b[1]) / (na * nb))))


def _bend(pa: _Pair, da: _Pair, pb: _Pair, db: _Pair) -> float:
    """Summed turning (rad) going out of end a, along the chord, into end b (2-D
    points and directions as tuples of floats)."""
    chord = (pb[0] - pa[0], pb[1] - pa[1])
    into_b = (-db[0], -db[1])
    if chord[0] * chord[0] + chord[1] * chord[1] < 1.0:  # (ends are pixels: exact)
        return _angle(da, into_b)
    return _angle(da, chord) + _angle(chord, into_b)


def _best_pairing(costs: list[list[float]], unpaired_cost: float) -> list[tuple[int, int]]:
    """Minimum-cost matching of k ends (each paired or left alone), exhaustive for k ≤ 8;
    ``costs``: the k x k pair costs (nested lists: cheap to index)."""
    k = len(costs)
    if k > 8:  # greedy fallback
        pairs, used = [], set()
        for flat in np.argsort(np.array(costs), axis=None):
            i, j = divmod(int(flat), k)
            if i < j and i not in used and j not in used and costs[i][j] < 2 * unpaired_cost:
                pairs.append((i, j))
                used |= {i, j}
        return pairs

    best: tuple[float, list[tuple[int, int]]] = (np.inf, [])

    def rec(rest: tuple[int, ...], acc: float, chosen: list[tuple[int, int]]) -> None:
        nonlocal best
        if acc >= best[0]:
            return
        if not rest:
            best = (acc, list(chosen))
            return
        i, others = rest[0], rest[1:]
        rec(others, acc + unpaired_cost, chosen)
        for j in others:
            chosen.append((i, j))
            rec(tuple(x for x in others if x != j), acc + costs[i][j], chosen)
            chosen.pop()

    rec(tuple(range(k)), 0.0, [])
    return best[1]


def _runs_into(
    branches: list[_Branch],
    bi: int,
    end: int,
    find: Callable[[int], int],
    direction_px: float,
    max_angle_rad: float,
) -> bool:
    """Whether the other live branches at the junction at ``end`` of branch ``bi`` are
    two, and both continue smoothly into it (their direction into the junction within
    ``max_angle_rad`` of the branch's direction out of it)."""
    c = find(branches[bi].cluster[end])
    _, u = branches[bi].end_pose(end, direction_px)
    others = [
        (k, e)
        for k, b in enumerate(branches)
        if b.alive and k != bi
        for e in (0, 1)
        if b.cluster[e] >= 0 and find(b.cluster[e]) == c
    ]
    if len(others) != 2:
        return False
    for k, e in others:
        _, d = branches[k].end_pose(e, direction_px)
        if _angle(d, -u) > max_angle_rad:
            return False
    return True


def _hermite(pa: np.ndarray, da: np.ndarray, pb: np.ndarray, db: np.ndarray) -> np.ndarray:
    """Cubic Hermite samples (≈1 px apart) from pa leaving along da to pb arriving along -db."""
    chord = float(np.linalg.norm(pb - pa))
    basis = _hermite_basis(max(2, int(np.ceil(chord)) + 1))
    # h00 pa + h10 m0 + h01 pb + h11 m1, m0 = da chord, m1 = -db chord: the four terms
    # in one product, summed over the first axis in that order (as the expression adds)
    terms = np.array((pa, da * chord, pb, -db * chord))[:, None, :]
    return (basis * terms).sum(axis=0)


@functools.cache
def _hermite_basis(n: int) -> np.ndarray:
    """The four cubic Hermite basis functions h00, h10, h01, h11, (4, n - 2, 1), at the
    inner of n evenly spaced parameters in [0, 1] (computed once per n: bridges repeat
    lengths)."""
    t = np.linspace(0.0, 1.0, n)[1:-1, None]
    t2, t3 = t**2, t**3
    basis = np.array((2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2))
    basis.flags.writeable = False  # cached: shared by every call
    return basis


def trace_skeleton(
    skel: np.ndarray,
    radius_px: float = 4.0,
    crossing_merge_px: float | None = None,
    spur_length_px: float | None = None,
    direction_px: float | None = None,
    max_bend_rad: float = 2.0,
    shallow_merge_px: float | None = None,
    shallow_angle_rad: float = np.deg2rad(50.0),
) -> SkeletonTrace:
    """Trace a bool skeleton into ordered chains through crossings.

    ``radius_px`` is the cable half-width in pixels; by default, pairs of
    junctions closer than ``14 * radius_px`` merge into one crossing (mBEST),
    spurs shorter than ``2 * radius_px + 3`` are pruned and end directions are
    measured over ``4 * radius_px + 6`` pixels. Ends at a crossing are paired
    only when their summed bending is below ``max_bend_rad``. Two Y-junctions up to
    ``shallow_merge_px`` apart (default ``60 * radius_px``) are one crossing when the
    other branches at both run into the branch joining them within
    ``shallow_angle_rad``: a crossing at a shallow angle.
    """
    skel = np.asarray(skel, dtype=bool)
    box = bounding_box(skel)
    if box is None:
        return SkeletonTrace([], [])
    pad = 4
    r0, c0 = max(0, box[0] - pad), max(0, box[1] - pad)
    crop = np.ascontiguousarray(skel[r0 : box[2] + pad + 1, c0 : box[3] + pad + 1])  # one copy
    trace = _trace(
        crop,
        radius_px,
        crossing_merge_px,
        spur_length_px,
        direction_px,
        max_bend_rad,
        shallow_merge_px,
        shallow_angle_rad,
    )
    shift = np.array([c0, r0], dtype=float)
    return SkeletonTrace(
        [c + shift for c in trace.chains],
        trace.bridged,
        trace.crossings + shift if trace.crossings.size else trace.crossings,
    )


def _trace(
    skel: np.ndarray,
    radius_px: float,
    crossing_merge_px: float | None,
    spur_length_px: float | None,
    direction_px: float | None,
    max_bend_rad: float,
    shallow_merge_px: float | None,
    shallow_angle_rad: float,
) -> SkeletonTrace:
    r = max(1.0, float(radius_px))
    if shallow_merge_px is None:
        shallow_merge_px = 60.0 * r
    merge_px = 14.0 * r if crossing_merge_px is None else crossing_merge_px
    spur_px = 2.0 * r + 3.0 if spur_length_px is None else spur_length_px
    dir_px = 4.0 * r + 6.0 if direction_px is None else direction_px

    graph, centroids, regions = _skeleton_graph(skel, r)
    graph.prune_spurs(spur_px)
    graph.keep_short_pieces(skel, regions)
    tip_through = graph.free_fork_tips(centroids)
    graph.merge_crossings(merge_px, shallow_merge_px, dir_px, shallow_angle_rad)
    partner, poses, crossings = _pair_ends(graph.branches, dir_px, max_bend_rad)
    walker = _ChainWalker(graph.branches, partner, poses, tip_through, r, dir_px)
    chains, bridged = walker.walk_all()
    cross = np.asarray(crossings) if crossings else np.zeros((0, 2))
    return SkeletonTrace(chains, bridged, cross)


class _UnionFind:
    """Disjoint sets of 0..n-1 (path halving)."""

    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        parent = self.parent
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(self, a: int, b: int) -> None:
        self.parent[self.find(a)] = self.find(b)


def _longest_path(pixels: np.ndarray) -> np.ndarray:
    """The longest shortest path (row, col), in 8-connected steps, between two pixels of a
    small connected set (K, 2): the far end of a breadth-first search from any pixel, then
    the path to the far end of a search from there."""
    index = {(int(r), int(c)): i for i, (r, c) in enumerate(pixels.tolist())}
    steps = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]

    def search(start: int) -> tuple[int, list[int]]:
        came = [-2] * len(pixels)
        came[start] = -1
        queue, last = [start], start
        for i in queue:  # (the list grows while it is walked: a FIFO)
            last = i
            r, c = pixels[i]
            for dr, dc in steps:
                j = index.get((int(r) + dr, int(c) + dc))
                if j is not None and came[j] == -2:
                    came[j] = i
                    queue.append(j)
        return last, came

    far, _ = search(0)
    end, came = search(far)
    path = [end]
    while came[path[-1]] >= 0:
        path.append(came[path[-1]])
    return pixels[path[::-1]]


class _Graph(_UnionFind):
    """Branches between crossing regions, with a union-find over the regions (Y pairs
    merged into one X-crossing share a root)."""

    def __init__(self, branches: list[_Branch], n_regions: int) -> None:
        super().__init__(n_regions)
        self.branches = branches
        self.n_regions = n_regions

    def degrees(self) -> np.ndarray:
        """Live branch ends at each (merged) crossing region."""
        deg = np.zeros(max(self.n_regions, 1), dtype=int)
        for br in self.branches:
            if br.alive:
                for c in br.cluster:
                    if c >= 0:
                        deg[self.find(c)] += 1
        return deg

    def prune_spurs(self, spur_px: float) -> None:
        """1. Prune spurs (a free end and a short length) and short loops on one junction."""
        for br in self.branches:
            c0, c1 = br.cluster
            length = br.length
            if ((c0 < 0) != (c1 < 0) and length < spur_px) or (
                c0 >= 0 and c0 == c1 and length < 2.0 * spur_px
            ):
                br.alive = False

    def keep_short_pieces(self, skel: np.ndarray, labels: np.ndarray) -> None:
        """1b. A piece of skeleton left with no live branch (all of them spurs or short
        loops, or none at all: the junction regions cover it) is a short stretch of cable,
        not noise: 10 mm of a cable seen beyond a box, whose skeleton forks at both ends.
        Its longest pixel path becomes one branch, free at both ends."""
        n = self.n_regions
        if n == 0:
            return
        pieces = _UnionFind(n)
        for br in self.branches:
            if br.cluster[0] >= 0 and br.cluster[1] >= 0:
                pieces.union(br.cluster[0], br.cluster[1])
        piece_of = np.array([pieces.find(k) for k in range(n)])
        members: dict[int, list[_Branch]] = {}
        live: set[int] = set()
        for br in self.branches:
            ends = [c for c in br.cluster if c >= 0]
            if ends:
                k = int(piece_of[ends[0]])
                members.setdefault(k, []).append(br)
                if br.alive:
                    live.add(k)
        lost = set(piece_of.tolist()) - live
        if not lost:
            return
        rows, cols = nonzero_rc(skel)
        at = labels[rows, cols] - 1
        region_piece = np.where(at >= 0, piece_of[np.maximum(at, 0)], -1)
        for k in sorted(lost):
            own = region_piece == k
            pixels = np.concatenate(
                [np.column_stack([rows[own], cols[own]])] + [br.path for br in members.get(k, [])]
            )
            path = _longest_path(pixels)
            if path.shape[0] >= 2:
                self.branches.append(_Branch(path, [-1, -1], _step_lengths(path)))

    def free_fork_tips(self, centroids: np.ndarray) -> dict[tuple[int, int], np.ndarray]:
        """2. A junction left with one branch (e.g. the fork at a blunt cable tip) is an
        end: that branch end becomes free; returns (branch, end) -> the junction's centroid,
        through which the branch is later extended to the tip."""
        deg = self.degrees()
        tip_through: dict[tuple[int, int], np.ndarray] = {}
        for bi, br in enumerate(self.branches):
            for e in (0, 1):
                c = br.cluster[e]
                if c >= 0 and deg[self.find(c)] == 1 and br.alive:
                    tip_through[(bi, e)] = np.asarray(centroids[c], dtype=float)
                    br.cluster[e] = -1
        return tip_through

    def merge_crossings(
        self, merge_px: float, shallow_merge_px: float, dir_px: float, shallow_angle_rad: float
    ) -> None:
        """3. Two Y-junctions joined by a short branch are one X-crossing (mBEST); so are
        two joined by a longer one (up to ``shallow_merge_px``) when both other branches
        at each junction run into it smoothly: two cables crossing at a shallow angle,
        whose masks merge along the way (a cable ending against another's side, a T, does
        not). The joining branch dies; every branch end then names its merged region."""
        find, branches = self.find, self.branches
        deg = self.degrees()
        for bi, br in enumerate(branches):
            c0, c1 = br.cluster
            if not (
                br.alive
                and c0 >= 0
                and c1 >= 0
                and find(c0) != find(c1)
                and deg[find(c0)] == 3
                and deg[find(c1)] == 3
            ):
                continue
            length = br.length
            if length >= merge_px and not (
                length < shallow_merge_px
                and _runs_into(branches, bi, 0, find, dir_px, shallow_angle_rad)
                and _runs_into(branches, bi, 1, find, dir_px, shallow_angle_rad)
            ):
                continue
            br.alive = False
            a, b = find(c0), find(c1)
            self.parent[a] = b
            deg[b] = 4
        for br in branches:
            br.cluster = [find(c) if c >= 0 else -1 for c in br.cluster]


def _skeleton_graph(skel: np.ndarray, r: float) -> tuple[_Graph, np.ndarray, np.ndarray]:
    """Cut the junctions out of the skeleton and attach the ends of each remaining
    branch to the crossing region they touch (5 x 5 around); returns the graph, the
    regions' centroids and their labels (1..n, 0 outside)."""
    rows, cols = nonzero_rc(skel)
    fork = _neighbour_counts(skel, rows, cols) >= 3
    cut_radius = int(np.ceil(r)) + 1
    region_labels, region_centroids, region_flat = _regions_around(
        skel.shape, rows[fork], cols[fork], cut_radius
    )
    branch_mask = skel.copy()
    branch_mask.ravel()[region_flat] = False
    branches: list[_Branch] = []
    paths = _branch_paths(branch_mask)
    if not paths:
        return _Graph(branches, region_centroids.shape[0]), region_centroids, region_labels
    ends = np.concatenate([path[[0, -1]] for path in paths])
    touched = (_touching_labels(region_labels, ends) - 1).tolist()
    for bi, (path, steps) in enumerate(zip(paths, _steps_of_paths(paths), strict=True)):
        end_regions = touched[2 * bi : 2 * bi + 2]
        branch = _Branch(path, end_regions, steps)
        if (
            end_regions[0] >= 0
            and end_regions[0] == end_regions[1]
            and branch.length < 2 * cut_radius
        ):
            # a short branch (a pixel or two) between two junction regions: give its far
            # end the other region it touches
            other = _other_label(region_labels, path, end_regions[0] + 1)
            if other:
                end_regions[1] = other - 1
        branches.append(branch)
    return _Graph(branches, region_centroids.shape[0]), region_centroids, region_labels


_Pose = tuple[np.ndarray, np.ndarray]  # (point (row, col), unit direction out of the branch)
_Pair = tuple[float, float]


def _pair_ends(
    branches: list[_Branch], dir_px: float, max_bend_rad: float
) -> tuple[dict[tuple[int, int], tuple[int, int]], dict[tuple[int, int], _Pose], list[np.ndarray]]:
    """Pair the live branch ends at each crossing by least bending. Returns the partner
    of each paired (branch, end), the pose of every end at a crossing, and the centre
    (u, v) of each crossing of three or more ends."""
    ends_at: dict[int, list[tuple[int, int]]] = {}
    for bi, br in enumerate(branches):
        if br.alive:
            for e in (0, 1):
                if br.cluster[e] >= 0:
                    ends_at.setdefault(br.cluster[e], []).append((bi, e))
    partner: dict[tuple[int, int], tuple[int, int]] = {}
    poses: dict[tuple[int, int], _Pose] = {}
    crossings: list[np.ndarray] = []
    for ends in ends_at.values():
        pose = [branches[b].end_pose(e, dir_px) for b, e in ends]
        for key, ps in zip(ends, pose, strict=True):
            poses[key] = ps
        if len(ends) < 2:
            continue
        for i, j in _least_bending_pairs(ends, pose, max_bend_rad):
            partner[ends[i]] = ends[j]
            partner[ends[j]] = ends[i]
        if len(ends) >= 3:
            crossings.append(np.mean([p[0] for p in pose], axis=0)[::-1])
    return partner, poses, crossings


def _least_bending_pairs(
    ends: list[tuple[int, int]], pose: list[_Pose], max_bend_rad: float
) -> list[tuple[int, int]]:
    """The pairs (i, j) of the ends at one crossing whose summed bending is least, each
    bending at most ``max_bend_rad``, except that two ends left at a junction (its other
    branches were spurs) are one cable going on, however sharp the turn."""
    k = len(ends)
    at = [(tuple(p.tolist()), tuple(d.tolist())) for p, d in pose]
    costs = [[math.inf] * k for _ in range(k)]
    for i, j in itertools.combinations(range(k), 2):
        if ends[i][0] == ends[j][0] and k > 2:
            continue  # do not close a branch on itself when others are there
        costs[i][j] = costs[j][i] = _bend(at[i][0], at[i][1], at[j][0], at[j][1])
    return [
        (i, j)
        for i, j in _best_pairing(costs, unpaired_cost=max_bend_rad)
        if costs[i][j] <= max_bend_rad or (k == 2 and math.isfinite(costs[i][j]))
    ]


class _ChainWalker:
    """Walks the paired branches into chains: from free ends, then whatever remains
    (closed loops); free ends are trimmed and extended to the cable's tip, paired ends
    bridged by a Hermite curve."""

    def __init__(
        self,
        branches: list[_Branch],
        partner: dict[tuple[int, int], tuple[int, int]],
        poses: dict[tuple[int, int], _Pose],
        tip_through: dict[tuple[int, int], np.ndarray],
        r: float,
        dir_px: float,
    ) -> None:
        self.branches = branches
        self.partner = partner
        self.poses = poses
        self.tip_through = tip_through
        self.r = r
        self.trim_px = r
        self.dir_px = dir_px
        self.visited = [not br.alive for br in branches]
        self.chains: list[np.ndarray] = []
        self.bridged: list[np.ndarray] = []

    def walk_all(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Chains (row, col → (u, v)) and their bridged flags, free ends first."""
        n = len(self.branches)
        for bi in range(n):
            if self.visited[bi]:
                continue
            for e in (0, 1):
                if (bi, e) not in self.partner:
                    self.walk(bi, e)
                    break
        for bi in range(n):
            if not self.visited[bi]:
                self.walk(bi, 0)
        return self.chains, self.bridged

    def trimmed(
        self, seg: np.ndarray, steps: np.ndarray, at_start: bool, at_end: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """Drop the last ``trim_px`` of skeleton at free ends: there the skeleton
        curls into the corners of a cut (an occluder's edge, a blunt tip). ``steps``:
        the lengths of the steps of ``seg``; returns the kept part and its steps."""
        trim_px = self.trim_px
        if not (at_start or at_end):  # both ends at crossings: nothing to trim
            return seg, steps
        if seg.shape[0] < 4:
            return seg, steps
        if float(steps.sum()) < 4 * trim_px:  # (the path's length)
            return seg, steps
        s_arc = np.concatenate([[0.0], np.cumsum(steps)])
        # the samples kept are one run: the arc length grows along the path
        first = int(np.searchsorted(s_arc, trim_px)) if at_start else 0  # the first >= trim
        last = seg.shape[0] - 1
        if at_end:  # the last <= the length less trim
            last = int(np.searchsorted(s_arc, s_arc[-1] - trim_px, side="right")) - 1
        if last - first + 1 < 2:
            return seg, steps
        return seg[first : last + 1], steps[first:last]

    def extension(
        self, seg: np.ndarray, steps: np.ndarray, at_start: bool, key: tuple[int, int]
    ) -> np.ndarray:
        """Samples (row, col) from a free end of ``seg`` (its step lengths ``steps``)
        straight on to the cable's tip (the trimmed part, plus the half-width the
        skeleton stops short, plus the way through a fork's junction), ordered along
        the chain."""
        p_end, d = _end_pose(seg, 0 if at_start else 1, self.dir_px, steps)
        reach = self.trim_px + self.r
        if key in self.tip_through:
            reach += max(0.0, float((self.tip_through[key] - p_end) @ d))
        n = int(np.floor(reach))
        if n < 1 or not np.any(d):
            return np.zeros((0, 2))
        ext = p_end + np.outer(np.arange(1, n + 1), d)
        return ext[::-1] if at_start else ext

    def walk(self, bi: int, entry: int) -> None:
        """One chain from branch ``bi`` entered at ``entry``, along the partners."""
        pts: list[np.ndarray] = []
        sizes: list[int] = []
        flags: list[bool] = []

        def add(samples: np.ndarray, is_bridge: bool) -> None:
            pts.append(samples[:, ::-1])
            sizes.append(samples.shape[0])
            flags.append(is_bridge)

        first = True
        while True:
            self.visited[bi] = True
            branch = self.branches[bi]  # integer pixels
            seg = branch.path if entry == 0 else branch.path[::-1]
            steps = branch.steps if entry == 0 else branch.steps_back
            exit_end = 1 - entry
            nxt = self.partner.get((bi, exit_end))
            free_start = first and (bi, entry) not in self.partner
            seg, steps = self.trimmed(seg, steps, free_start, nxt is None)
            if free_start:
                head = self.extension(seg, steps, True, (bi, entry))
                if head.size:
                    add(head, True)
            add(seg, False)  # (made float with the rest)
            if nxt is None or self.visited[nxt[0]]:
                if nxt is None:
                    tail = self.extension(seg, steps, False, (bi, exit_end))
                    if tail.size:
                        add(tail, True)
                break
            pa, da = self.poses[(bi, exit_end)]
            pb, db = self.poses[nxt]
            bridge = _hermite(pa, da, pb, db)
            if bridge.size:
                add(bridge, True)
            bi, entry = nxt
            first = False
        self.chains.append(np.vstack(pts, dtype=float))
        self.bridged.append(np.repeat(np.array(flags), sizes))
