"""The endpoint graph of a cable: visual segments joined by tactile walks and gaps.

An :class:`~perception.ordering.Ordering` gives segments (segment s has
endpoints 2s, 2s+1) and the gaps it paired; the explorations add walks (from an
endpoint, through felt points, to another endpoint or a true end). Pure numpy:

* :func:`repair_partners` -- two endpoints joined by touch: the gap pairing follows.
* :func:`splice_walks` -- walk the graph from an end: one ordered chain through
  every segment (the topology the touches established), or None.
* :func:`felt_at_endpoints`, :func:`trim_end`, :func:`cut_at` -- a visual end
  facing a gap that a walk felt its way into cut back to where a registration probe
  felt the cable, within the :class:`SpliceTolerances` (the ``exploration.splice_*_m``
  configuration keys); one nothing was felt past loses only its endpoint.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np

from perception.ordering import Ordering

Walk = tuple[int, int | None, Sequence[np.ndarray]]
"""(start endpoint, reached endpoint or None, felt points in order)."""
RegistrationPair = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(seen point, felt point, unit tangent) of one registration probe."""

__all__ = [
    "SpliceTolerances", "cut_at", "felt_at_endpoints", "repair_partners", "splice_walks",
    "trim_end",
]  # fmt: skip


@dataclass(frozen=True)
class SpliceTolerances:
    """How far a visual end facing a gap, where a walk felt its way on, may be cut back to
    its registration probe (metres).

    ``probe_near_m``, ``probe_back_m``: a probe belongs to the endpoint whose own
    segment passes within ``probe_near_m`` of the probe's seen point no more than
    ``probe_back_m`` of arc before that endpoint (:func:`felt_at_endpoints`).
    ``min_gap_m``, ``window_m``, ``max_off_m``: the end is cut at its point nearest the
    felt point, searched over the last ``window_m`` of arc only, and only when that
    point is within ``max_off_m``; kept points closer than ``min_gap_m`` to the felt
    point are dropped (:func:`cut_at`). Each is finite, > 0 and at most 1 m.
    """

    probe_near_m: float = 0.005
    probe_back_m: float = 0.04
    min_gap_m: float = 0.002
    window_m: float = 0.03
    max_off_m: float = 0.006

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            ok = isinstance(v, int | float) and not isinstance(v, bool)
            if not (ok and math.isfinite(v) and 0.0 < v <= 1.0):
                raise ValueError(
                    f"SpliceTolerances.{f.name} must be finite, in (0, 1] m, got {v!r}"
                )


def repair_partners(partner: dict[int, int], j: int, k: int) -> None:
    """Endpoints j and k are joined by touch: their former partners face each other now
    (``partner``: endpoint -> endpoint across its gap, changed in place)."""
    old_j, old_k = partner.pop(j, None), partner.pop(k, None)
    for e in (old_j, old_k):
        if e is not None:
            partner.pop(e, None)
    partner[j], partner[k] = k, j
    if old_j is not None and old_k is not None and old_j not in (j, k) and old_k not in (j, k):
        partner[old_j], partner[old_k] = old_k, old_j


def _heads_on(end_a: np.ndarray, tail_a: list[np.ndarray], end_b: np.ndarray) -> bool:
    """Whether a walk from ``end_a`` through ``tail_a`` was still heading toward ``end_b``
    when it stopped (its last steps, up to three, point within 90 degrees of where the
    other side ends): a walk turned away had left the cable or taken another."""
    if not tail_a:
        return True
    path = [np.asarray(end_a, dtype=float), *tail_a]
    heading = path[-1] - path[max(0, len(path) - 4)]
    return float(heading @ (np.asarray(end_b, dtype=float) - path[-1])) > 0.0


