"""Endpoint detection by sorting: ordered segments, endpoints E and the gaps.

Two modes, one result type (:class:`Ordering`):

* ``paper`` — the seed's sort (after Mazza 2024, as we read it): start at an
  extreme point, repeatedly step to the nearest unvisited point, and close the
  segment when that point is farther than ``max_step_m`` or the turn sharper
  than ``max_turn_rad``; grow each segment both ways; repeat on what is left.
* ``default`` — crossing-aware: the next point is chosen among the unvisited
  points within ``max_step_m`` by distance *and* bending (so the walk goes
  straight through a crossing instead of turning into the other branch), and
  segments whose ends continue each other across less than ``join_gap_m`` are
  joined (DLOFTBs-style cost of end distance + direction mismatch).

Both modes then pair the remaining segment ends of one cluster that face each
other across at most ``max_gap_m`` into :class:`Gap` s (a hidden part), and
order the segments along each cable curve (``chains``). The visual pipeline's
default mode builds its segments from the skeleton graph
(:mod:`perception.skeleton_graph`) and calls :func:`ordering_from_segments`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from perception.metrics import point_to_polyline

MODES = ("paper", "default")


@dataclass(frozen=True)
class OrderingParams:
    """Thresholds of the sort (metres, radians)."""

    max_step_m: float = 0.045  # paper: ~2 voxel edges d_m
    max_turn_rad: float = np.deg2rad(60.0)
    bend_weight: float = 1.5  # default mode: cost = distance * (1 + w * turn^2)
    join_gap_m: float = 0.03  # default mode: continuing segments closer than this are joined
    max_gap_m: float = 0.30  # ends facing each other up to this far apart form a gap
    max_gap_angle_rad: float = np.deg2rad(50.0)  # either end's angle to the chord ...
    max_gap_end_angle_rad: float = np.deg2rad(85.0)  # ... or up to this on a gentle bend:
    min_bend_radius_m: float | None = None  # the arc at least this wide (None: no bends)
    gap_angle_weight_m: float = 0.03  # metres of cost per radian of direction mismatch
    direction_span_m: float = 0.02  # arc length over which an end's direction is measured
    min_segment_points: int = 2
    absorb_max_fraction: float = 0.5  # default mode: a segment at most this fraction as long
    absorb_distance_m: float = 0.008  # as another, lying along it within this, is dropped


@dataclass(frozen=True)
class Gap:
    """A hidden part of a cable: two endpoints facing each other."""

    endpoints: tuple[int, int]  # indices into Ordering.endpoints
    points: np.ndarray  # (2, 3)
    directions: np.ndarray  # (2, 3) outward unit directions at the two ends
    length_m: float


@dataclass(frozen=True)
class Ordering:
    """Ordered segments of one cluster and their endpoints.

    Segment ``k`` has endpoints ``2k`` (its first point) and ``2k + 1`` (its
    last). ``directions[e]`` is the unit direction pointing *out of* the cable
    at endpoint e, ``previous_points[e]`` the sorted point just before it.
    ``chains`` lists, per cable curve, its segment indices in order (segments
    are already oriented so that concatenating them follows the cable), and
    ``gaps`` the hidden parts between consecutive segments of a chain.
    """

    segments: list[np.ndarray]
    endpoints: np.ndarray
    directions: np.ndarray
    previous_points: np.ndarray
    gaps: list[Gap]
    chains: list[list[int]]
    mode: str = "default"
    dropped_points: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def found(self) -> bool:
        return len(self.segments) > 0

    @property
    def sorted_points(self) -> np.ndarray:
        """P_sorted: every segment's points, in chain order."""
        if not self.segments:
            return np.zeros((0, 3))
        return np.vstack([self.segments[k] for chain in self.chains for k in chain])

    def chain_points(self, c: int) -> np.ndarray:
        """Ordered points of cable curve ``c`` (its segments concatenated)."""
        return np.vstack([self.segments[k] for k in self.chains[c]])

    def chain_endpoints(self, c: int) -> tuple[int, int]:
        """Indices of the two outer endpoints of cable curve ``c``."""
        ch = self.chains[c]
        return 2 * ch[0], 2 * ch[-1] + 1


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 0, v / np.where(n > 0, n, 1.0), 0.0)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return 0.0
    return float(np.arccos(np.clip(a @ b / (na * nb), -1.0, 1.0)))


