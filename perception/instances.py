"""Cable instances in an image: separated by topology first, ordered end to end.

``default`` mode: the skeleton of *all* cable pixels is traced into chains
through crossings (:func:`perception.skeleton_graph.trace_skeleton`: junctions,
spur pruning, Y pairs merged into X crossings, branch ends paired by least
bending), so each chain is one cable curve from one end to the other; colour
is not used to partition. ``paper`` mode keeps the seed's partition: HDBSCAN
colour clusters (:func:`perception.clustering.cluster_cables`), each cluster
traced on its own.

Chains shorter than ``min_length_radii`` cable radii (skeleton specks, a spur
left over at a fork) are dropped. A gap between two chains (an occluder) is
bridged only on evidence (:func:`link_across_gaps`: the ends face each other,
each end's own arc carried across the gap reaches the other end (curvature
continuity, :mod:`perception.gap_curvature`), the cable is as wide and of the
same colour on both sides, the bridge crosses no visible cable, and no other end
is about as good); an undecided gap stays two open ends, for the tactile
exploration to resolve.

A free tip is cut back to where the cable is half a radius thick (the tracer
extends a skeleton's end straight on to the tip, which overshoots a square cut).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np

from perception.clustering import cluster_cables, same_colour
from perception.gap_curvature import arc_residuals_rad, end_shape
from perception.mask_distance import MaskDistance, window_distance
from perception.pixels import row_norms
from perception.skeleton import radius_px, skeletonize
from perception.skeleton_graph import trace_skeleton

INSTANCE_MODES = ("paper", "default")


@dataclass(frozen=True)
class InstanceParams:
    """Thresholds of the instance separation (pixels, or cable radii where named)."""

    min_length_radii: float = 6.0
    max_gap_radii: float = 40.0  # ends farther apart are never linked
    max_gap_angle_rad: float = np.deg2rad(60.0)  # each end's direction vs the chord
    max_width_ratio: float = 1.6
    ambiguity_ratio: float = 1.5  # a rival link within this factor of the best: undecided
    max_arc_residual_rad: float = 0.3  # an end's own arc, carried across, misses the other
    use_curvature: bool = True  # False: plain angles to the chord (direction alone)
    curvature_tolerance_px: float = 0.002  # 1/px: an end's curvature is known to within this
    border_px: float = 3.0  # ends this close to the image border leave the image
    tip_inset_radii: float = 0.5  # a free tip ends where the cable is this thin (radii)
    min_cluster_px: int = 150  # paper mode: HDBSCAN clusters smaller than this are dropped
    cluster_max_samples: int = 1000
    seed: int = 0


@dataclass(frozen=True)
class CableInstances:
    """Ordered pixel centrelines ``(u, v)`` of the cables of one image."""

    centerlines_px: list[np.ndarray]  # each (N, 2) float, end to end
    bridged: list[np.ndarray]  # each (N,) bool: samples that are not skeleton pixels
    radius_px: float
    crossings_px: np.ndarray  # (C, 2)
    skeleton: np.ndarray  # (H, W) bool, of all the cable pixels used
    # default mode: the cable mask's distance to the background (shared with the gaps)
    distance: MaskDistance | None = field(default=None, compare=False, repr=False)

    def __len__(self) -> int:
        return len(self.centerlines_px)

    def masks(self, cable_mask: np.ndarray) -> list[np.ndarray]:
        """Each instance's pixels: the cable pixels within one cable width of its
        centreline (crossing pixels belong to both cables there)."""
        m = np.asarray(cable_mask, dtype=bool)
        width = max(2, int(np.ceil(2.0 * self.radius_px)) + 1)
        out = []
        for line in self.centerlines_px:
            canvas = np.zeros(m.shape, np.uint8)
            pts = np.rint(line).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(canvas, [pts], False, 1, thickness=width)
            out.append((canvas > 0) & m)
        return out


def _check_mask(mask: np.ndarray) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"cable mask must be 2-D (H, W), got shape {tuple(m.shape)}")
    return m.astype(bool, copy=False)


def separate_instances(
    cable_mask: np.ndarray,
    rgb: np.ndarray | None = None,
    mode: str = "default",
    params: InstanceParams | None = None,
) -> CableInstances:
    """Cable instances of a bool cable mask (H, W); ``rgb`` (H, W, 3) uint8 is needed
    in ``paper`` mode (colour clusters) and unused otherwise."""
    if mode not in INSTANCE_MODES:
        raise ValueError(f"mode must be one of {INSTANCE_MODES}, got {mode!r}")
    p = params or InstanceParams()
    mask = _check_mask(cable_mask)
    if mode == "paper":
        if rgb is None or np.asarray(rgb).shape[:2] != mask.shape:
            raise ValueError("paper mode needs the rgb image, of the mask's size")
        clusters = cluster_cables(
            rgb, mask, p.cluster_max_samples, min_cluster_px=p.min_cluster_px, seed=p.seed
        )
        parts = list(clusters.masks)
    else:
        parts = [mask]
    lines, bridged, crossings = [], [], []
    h, w = mask.shape
    skel_all = np.zeros(mask.shape, bool)
    radius = 0.0
    distance = None
    for part in parts:
        skel = skeletonize(part)
        if not skel.any():
            continue
        skel_all |= skel
        dist = MaskDistance(part)
        r = radius_px(part, skel, dist)
        radius = max(radius, r)
        trace = trace_skeleton(skel, r)
        min_len = p.min_length_radii * max(r, 1.0)
        for chain, flags in zip(trace.chains, trace.bridged, strict=True):
            inside = (
                (chain[:, 0] >= 0)
                & (chain[:, 1] >= 0)
                & (chain[:, 0] <= w - 1)
                & (chain[:, 1] <= h - 1)
            )
            chain, flags = chain[inside], flags[inside]  # tips extended past the border
            if mode == "default":
                chain, flags = clip_tips(chain, flags, part, r, p, dist)
            if chain.shape[0] >= 2 and row_norms(np.diff(chain, axis=0)).sum() >= min_len:
                lines.append(chain)
                bridged.append(flags)
        if trace.crossings.size:
            crossings.append(trace.crossings)
        if mode == "default":
            distance = dist
    cross = np.vstack(crossings) if crossings else np.zeros((0, 2))
    return CableInstances(lines, bridged, radius, cross, skel_all, distance)


def clip_tips(
    chain: np.ndarray,
    flags: np.ndarray,
    mask: np.ndarray,
    r: float,
    p: InstanceParams,
    dist: MaskDistance | None = None,
    ends: tuple[bool, bool] = (True, True),
    max_cut_px: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Cut each end of a chain (its start, its end: ``ends``) back to where the cable
    is at least ``tip_inset_radii`` radii from the background (the tracer extends a
    free end straight on through a tip's fork, and overshoots a cut, square tip), by
    at most ``max_cut_px`` of arc when given; ends at the image border are kept (the
    cable goes on out of the image)."""
    h, w = mask.shape
    keep = np.ones(chain.shape[0], dtype=bool)
    reach = int(np.ceil(3.0 * r)) + 4  # the extension and a fork's junction, at most
    for at_start, wanted in zip((True, False), ends, strict=True):
        if not wanted:
            continue
        idx = np.arange(min(reach, chain.shape[0]))
        if not at_start:
            idx = chain.shape[0] - 1 - idx
        tip = chain[idx[0]]
        if (
            tip[0] < p.border_px
            or tip[1] < p.border_px
            or tip[0] > w - 1 - p.border_px
            or tip[1] > h - 1 - p.border_px
        ):
            continue
        v, u = _pixels_at(chain[idx], mask.shape)
        thick = _half_width_at(mask, v, u, int(np.ceil(2 * r)) + 2, dist)
        ok = thick >= p.tip_inset_radii * r
        first = int(np.argmax(ok)) if ok.any() else 0  # the first sample thick enough
        if max_cut_px is not None and first > 0:
            arc = np.cumsum(row_norms(np.diff(chain[idx[: first + 1]], axis=0)))
            first = min(first, int(np.searchsorted(arc, max_cut_px, side="right")))
        keep[idx[:first]] = False
    if keep.sum() < 2:
        return chain, flags
    return chain[keep], flags[keep]


