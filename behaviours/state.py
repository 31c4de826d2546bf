"""The values leaves pass each other on the blackboard while a cable is rebuilt.

* :class:`CableWork` -- one cluster being reconstructed: its sorted visual
  points and endpoints, the endpoints already reached, the tactile points,
  the touches and the reasons of what went wrong. Mutable: the exploration
  leaves add to it.
* :class:`EndpointTask` -- one endpoint to explore from (what the ``ForEach``
  over endpoints iterates).
* :class:`ExplorationState` -- Algorithm 2's loop state for one endpoint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.exploration import RotationSchedule
from perception.ordering import Ordering
from perception.plane import Plane
from perception.spline import CableSpline


@dataclass
class CableWork:
    """One cluster on its way to a cable model."""

    index: int
    mask: np.ndarray | None = None
    color: np.ndarray | None = None
    skeleton: np.ndarray | None = None  # bool skeleton image
    radius_m: float = 0.0
    chains: list[np.ndarray] = field(default_factory=list)  # default mode: ordered 3-D chains
    skeleton_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    skeleton_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    down_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    proj_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ordering: Ordering | None = None
    sorted_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    segments: list[np.ndarray] = field(default_factory=list)
    endpoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    reached: set[int] = field(default_factory=set)
    partner: dict[int, int] = field(default_factory=dict)  # endpoint -> endpoint across its gap
    # one per finished exploration: (start endpoint, reached endpoint or None, points in order)
    walks: list[tuple[int, int | None, list[np.ndarray]]] = field(default_factory=list)
    true_ends: set[int] = field(default_factory=set)  # endpoints whose walk found a true end
    tactile_points: list[np.ndarray] = field(default_factory=list)
    # (visual point, felt point, unit tangent) of each registration probe (touch_registration)
    registration_pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=list)
    touches: int = 0
    reasons: list[str] = field(default_factory=list)
    merged_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    final_ordering: Ordering | None = None
    final_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    spline: CableSpline | None = None

    def tactile_array(self) -> np.ndarray:
        return np.array(self.tactile_points).reshape(-1, 3)


@dataclass(frozen=True)
class EndpointTask:
    """Explore past ``point`` (endpoint ``index`` of ``cable``), coming from ``previous_point``.

    ``history`` is the visual chain leading to the endpoint (endpoint last);
    ``target``/``target_tangent`` name the matching endpoint across a gap
    when the ordering knows it (used by the ``default`` mode's prediction).
    """

    cable: CableWork
    index: int
    point: np.ndarray
    previous_point: np.ndarray
    history: np.ndarray
    target: np.ndarray | None = None
    target_tangent: np.ndarray | None = None


@dataclass
class ExplorationState:
    """Algorithm 2's loop variables for one endpoint."""

    task: EndpointTask
    plane: Plane
    schedule: RotationSchedule
    R_d: np.ndarray
    last_point: np.ndarray
    history: list[np.ndarray]
    target: np.ndarray | None = None  # the matching endpoint across the gap (prediction)
    target_tangent: np.ndarray | None = None
    steps: int = 0
    target_point: np.ndarray | None = None
    pose_above: np.ndarray | None = None  # world_T_pad at the safe height over target_point
    pad_down: bool = False  # the pad may be below the safe height
    touched: bool = False
    contact_pose: np.ndarray | None = None  # world_T_pad where the descent stopped
    contact_time: float = 0.0
    tactile_map: np.ndarray | None = None
    indicator: float = 0.0
    decision: str = ""  # cable | plane | none | unreachable | abandon
    failure: str = ""  # kind of the last failure: unreachable | fault | sensor
    failure_reason: str = ""
    done: bool = False
    reason: str = ""
    new_points: list[np.ndarray] = field(default_factory=list)
    added: list[np.ndarray] = field(default_factory=list)  # this walk's tactile points, in order
    reached: int | None = None  # the endpoint this walk reached
    true_end: bool = False  # the walk ended because the bounded search found nothing
    # default (touch_registration): a first probe on the visible cable before the endpoint
    registration_point: np.ndarray | None = None  # visual point to probe (pending while set)
    registration_tangent: np.ndarray | None = None
    probing_registration: bool = False

    def finish(self, reason: str) -> None:
        if not self.done:
            self.done = True
            self.reason = reason


def endpoint_tasks(cable: CableWork, ordering: Ordering) -> list[EndpointTask]:
    """One task per endpoint of ``ordering`` (segment k has endpoints 2k, 2k+1).

    The history of an endpoint is its segment oriented so the endpoint comes
    last. When the endpoint faces a gap, the other end of the gap is its
    ``target`` and the direction the cable goes on into that segment (minus
    its outward direction) the ``target_tangent``. Sets ``cable.partner``
    (endpoint -> endpoint across its gap).
    """
    across: dict[int, int] = {}
    for gap in ordering.gaps:
        a, b = gap.endpoints
        across[a], across[b] = b, a
    cable.partner = dict(across)
    tasks = []
    for e, point in enumerate(ordering.endpoints):
        seg = np.asarray(ordering.segments[e // 2], dtype=float)
        chain = seg if e % 2 == 1 else seg[::-1]
        other = across.get(e)
        tasks.append(EndpointTask(
            cable=cable, index=e, point=np.asarray(point, dtype=float).copy(),
            previous_point=np.asarray(ordering.previous_points[e], dtype=float).copy(),
            history=chain.copy(),
            target=None if other is None else np.asarray(ordering.endpoints[other]).copy(),
            target_tangent=None if other is None else -np.asarray(ordering.directions[other]),
        ))
    return tasks


def splice_walks(cable: CableWork, bridge: bool = False) -> np.ndarray | None:
    """The cable's points in order, spliced from its visual segments and tactile walks.

    Segment s of ``cable.ordering`` has endpoints 2s, 2s+1. A walk from
    endpoint j that reached endpoint k joins j to k through its tactile points
    (in the order they were felt); a walk that found a true end extends its
    endpoint by its points; a gap nobody bridged still joins its two
    endpoints (``cable.partner``), left for the spline to bridge. Walking this
    graph from an end gives one chain through every segment -- the topology the
    touches established, which a fresh sort of the merged cloud can get wrong
    at crossings. Returns None when the graph is not one open chain through
    all segments (then re-sort instead).

    ``bridge`` (``default``): each visual end facing a gap is trimmed
    (:func:`trim_end`: cut back to its registration probe's felt point, or
    its endpoint dropped where a walk crossed the gap) before the spline
    bridges it.
    """
    o = cable.ordering
    if o is None or not o.segments:
        return None
    n_end = 2 * len(o.segments)
    link: dict[int, tuple[int, list[np.ndarray]]] = {}
    tails: dict[int, list[np.ndarray]] = {}
    for j, k, pts in cable.walks:
        if k is not None and j not in link and k not in link:
            link[j] = (k, list(pts))
            link[k] = (j, list(pts)[::-1])
        elif k is None and pts and j in cable.true_ends:
            tails[j] = list(pts)
    gap_from: dict[int, int] = {}  # endpoint -> endpoint across a bare gap
    for a, b in cable.partner.items():
        if a not in link and b not in link and a != b:
            link[a], link[b] = (b, []), (a, [])
            gap_from[a], gap_from[b] = b, a
    starts = [e for e in range(n_end) if e not in link]
    if len(starts) != 2:
        return None
    felt = _felt_at_endpoints(cable) if bridge else {}
    chain: list[np.ndarray] = list(tails.get(starts[0], []))[::-1]
    e, seen = starts[0], set()
    while True:
        s = e // 2
        if s in seen:
            return None
        seen.add(s)
        seg = np.asarray(o.segments[s], dtype=float).reshape(-1, 3)
        seg = seg if e % 2 == 0 else seg[::-1]
        if bridge and s != starts[0] // 2:  # entered across a gap: its visual end trimmed
            seg = trim_end(seg[::-1], felt.get(e), walked=e not in gap_from)[::-1]
        chain.extend(seg)
        out = e ^ 1
        if out not in link:
            chain.extend(tails.get(out, []))
            break
        e, pts = link[out]
        if bridge:  # leaving across a gap: its visual end is trimmed
            chain = list(trim_end(np.asarray(chain, dtype=float).reshape(-1, 3),
                                  felt.get(out), walked=out not in gap_from))
        chain.extend(pts)
    if len(seen) != len(o.segments):
        return None
    return np.asarray(chain, dtype=float).reshape(-1, 3)


def _felt_at_endpoints(cable: CableWork, near_m: float = 0.005,
                       back_m: float = 0.025) -> dict[int, np.ndarray]:
    """Endpoint -> the felt point of the registration probe made just before it.

    A probe belongs to the endpoint whose own segment passes within
    ``near_m`` of the probe's visual point no more than ``back_m`` of arc
    before that endpoint (the nearest such endpoint along the arc).
    """
    o = cable.ordering
    out: dict[int, np.ndarray] = {}
    for visual, felt, _tangent in cable.registration_pairs:
        v, best = np.asarray(visual, dtype=float), None
        for e in range(2 * len(o.segments)):
            seg = np.asarray(o.segments[e // 2], dtype=float).reshape(-1, 3)
            chain = seg if e % 2 == 1 else seg[::-1]  # ending at endpoint e
            back = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(chain[::-1], axis=0),
                                                       axis=1))][::-1]
            d = np.linalg.norm(chain - v, axis=1)
            k = int(np.argmin(d))
            if d[k] <= near_m and back[k] <= back_m and (best is None or back[k] < best[1]):
                best = (e, back[k])
        if best is not None and best[0] not in out:
            out[best[0]] = np.asarray(felt, dtype=float).reshape(3)
    return out


def _cut_at(chain: np.ndarray, point: np.ndarray, min_gap_m: float = 0.002,
            window_m: float = 0.03, max_off_m: float = 0.006) -> np.ndarray:
    """``chain`` (ending at its endpoint) cut after its point nearest ``point``, which
    replaces the dropped end (kept points closer than ``min_gap_m`` to it dropped too).

    Only the last ``window_m`` of arc is searched (not an earlier pass of the
    cable); unchanged when ``point`` is farther than ``max_off_m`` from it.
    """
    back = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(chain[::-1], axis=0), axis=1))][::-1]
    d = np.linalg.norm(chain - point, axis=1)
    d[back > window_m] = np.inf
    k = int(np.argmin(d))
    if not d[k] <= max_off_m:
        return chain
    if k > 0 and (chain[k] - chain[k - 1]) @ (point - chain[k]) < 0:
        k -= 1  # the felt point lies before chain[k]: keep only what precedes it
    kept = chain[:k + 1]
    kept = kept[np.r_[True, np.linalg.norm(kept[1:] - point, axis=1) > min_gap_m]]
    return np.vstack([kept, point[None]])


def trim_end(chain: np.ndarray, felt: np.ndarray | None, walked: bool = False
             ) -> np.ndarray:
    """``chain`` (ending at a visual endpoint that faces a gap) with its end trimmed.

    The visual chain bends where an occluder cuts the cable (the skeleton of
    an obliquely cut end) and the spline would follow that bend. With the
    felt point of the endpoint's registration probe (``registration_back_m``
    before the end: where the cable really is) the chain is cut back to it;
    else, when a walk felt its way across the gap from there (``walked``),
    the endpoint itself is dropped (the walk's points take over); else the
    chain is unchanged. Chains of 3 points or fewer are not shortened.
    """
    chain = np.asarray(chain, dtype=float).reshape(-1, 3)
    if len(chain) <= 3:
        return chain
    if felt is not None:
        return _cut_at(chain, np.asarray(felt, dtype=float).reshape(3))
    return chain[:-1] if walked else chain