def _end_direction(seg: np.ndarray, last: bool, span: float) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit direction and previous point at the first/last point of a segment."""
    p = seg if last else seg[::-1]
    tip = p[-1]
    prev = p[-2] if p.shape[0] > 1 else tip
    d = np.linalg.norm(p - tip, axis=1)
    far = np.flatnonzero(d >= span)
    ref = p[far[-1]] if far.size else p[0]
    return _unit(tip - ref), prev


# ---------------------------------------------------------------- walking ---


def _walk(
    pts: np.ndarray,
    tree: cKDTree,
    used: np.ndarray,
    start: int,
    heading: np.ndarray | None,
    p: OrderingParams,
    paper: bool,
) -> list[int]:
    """Grow a chain of indices from ``start`` (already used) until it must stop."""
    chain = [start]
    cur = start
    while True:
        cand = tree.query_ball_point(pts[cur], p.max_step_m)
        cand = [c for c in cand if not used[c]]
        if not cand:
            break
        cand = np.asarray(cand)
        steps = pts[cand] - pts[cur]
        dist = np.linalg.norm(steps, axis=1)
        if heading is None or not np.any(heading):
            turn = np.zeros(len(cand))
        else:
            cosang = (steps @ heading) / np.maximum(dist, 1e-12) / np.linalg.norm(heading)
            turn = np.arccos(np.clip(cosang, -1.0, 1.0))
        if paper:
            k = int(np.argmin(dist))
            if turn[k] > p.max_turn_rad:
                break
        else:
            ok = turn <= p.max_turn_rad
            if not ok.any():
                break
            cost = np.where(ok, dist * (1.0 + p.bend_weight * turn**2), np.inf)
            k = int(np.argmin(cost))
        nxt = int(cand[k])
        used[nxt] = True
        chain.append(nxt)
        back = pts[nxt] - pts[chain[max(0, len(chain) - 3)]]
        heading = back if np.any(back) else steps[k]
        cur = nxt
    return chain


def _sort_segments(points: np.ndarray, p: OrderingParams, paper: bool) -> list[np.ndarray]:
    pts = np.asarray(points, dtype=np.float64)
    tree = cKDTree(pts)
    used = np.zeros(pts.shape[0], dtype=bool)
    segments = []
    while not used.all():
        rest = np.flatnonzero(~used)
        centre = pts[rest].mean(axis=0)
        start = int(rest[np.argmax(np.linalg.norm(pts[rest] - centre, axis=1))])
        used[start] = True
        fwd = _walk(pts, tree, used, start, None, p, paper)
        heading = pts[start] - pts[fwd[1]] if len(fwd) > 1 else None
        bwd = _walk(pts, tree, used, start, heading, p, paper)
        segments.append(pts[np.asarray(bwd[::-1] + fwd[1:])])
    return segments


# ---------------------------------------------------------------- linking ---


def _trim_overlap(prev: np.ndarray, piece: np.ndarray, span: float) -> np.ndarray:
    """Drop the leading points of ``piece`` that lie behind the end of ``prev``
    (ends that overlap side by side, e.g. on both sides of a cable passing over)."""
    d, _ = _end_direction(prev, True, span)
    if not np.any(d):
        return piece
    ahead = (piece - prev[-1]) @ d > 0
    first = int(np.argmax(ahead)) if ahead.any() else piece.shape[0]
    return piece[first:] if first < piece.shape[0] else piece[-1:]


# a segment end: (segment, is last, point, unit direction out of the segment)
_SegmentEnd = tuple[int, bool, np.ndarray, np.ndarray]
_Chain = list[tuple[int, bool]]  # (segment, reversed) in order along a cable


def _link(
    segments: list[np.ndarray], p: OrderingParams, join_gap_m: float
) -> tuple[list[np.ndarray], list[list[int]]]:
    """Pair facing segment ends; join pairs closer than ``join_gap_m``.

    Returns the (possibly joined) segments, oriented along their chain, and
    the chains (segment indices in order; consecutive ones face a gap).
    """
    n = len(segments)
    ends: list[_SegmentEnd] = []
    for k, seg in enumerate(segments):
        for last in (False, True):
            d, _ = _end_direction(seg, last, p.direction_span_m)
            ends.append((k, last, seg[-1] if last else seg[0], d))
    cands = _end_pairs(ends, p, join_gap_m)
    link, link_dist = _greedy_links(cands, ends, n)
    chains: list[_Chain] = []
    gaps_between: list[list[bool]] = []
    seen = [False] * n
    for k in range(n):
        if seen[k]:
            continue
        chain, flags = _walk_chain(_free_end(link, k, n), link, link_dist, seen, join_gap_m)
        chains.append(chain)
        gaps_between.append(flags)
    return _materialise(segments, chains, gaps_between, p.direction_span_m)


def _end_pairs(
    ends: list[_SegmentEnd], p: OrderingParams, join_gap_m: float
) -> list[tuple[float, int, int, float]]:
    """(cost, end i, end j, gap length) of every pair of ends of different segments
    that may be linked, cheapest first."""
    cands: list[tuple[float, int, int, float]] = []
    for i in range(len(ends)):
        for j in range(i + 1, len(ends)):
            ki, _, pi, di = ends[i]
            kj, _, pj, dj = ends[j]
            if ki == kj:
                continue
            chord = pj - pi
            dist = float(np.linalg.norm(chord))
            if dist > p.max_gap_m:
                continue
            cost = _pair_cost(di, dj, chord, dist, p, join_gap_m)
            if cost is not None:
                cands.append((cost, i, j, dist))
    cands.sort()
    return cands


def _gentle_bend(ai: float, aj: float, dist: float, p: OrderingParams) -> bool:
    """Whether ends ``dist`` apart at angles ``ai`` and ``aj`` (rad) to their chord may
    be joined by a bend a cable makes: a circle through both with their mean angle at
    most ``max_gap_angle_rad`` and a radius of at least ``min_bend_radius_m`` (a cable
    turning under a box, random_1016: 74 and 58 degrees over 76 mm, a 42 mm radius),
    neither end beyond ``max_gap_end_angle_rad``. Two tips 18 mm apart at such angles
    would need a 10 mm bend in plain view: not one cable. Off without a radius (``paper``
    mode's sort, as the seed has it)."""
    mean = 0.5 * (ai + aj)
    if p.min_bend_radius_m is None:
        return False
    if mean > p.max_gap_angle_rad or max(ai, aj) > p.max_gap_end_angle_rad:
        return False
    return dist >= 2.0 * p.min_bend_radius_m * np.sin(mean)


def _pair_cost(
    di: np.ndarray,
    dj: np.ndarray,
    chord: np.ndarray,
    dist: float,
    p: OrderingParams,
    join_gap_m: float,
) -> float | None:
    """Cost of linking two ends ``dist`` apart, or None when they do not face each other:
    close ends (they may even overlap, side by side) only need directions that continue
    each other; farther ones must both face the chord."""
    facing = _angle(di, -dj) if np.any(di) and np.any(dj) else 0.0
    if dist <= join_gap_m or dist < 1e-9:
        if facing > p.max_gap_angle_rad:
            return None
        return dist + p.gap_angle_weight_m * facing
    ai, aj = _angle(di, chord), _angle(dj, -chord)
    if max(ai, aj) > p.max_gap_angle_rad and not _gentle_bend(ai, aj, dist, p):
        return None
    return dist + p.gap_angle_weight_m * (ai + aj)


def _greedy_links(
    cands: list[tuple[float, int, int, float]], ends: list[_SegmentEnd], n: int
) -> tuple[dict[int, int], dict[tuple[int, int], float]]:
    """Link ends cheapest first, each end once and no cycle of segments (union-find);
    returns end -> end and the gap length of each link."""
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    link: dict[int, int] = {}
    link_dist: dict[tuple[int, int], float] = {}
    for _, i, j, dist in cands:
        if i in link or j in link:
            continue
        ki, kj = ends[i][0], ends[j][0]
        if find(ki) == find(kj):
            continue
        parent[find(ki)] = find(kj)
        link[i], link[j] = j, i
        link_dist[(i, j)] = link_dist[(j, i)] = dist
    return link, link_dist


def _free_end(link: dict[int, int], k: int, n: int) -> int:
    """A free end of segment k's component (end 2k is the first point of segment k,
    2k+1 the last): one of its own, or the one reached by walking backwards."""
    for e in (2 * k, 2 * k + 1):
        if e not in link:
            return e
    e, guard = 2 * k, 0
    while e in link and guard <= 2 * n:
        e = link[e] ^ 1
        guard += 1
    return e


def _walk_chain(
    start_end: int,
    link: dict[int, int],
    link_dist: dict[tuple[int, int], float],
    seen: list[bool],
    join_gap_m: float,
) -> tuple[_Chain, list[bool]]:
    """The segments from ``start_end`` along the links (marking them ``seen``), and
    for each link whether it is a gap (longer than ``join_gap_m``)."""
    chain: _Chain = []
    flags: list[bool] = []
    e = start_end
    while True:
        si = e // 2
        seen[si] = True
        chain.append((si, e % 2 == 1))  # entering at the last point → reversed
        out = e ^ 1
        if out not in link:
            break
        nxt = link[out]
        if seen[nxt // 2]:
            break
        flags.append(link_dist[(out, nxt)] > join_gap_m)
        e = nxt
    return chain, flags


def _materialise(
    segments: list[np.ndarray], chains: list[_Chain], gaps_between: list[list[bool]], span_m: float
) -> tuple[list[np.ndarray], list[list[int]]]:
    """Join the pieces of each chain linked by short gaps into one segment; returns the
    segments and each chain's segment indices."""
    out_segments: list[np.ndarray] = []
    out_chains: list[list[int]] = []
    for chain, flags in zip(chains, gaps_between, strict=True):
        pieces = [segments[s][::-1] if rev else segments[s] for s, rev in chain]
        current = [pieces[0]]
        idx_chain = []
        for piece, is_gap in zip(pieces[1:], flags, strict=True):
            if is_gap:
                out_segments.append(np.vstack(current))
                idx_chain.append(len(out_segments) - 1)
                current = [piece]
            else:
                current.append(_trim_overlap(current[-1], piece, span_m))
        out_segments.append(np.vstack(current))
        idx_chain.append(len(out_segments) - 1)
        out_chains.append(idx_chain)
    return out_segments, out_chains


def _insert_points(
    segs: list[np.ndarray], points: np.ndarray, max_dist_m: float
) -> tuple[list[np.ndarray], int]:
    """Insert lone points (the walk left them behind, e.g. after a sharp kink) into
    the segment edge nearest to them, or before/after its end, when within
    ``max_dist_m``; returns the segments and how many points were inserted."""
    segs = [s.copy() for s in segs]
    inserted = 0
    for q in points:
        best = (np.inf, -1, -1)
        for k, seg in enumerate(segs):
            a, b = seg[:-1], seg[1:]
            ab = b - a
            t = np.clip(
                np.sum((q - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-18), 0, 1
            )
            d = np.linalg.norm(a + t[:, None] * ab - q, axis=1)
            i = int(np.argmin(d))
            pos = i + 1  # between vertex i and i + 1
            if i == 0 and t[0] == 0.0:
                pos = 0  # before the first point
            elif i == len(ab) - 1 and t[-1] == 1.0:
                pos = len(seg)  # after the last point
            if d[i] < best[0]:
                best = (float(d[i]), k, pos)
        dist, k, pos = best
        if k >= 0 and dist <= max_dist_m:
            segs[k] = np.insert(segs[k], pos, q, axis=0)
            inserted += 1
    return segs, inserted


def _absorb_duplicates(segs: list[np.ndarray], p: OrderingParams) -> tuple[list[np.ndarray], int]:
    """Drop segments whose points all lie within ``absorb_distance_m`` of a segment
    at least 1 / ``absorb_max_fraction`` times as long (duplicates left where visual
    and tactile points overlap, or at a crossing); returns the kept segments and
    the number of points dropped."""
    order = sorted(range(len(segs)), key=lambda k: len(segs[k]), reverse=True)
    kept: list[int] = []
    dropped = 0
    for k in order:
        seg = segs[k]
        longer = [j for j in kept if len(seg) <= p.absorb_max_fraction * len(segs[j])]
        if longer:
            near = any(
                np.all(point_to_polyline(seg, segs[j]) <= p.absorb_distance_m) for j in longer
            )
            if near:
                dropped += len(seg)
                continue
        kept.append(k)
    kept.sort()
    return [segs[k] for k in kept], dropped


def ordering_from_segments(
    segments: list[np.ndarray],
    mode: str = "default",
    params: OrderingParams | None = None,
    normal: np.ndarray | None = None,
    dropped_points: int = 0,
) -> Ordering:
    """Link segments (each an ordered (N, 3) array) into cable curves and gaps."""
    p = params or OrderingParams()
    segs = [
        np.asarray(s, dtype=np.float64)
        for s in segments
        if np.asarray(s).shape[0] >= p.min_segment_points
    ]
    dropped = dropped_points + sum(
        np.asarray(s).shape[0] for s in segments if np.asarray(s).shape[0] < p.min_segment_points
    )
    if not segs:
        z = np.zeros((0, 3))
        return Ordering([], z, z.copy(), z.copy(), [], [], mode, dropped)
    if mode == "default":
        lone = [
            np.asarray(q, dtype=np.float64).reshape(-1, 3)
            for q in segments
            if 0 < np.asarray(q).shape[0] < p.min_segment_points
        ]
        if lone:
            segs, inserted = _insert_points(segs, np.vstack(lone), p.max_step_m)
            dropped -= inserted
        segs, absorbed = _absorb_duplicates(segs, p)
        dropped += absorbed
    join = p.join_gap_m if mode == "default" else 0.0
    segs, chains_idx = _link(segs, p, join)
    endpoints, directions, previous = [], [], []
    for seg in segs:
        for last in (False, True):
            d, prev = _end_direction(seg, last, p.direction_span_m)
            if normal is not None:
                nz = np.asarray(normal, dtype=np.float64)
                d = _unit(d - (d @ nz) * nz)
            endpoints.append(seg[-1] if last else seg[0])
            directions.append(d)
            previous.append(prev)
    endpoints_a = np.asarray(endpoints)
    directions_a = np.asarray(directions)
    gaps = []
    for chain in chains_idx:
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            ea, eb = 2 * a + 1, 2 * b  # consecutive segments of a chain face a gap
            pa, pb = endpoints_a[ea], endpoints_a[eb]
            gaps.append(
                Gap(
                    (ea, eb),
                    np.vstack([pa, pb]),
                    np.vstack([directions_a[ea], directions_a[eb]]),
                    float(np.linalg.norm(pb - pa)),
                )
            )
    return Ordering(
        segs, endpoints_a, directions_a, np.asarray(previous), gaps, chains_idx, mode, dropped
    )


def detect_endpoints(
    points: np.ndarray,
    mode: str = "default",
    params: OrderingParams | None = None,
    normal: np.ndarray | None = None,
) -> Ordering:
    """EndpointsDetection on an unordered cloud (N, 3) of one cluster (e.g. P_proj).

    ``normal`` (the plane's ẑ), when given, removes the out-of-plane component
    of the endpoint directions. An empty cloud gives an Ordering with
    ``found == False``.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"detect_endpoints: points must have shape (N, 3), got {pts.shape}")
    pts = pts[np.isfinite(pts).all(axis=1)]
    p = params or OrderingParams()
    if pts.shape[0] == 0:
        return ordering_from_segments([], mode, p, normal)
    segments = _sort_segments(pts, p, paper=(mode == "paper"))
    return ordering_from_segments(segments, mode, p, normal)