def line_end(line: np.ndarray, last: bool, span_px: float) -> tuple[np.ndarray, np.ndarray]:
    """End point and outward unit direction of an ordered pixel line."""
    p = line if last else line[::-1]
    tip = p[-1]
    d = row_norms(p - tip)
    far = np.flatnonzero(d >= span_px)
    ref = p[far[-1]] if far.size else p[0]
    v = tip - ref
    n = np.linalg.norm(v)
    return tip, (v / n if n > 0 else np.zeros(2))


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return np.pi
    return float(np.arccos(np.clip(a @ b / (na * nb), -1.0, 1.0)))


def _behind(
    mask: np.ndarray, tip: np.ndarray, d: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """(v, u) of the cable pixels on 8 samples within ``reach`` behind an end."""
    v, u = _pixels_at(tip - np.outer(np.linspace(0.0, reach, 8), d), mask.shape)
    ok = mask[v, u]
    return v[ok], u[ok]


def _pixels_at(uv: np.ndarray, shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(v, u) of the pixels nearest the points ``uv`` (N, 2), clamped into an image of
    ``shape`` (np.clip's values, without its overhead on small arrays)."""
    q = np.rint(uv).astype(int)
    h, w = shape[:2]
    return np.minimum(np.maximum(q[:, 1], 0), h - 1), np.minimum(np.maximum(q[:, 0], 0), w - 1)


def _half_width_at(
    mask: np.ndarray, v: np.ndarray, u: np.ndarray, pad: int, dist: MaskDistance | None = None
) -> np.ndarray:
    """Distance to the background (px) at pixels (v, u) of the mask, as computed on the
    window around them (``pad``) only; read from ``dist`` (the mask's) when given."""
    if dist is not None:
        return dist.windowed(v, u, pad)
    return window_distance(mask, v, u, pad)


def _lab_at(rgb: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """CIE Lab (OpenCV 8-bit scale) of the pixels (v, u) of an RGB image."""
    px = np.ascontiguousarray(rgb[v, u], dtype=np.uint8).reshape(-1, 1, 3)
    return cv2.cvtColor(px, cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float64)


class _End(NamedTuple):
    """A free chain end and the evidence about it (pixels)."""

    chain: int
    last: bool  # the chain's last sample (else its first)
    tip: np.ndarray  # (u, v)
    direction: np.ndarray  # unit, out of the chain, over the end's span
    half_width: float
    colour: np.ndarray | None  # mean Lab just behind the tip
    shape: tuple[np.ndarray, np.ndarray, float] | None  # tip on the fit, tangent, curvature


_EndKey = tuple[int, bool]  # (chain, is last)
_Candidate = tuple[float, int, int]  # (cost, end a, end b), a < b


def _rival(
    cands: list[_Candidate],
    ends: list[_End],
    link: dict[_EndKey, _EndKey],
    find: Callable[[int], int],
    a: int,
    b: int,
    limit: float,
) -> bool:
    """Whether end a or b has another still possible link, to another cable than the
    one proposed, cheaper than ``limit`` (the other end of the same chain is no rival:
    it is the same grouping, the cheaper orientation wins)."""
    for cost, x, y in cands:
        if cost >= limit:
            break
        if (x, y) == (a, b) or not ({x, y} & {a, b}):
            continue
        mine, other = (x, y) if x in (a, b) else (y, x)
        partner = b if mine == a else a
        if ends[other][:2] in link or ends[other][0] == ends[partner][0]:
            continue
        if find(ends[other][0]) == find(ends[mine][0]):
            continue
        return True
    return False


def link_across_gaps(
    inst: CableInstances,
    cable_mask: np.ndarray,
    rgb: np.ndarray | None = None,
    params: InstanceParams | None = None,
) -> list[list[int]]:
    """Group the instances' chains into cables across gaps, on evidence only.

    Two free ends (not at the image border) are linked when they are at most
    ``max_gap_radii`` radii apart, both face the chord within
    ``max_gap_angle_rad``, each end's own circle (tangent and curvature of its last
    few pixels) carried across the gap misses the other end by at most
    ``max_arc_residual_rad`` (the residuals replace the plain angles in the cost:
    a bending cable's true continuation is not straight ahead), the mask is as wide
    (``max_width_ratio``) and, with
    ``rgb``, of one colour (:func:`perception.clustering.same_colour`) on both
    sides, the straight bridge crosses no cable pixel, and no rival link for
    either end costs less than ``ambiguity_ratio`` times as much. Returns the
    chains of each cable, in order along it (chain indices; every chain once).
    """
    p = params or InstanceParams()
    mask = _check_mask(cable_mask)
    n = len(inst.centerlines_px)
    r = max(inst.radius_px, 1.0)
    dist = inst.distance
    if dist is None or not (dist.mask is mask or np.array_equal(dist.mask, mask)):
        dist = MaskDistance(mask)
    img = None if rgb is None else np.asarray(rgb)
    ends = _free_ends(inst.centerlines_px, inst.bridged, mask, img, r, p, dist)
    cands = _gap_candidates(ends, mask, r, p)
    link = _choose_links(cands, ends, n, p)
    return _walk_groups(link, n)


def _full_width(
    line: np.ndarray,
    flags: np.ndarray,
    mask: np.ndarray,
    half: float,
    dist: MaskDistance | None = None,
) -> np.ndarray:
    """Per sample of a chain: a skeleton pixel (not drawn past it) where the cable is
    full width (its inscribed circle touches both sides, not a cut or a tip: there
    the skeleton bends into the corners)."""
    v, u = _pixels_at(line, mask.shape)
    thick = _half_width_at(mask, v, u, int(np.ceil(2 * half)) + 2, dist)
    return ~np.asarray(flags, bool) & (thick >= 0.85 * half)


def _free_ends(
    lines: list[np.ndarray],
    bridged: list[np.ndarray],
    mask: np.ndarray,
    rgb: np.ndarray | None,
    r: float,
    p: InstanceParams,
    dist: MaskDistance | None = None,
) -> list[_End]:
    """The chains' ends away from the image border, with the half-width and (with
    ``rgb``) the colour of the mask just behind each tip, and the tangent and
    curvature of a circle fitted to the last ``2 * span`` of the chain where it is
    skeleton at full width (the straight extension to the tip and the skeleton bent
    into the corners of a cut left out)."""
    h, w = mask.shape
    span = 4.0 * r + 6.0
    pad = int(np.ceil(3 * r)) + 2
    ends: list[_End] = []
    for k, (line, flags) in enumerate(zip(lines, bridged, strict=True)):
        for last in (False, True):
            tip, d = line_end(line, last, span)
            if (
                tip[0] < p.border_px
                or tip[1] < p.border_px
                or tip[0] > w - 1 - p.border_px
                or tip[1] > h - 1 - p.border_px
                or not np.any(d)
            ):
                continue
            v, u = _behind(mask, tip, d, span)
            wid = _half_width_at(mask, v, u, pad, dist)
            col = _lab_at(rgb, v, u).mean(axis=0) if rgb is not None and v.size else None
            half = float(np.median(wid)) if wid.size else r
            shape = end_shape(line, last, 2.0 * span, _full_width(line, flags, mask, half, dist))
            ends.append(_End(k, last, tip, d, half, col, shape))
    return ends


def _gap_candidates(
    ends: list[_End], mask: np.ndarray, r: float, p: InstanceParams
) -> list[_Candidate]:
    """Every pair of ends of different chains that may bridge a gap, cheapest first
    (cost: the gap's length times one plus both ends' angles to the chord, corrected
    for each end's own curvature where it is measured)."""
    cands: list[_Candidate] = []
    for a in range(len(ends)):
        for b in range(a + 1, len(ends)):
            cost = _gap_cost(ends[a], ends[b], mask, r, p)
            if cost is not None:
                cands.append((cost, a, b))
    cands.sort()
    return cands


def _gap_cost(
    end_a: _End, end_b: _End, mask: np.ndarray, r: float, p: InstanceParams
) -> float | None:
    """The cost of bridging ends a and b, or None where the evidence forbids it (too
    far, not facing, of other width or colour, an end's own arc missing the other end
    by more than ``max_arc_residual_rad`` (plus half the gap times
    ``curvature_tolerance_px``, what an end's measured curvature may be off) and by
    more than a radius (curvature continuity,
    :func:`perception.gap_curvature.arc_residuals_rad`), or the bridge crosses a
    visible cable)."""
    ka, _, pa, da, wa, ca, sa = end_a
    kb, _, pb, db, wb, cb, sb = end_b
    if ka == kb:
        return None
    chord = pb - pa
    dist = float(np.linalg.norm(chord))
    if dist > p.max_gap_radii * r or dist < 1e-9:
        return None
    ta, tb = _angle(da, chord), _angle(db, -chord)
    if max(ta, tb) > p.max_gap_angle_rad:
        return None
    if max(wa, wb) > p.max_width_ratio * max(min(wa, wb), 0.5):
        return None
    if ca is not None and cb is not None and not same_colour(ca, cb):
        return None
    if sa is not None and sb is not None and p.use_curvature:
        ta, tb = arc_residuals_rad(*sa, *sb)
        # refused only when the arc misses by a wide angle *and* by more than a radius
        # across (over a short gap a pixel of skeleton noise is a wide angle)
        allowed = p.max_arc_residual_rad + 0.5 * p.curvature_tolerance_px * dist
        if max(ta, tb) > allowed and dist * np.sin(max(ta, tb)) > r:
            return None
    if _bridge_crosses_cable(mask, pa, chord, dist, r):
        return None
    return dist * (1.0 + ta + tb)


def _bridge_crosses_cable(
    mask: np.ndarray, pa: np.ndarray, chord: np.ndarray, dist: float, r: float
) -> bool:
    """Whether the straight bridge from ``pa`` along ``chord`` meets a cable pixel farther
    than two radii from both its ends."""
    m = max(2, int(dist))
    t = np.linspace(0.0, 1.0, m)[:, None]
    q = pa + t * chord
    far = (t[:, 0] * dist > 2 * r) & ((1 - t[:, 0]) * dist > 2 * r)
    v, u = _pixels_at(q[far], mask.shape)
    return bool(mask[v, u].any())


def _choose_links(
    cands: list[_Candidate], ends: list[_End], n: int, p: InstanceParams
) -> dict[_EndKey, _EndKey]:
    """Greedy linking, cheapest first: no end twice, no cycle of chains (union-find),
    no link with a rival within ``ambiguity_ratio`` (left undecided for the pad)."""
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    link: dict[_EndKey, _EndKey] = {}
    for cost, a, b in cands:
        ea, eb = ends[a][:2], ends[b][:2]
        if ea in link or eb in link or find(ea[0]) == find(eb[0]):
            continue
        if _rival(cands, ends, link, find, a, b, cost * p.ambiguity_ratio):
            continue  # undecided: two open ends for the pad
        link[ea], link[eb] = eb, ea
        parent[find(ea[0])] = find(eb[0])
    return link


def _walk_groups(link: dict[_EndKey, _EndKey], n: int) -> list[list[int]]:
    """The chains of each cable in order along it, from a free end (``~k``: chain k
    reversed); every chain once."""
    groups: list[list[int]] = []
    seen = [False] * n
    for k in range(n):
        if seen[k]:
            continue
        start = (k, False)  # walk to a free end of this group first
        guard = 0
        while start in link and guard <= n:
            nk, nl = link[start]
            start = (nk, not nl)
            guard += 1
        group: list[int] = []
        e = start
        while not seen[e[0]]:
            seen[e[0]] = True
            group.append(e[0] if not e[1] else ~e[0])  # ~k: chain k reversed
            out = (e[0], not e[1])
            if out not in link:
                break
            e = link[out]
        groups.append(group)
    return groups


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of the runs of True in a bool array that touch neither end."""
    f = np.concatenate([[False], np.asarray(flags, bool), [False]])
    edges = np.flatnonzero(np.diff(f.astype(np.int8)))
    out = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if a > 0 and b < len(flags):
            out.append((int(a), int(b)))
    return out


def _half_widths_across(
    mask: np.ndarray, lines: list[np.ndarray], idx: list[np.ndarray], max_px: float, n: int = 8
) -> np.ndarray:
    """Per (line, sample indices) pair: the median, over ``n`` of those samples, of the
    distance (px, 0.5 px steps, at most ``max_px``) along the line's normal to the first
    background pixel, averaged over both sides (NaN without samples). On a straight
    cable that is its half-width plus half a pixel, what a distance transform gives on
    its skeleton; all pairs in one pass, without computing a distance transform."""
    out = np.full(len(lines), np.nan)
    pts, tan, which = [], [], []
    pick = np.arange(n)
    for c, (line, ix) in enumerate(zip(lines, idx, strict=True)):
        if ix.size == 0:
            continue
        ix = ix[pick * (ix.size - 1) // (n - 1)]
        pts.append(line[ix])
        tan.append(line[np.minimum(ix + 2, len(line) - 1)] - line[np.maximum(ix - 2, 0)])
        which.append(c)
    if not which:
        return out
    p, t = np.concatenate(pts), np.concatenate(tan)
    t /= np.maximum(np.sqrt((t * t).sum(axis=1)), 1e-9)[:, None]
    steps = np.arange(0.5, max_px + 0.5, 0.5)
    h, w = mask.shape
    du, dv = np.outer(-t[:, 1], steps), np.outer(t[:, 0], steps)  # along the normal
    dist = np.zeros(p.shape[0])
    for side in (1.0, -1.0):
        u = np.minimum(np.maximum(np.rint(p[:, :1] + side * du), 0), w - 1).astype(np.intp)
        v = np.minimum(np.maximum(np.rint(p[:, 1:] + side * dv), 0), h - 1).astype(np.intp)
        off = ~mask[v, u]  # (past the image border: the border pixel)
        first = np.where(off.any(axis=1), off.argmax(axis=1), steps.size - 1)
        dist += 0.5 * steps[first]
    srt = np.sort(dist.reshape(-1, n), axis=1)  # the median (np.median costs more here)
    out[which] = 0.5 * (srt[:, (n - 1) // 2] + srt[:, n // 2])
    return out


_Run = tuple[int, int, int, np.ndarray]  # (chain, start, stop, midpoint) of a bridged run
_AROUND_U = np.tile(np.arange(-1, 2), 3)  # the 3 x 3 around a pixel, in raster order
_AROUND_V = np.repeat(np.arange(-1, 2), 3)


def _flag_under(
    under: list[np.ndarray],
    lines: list[np.ndarray],
    decided: list[tuple[_Run, _Run]],
    halves: np.ndarray,
    reach: int,
    default_half: float,
) -> None:
    """Flag the lower run's samples of each (lower, upper) crossing within the upper
    strand's half-width (``default_half`` where NaN) of its centreline there: under the
    upper cable, not beside it."""
    for (lower, upper), half in zip(decided, halves, strict=True):
        k, a, b, _ = lower
        top = lines[upper[0]][max(0, upper[1] - reach) : upper[2] + reach]
        gap = row_norms(lines[k][a:b, None] - top[None]).min(axis=1)
        under[k][a:b] = gap <= (half if np.isfinite(half) else default_half)


def crossing_layers(
    inst: CableInstances,
    rgb: np.ndarray,
    min_delta_e: float = 6.0,
    cable_mask: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Which samples of each centreline pass *under* another cable at a crossing.

    At a crossing two bridged runs (one per strand) meet; the pixels at the
    crossing's centre show the strand on top, so the strand whose own colour
    (Lab, on its skeleton pixels within three radii of the crossing) is farther
    from the centre's colour by more than ``min_delta_e`` is the one beneath.
    Strands of one colour stay undecided (no sample flagged). Only the lower
    strand's samples within the upper one's half-width of its centreline are
    flagged: the bridge across the crossing starts a little before the upper
    cable's edge, where the lower one is still seen. With ``cable_mask`` that
    half-width is the upper strand's own (the median, over its skeleton samples beside
    the crossing, of the distance along its normal to the first background pixel:
    cables of one photo differ in width), else the instances' radius (the median
    distance to the background on the skeleton); plus half a pixel either way. On 100
    mBEST photos (S2, S3) the strand's own width left 106 samples on the upper cable's
    label visible and flagged 1034 off it, the photo's radius 101 and 1105. Returns one
    bool array per centreline.
    """
    img = np.asarray(rgb)
    h, w = img.shape[:2]
    r = max(inst.radius_px, 1.0)
    under = [np.zeros(len(f), dtype=bool) for f in inst.bridged]
    runs: list[_Run] = []
    for k, (line, flags) in enumerate(zip(inst.centerlines_px, inst.bridged, strict=True)):
        for a, b in _runs(flags):
            runs.append((k, a, b, line[(a + b) // 2]))
    if len(runs) < 2:
        return under
    mids = np.array([x[3] for x in runs])
    reach = int(np.ceil(3 * r))

    near: dict[tuple[int, int, int], np.ndarray] = {}

    def beside(k: int, a: int, b: int) -> np.ndarray:
        """The strand's skeleton samples within ``reach`` of its run (kept for reuse)."""
        if (k, a, b) not in near:
            line, flags = inst.centerlines_px[k], inst.bridged[k]
            idx = np.concatenate(
                (np.arange(max(0, a - reach), a), np.arange(b, min(len(line), b + reach)))
            )
            near[(k, a, b)] = idx[~flags[idx]]
        return near[(k, a, b)]

    # the strands meeting at each crossing (nearest free run within two radii), and
    # the pixels whose colours decide: the 3 x 3 at each crossing's centre, then each
    # strand's skeleton beside it, all converted in one call
    pairs = _crossing_pairs(mids, 2.0 * r)
    if not pairs:
        return under
    strands = [x for ij in pairs for x in ij]  # the two runs of each crossing, in turn
    centre = np.rint(0.5 * (mids[strands[0::2]] + mids[strands[1::2]])).astype(int)
    near_idx = [beside(*runs[x][:3]) for x in strands]
    uv = np.rint(
        np.concatenate(
            [inst.centerlines_px[runs[x][0]][idx] for x, idx in zip(strands, near_idx, strict=True)]
        )
    ).astype(int)
    u = np.concatenate(
        [
            (np.minimum(np.maximum(centre[:, :1], 1), w - 2) + _AROUND_U).ravel(),
            np.minimum(np.maximum(uv[:, 0], 0), w - 1),
        ]
    )
    v = np.concatenate(
        [
            (np.minimum(np.maximum(centre[:, 1:], 1), h - 2) + _AROUND_V).ravel(),
            np.minimum(np.maximum(uv[:, 1], 0), h - 1),
        ]
    )
    lab = _lab_at(img, v, u)
    centres = lab[: 9 * len(pairs)].reshape(-1, 9, 3)
    bounds = 9 * len(pairs) + np.cumsum([0] + [idx.size for idx in near_idx])
    decided: list[tuple[_Run, _Run]] = []  # (lower run, upper run)
    for n, (i, j) in enumerate(pairs):
        parts = [centres[n], *(lab[bounds[q] : bounds[q + 1]] for q in (2 * n, 2 * n + 1))]
        if parts[1].shape[0] == 0 or parts[2].shape[0] == 0:
            continue
        at_centre, ci, cj = (x.mean(axis=0) for x in parts)
        de_i, de_j = np.linalg.norm(ci - at_centre), np.linalg.norm(cj - at_centre)
        if abs(de_i - de_j) < min_delta_e:
            continue
        decided.append((runs[j], runs[i]) if de_i < de_j else (runs[i], runs[j]))
    halves = np.full(len(decided), np.nan)
    if cable_mask is not None and decided:
        lines = [inst.centerlines_px[up[0]] for _, up in decided]
        idx = [beside(*up[:3]) for _, up in decided]
        halves = _half_widths_across(_check_mask(cable_mask), lines, idx, 3.0 * r) + 0.5
    _flag_under(under, inst.centerlines_px, decided, halves, reach, r + 0.5)
    return under


def _crossing_pairs(mids: np.ndarray, max_px: float) -> list[tuple[int, int]]:
    """Greedy pairs (i, j) of bridged runs by their midpoints (u, v): each run in turn
    with the nearest run not yet paired, when within ``max_px``."""
    apart = row_norms(mids[None, :] - mids[:, None])  # [i, j]: |mids[j] - mids[i]|
    np.fill_diagonal(apart, np.inf)
    used = np.zeros(len(mids), dtype=bool)
    pairs = []
    for i in range(len(mids)):
        if used[i]:
            continue
        d = np.where(used, np.inf, apart[i])
        j = int(np.argmin(d))
        if not np.isfinite(d[j]) or d[j] > max_px:
            continue
        used[i] = used[j] = True
        pairs.append((i, j))
    return pairs