def _links(
    walks: Iterable[Walk],
    true_ends: set[int],
    partner: Mapping[int, int],
    endpoints: np.ndarray,
) -> tuple[dict[int, tuple[int, list[np.ndarray]]], dict[int, list[np.ndarray]], dict[int, int]]:
    link: dict[int, tuple[int, list[np.ndarray]]] = {}
    tails: dict[int, list[np.ndarray]] = {}
    for j, k, pts in walks:
        if k is not None and j not in link and k not in link:
            link[j] = (k, list(pts))
            link[k] = (j, list(pts)[::-1])
        elif k is None and pts and j in true_ends:
            tails[j] = list(pts)
    gap_from: dict[int, int] = {}  # endpoint -> endpoint across a gap it did not feel into
    for a, b in partner.items():
        if a not in link and b not in link and a != b:
            # the walks into the gap that stopped short still felt the cable: the gap joins
            # a's felt points, then b's backwards (the spline bridges what is left between),
            # when both were still heading toward each other's last point
            ta, tb = tails.pop(a, []), tails.pop(b, [])
            a_end, b_end = (ta or [endpoints[a]])[-1], (tb or [endpoints[b]])[-1]
            if not (_heads_on(endpoints[a], ta, b_end) and _heads_on(endpoints[b], tb, a_end)):
                ta, tb = [], []
            link[a], link[b] = (b, ta + tb[::-1]), (a, tb + ta[::-1])
            gap_from.update({e: o for e, o, t in ((a, b, ta), (b, a, tb)) if not t})
    return link, tails, gap_from


def splice_walks(
    ordering: Ordering | None,
    walks: Iterable[Walk],
    true_ends: set[int],
    partner: Mapping[int, int],
    registration_pairs: Sequence[RegistrationPair] = (),
    bridge: bool = False,
    tolerances: SpliceTolerances = SpliceTolerances(),
) -> np.ndarray | None:
    """The cable's points in order, spliced from its visual segments and tactile walks.

    A walk from endpoint j that reached endpoint k joins j to k through its
    felt points; a walk that found a true end (``true_ends``) extends its
    endpoint by its points; a gap nobody bridged still joins its two endpoints
    (``partner``) through the points of such walks into it from either side (when
    they still headed toward each other, :func:`_heads_on`), left for the spline to
    bridge. Walking this graph from an end
    gives one chain through every segment. None when the graph is not one open
    chain through all segments (then re-sort instead).

    ``bridge``: each visual end facing a gap is trimmed (:func:`trim_end`, with
    the ``registration_pairs`` felt before it, within ``tolerances``) before the
    spline bridges it.
    """
    if ordering is None or not ordering.segments:
        return None
    segments = ordering.segments
    link, tails, gap_from = _links(walks, true_ends, partner, np.asarray(ordering.endpoints))
    starts = [e for e in range(2 * len(segments)) if e not in link]
    if len(starts) != 2:
        return None
    felt = felt_at_endpoints(segments, registration_pairs, tolerances) if bridge else {}
    chain: list[np.ndarray] = list(tails.get(starts[0], []))[::-1]
    e, seen = starts[0], set()
    while True:
        s = e // 2
        if s in seen:
            return None
        seen.add(s)
        seg = np.asarray(segments[s], dtype=float).reshape(-1, 3)
        seg = seg if e % 2 == 0 else seg[::-1]
        if bridge and s != starts[0] // 2:  # entered across a gap: its visual end trimmed
            seg = trim_end(seg[::-1], felt.get(e), e not in gap_from, tolerances)[::-1]
        chain.extend(seg)
        out = e ^ 1
        if out not in link:
            chain.extend(tails.get(out, []))
            break
        e, pts = link[out]
        if bridge:  # leaving across a gap: its visual end is trimmed
            chain = list(
                trim_end(
                    np.asarray(chain, dtype=float).reshape(-1, 3),
                    felt.get(out),
                    walked=out not in gap_from,
                    tolerances=tolerances,
                )
            )
        chain.extend(pts)
    if len(seen) != len(segments):
        return None
    return np.asarray(chain, dtype=float).reshape(-1, 3)


def felt_at_endpoints(
    segments: Sequence[np.ndarray],
    registration_pairs: Sequence[RegistrationPair],
    tolerances: SpliceTolerances = SpliceTolerances(),
) -> dict[int, np.ndarray]:
    """Endpoint -> the felt point of the registration probe made just before it.

    A probe belongs to the endpoint whose own segment passes within
    ``tolerances.probe_near_m`` of the probe's seen point no more than
    ``tolerances.probe_back_m`` of arc before that endpoint (the nearest such
    endpoint along the arc).
    """
    near_m, back_m = tolerances.probe_near_m, tolerances.probe_back_m
    out: dict[int, np.ndarray] = {}
    for visual, felt, _tangent in registration_pairs:
        v, best = np.asarray(visual, dtype=float), None
        for e in range(2 * len(segments)):
            seg = np.asarray(segments[e // 2], dtype=float).reshape(-1, 3)
            chain = seg if e % 2 == 1 else seg[::-1]  # ending at endpoint e
            back = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(chain[::-1], axis=0), axis=1))][::-1]
            d = np.linalg.norm(chain - v, axis=1)
            k = int(np.argmin(d))
            if d[k] <= near_m and back[k] <= back_m and (best is None or back[k] < best[1]):
                best = (e, back[k])
        if best is not None and best[0] not in out:
            out[best[0]] = np.asarray(felt, dtype=float).reshape(3)
    return out


def cut_at(
    chain: np.ndarray,
    point: np.ndarray,
    tolerances: SpliceTolerances = SpliceTolerances(),
) -> np.ndarray:
    """``chain`` (ending at its endpoint) cut after its point nearest ``point``, which
    replaces the dropped end (kept points closer than ``tolerances.min_gap_m`` to it
    dropped too).

    Only the last ``tolerances.window_m`` of arc is searched (not an earlier pass of
    the cable); unchanged when ``point`` is farther than ``tolerances.max_off_m`` from it.
    """
    min_gap_m, window_m, max_off_m = tolerances.min_gap_m, tolerances.window_m, tolerances.max_off_m
    back = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(chain[::-1], axis=0), axis=1))][::-1]
    d = np.linalg.norm(chain - point, axis=1)
    d[back > window_m] = np.inf
    k = int(np.argmin(d))
    if not d[k] <= max_off_m:
        return chain
    if k > 0 and (chain[k] - chain[k - 1]) @ (point - chain[k]) < 0:
        k -= 1  # the felt point lies before chain[k]: keep only what precedes it
    kept = chain[: k + 1]
    kept = kept[np.r_[True, np.linalg.norm(kept[1:] - point, axis=1) > min_gap_m]]
    return np.vstack([kept, point[None]])


def trim_end(
    chain: np.ndarray,
    felt: np.ndarray | None,
    walked: bool = False,
    tolerances: SpliceTolerances = SpliceTolerances(),
) -> np.ndarray:
    """``chain`` (ending at a visual endpoint that faces a gap) with its end trimmed.

    The visual chain bends where an occluder cuts the cable (the skeleton of
    an obliquely cut end) and the spline would follow that bend. Where a walk
    felt its way on into the gap from there (``walked``), its felt points take
    over: the chain is cut back to the felt point of the endpoint's registration
    probe (:func:`cut_at`, within ``tolerances``), or without one the endpoint
    itself is dropped. Where nothing was felt past the probe (a walk sets out from
    the endpoint, not the probe), the seen points up to the gap are all that tells
    the cable's course there: only the endpoint is dropped. Without a probe or a
    walk the chain is unchanged. Chains of 3 points or fewer are not shortened.
    """
    chain = np.asarray(chain, dtype=float).reshape(-1, 3)
    if len(chain) <= 3:
        return chain
    if felt is not None and walked:
        return cut_at(chain, np.asarray(felt, dtype=float).reshape(3), tolerances)
    return chain[:-1] if walked or felt is not None else chain
