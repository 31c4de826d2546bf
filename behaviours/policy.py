"""Exploration policies: what Algorithm 2 does at each choice, one class per mode.

The exploration leaves (``behaviours/exploration.py``, ``motion.py``,
``sensing.py``) hold no geometry and test no mode: they ask the policy of the
run (:func:`policy_for`, chosen by ``parameters.mode``) for

* the rotation search and the gap's other end (:meth:`~ExplorationPolicy.search`),
  and a registration probe before the endpoint (:meth:`~ExplorationPolicy.probe`);
* the descent (:meth:`~ExplorationPolicy.descent`) and how the tactile map is
  read (:attr:`~ExplorationPolicy.averages_map`);
* the contact decision and the felt point (:meth:`~ExplorationPolicy.classify`,
  :meth:`~ExplorationPolicy.contact_point`);
* the next heading (:meth:`~ExplorationPolicy.next_heading`) and the crossings
  (:meth:`~ExplorationPolicy.suspects_crossing`, :meth:`~ExplorationPolicy.step_over`);
* the stop test (:meth:`~ExplorationPolicy.stop_exclusions`,
  :meth:`~ExplorationPolicy.joins_seen`);
* after the explorations (``behaviours/cable.py``): whether the touches register
  the visual points (:attr:`~ExplorationPolicy.registers_touches`) and the cable's
  final order spliced from the walks (:meth:`~ExplorationPolicy.splice`).

``paper`` is the seed exactly; ``default`` is the project's method, each of its
:data:`~behaviours.backends.IDEAS` an option that ``exploration.disabled_ideas``
/ ``enabled_ideas`` switch (ablations). Policies are registered by name
(:func:`register_policy`, in the manner of pyrobosim's planner registry) and
hold no state: the loop state is the :class:`~behaviours.state.ExplorationState`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from behaviours.backends import IDEAS, ExplorationParams
from behaviours.state import CableWork, Decision, EndpointTask, ExplorationState, splice_walks
from perception import exploration as geo
from perception import tactile, walk
from perception.plane import Plane

_POLICIES: dict[str, type[ExplorationPolicy]] = {}


def register_policy(name: str) -> Callable[[type[ExplorationPolicy]], type[ExplorationPolicy]]:
    """Class decorator: make a policy available as ``parameters.mode: <name>``."""

    def add(cls: type[ExplorationPolicy]) -> type[ExplorationPolicy]:
        if name in _POLICIES:
            raise ValueError(f"an exploration policy named {name!r} is already registered")
        _POLICIES[name] = cls
        cls.name = name
        return cls

    return add


def policy_names() -> tuple[str, ...]:
    return tuple(_POLICIES)


@functools.lru_cache(maxsize=32)
def policy_for(params: ExplorationParams) -> ExplorationPolicy:
    """The registered policy of ``params.mode``, with ``params`` as its options."""
    try:
        cls = _POLICIES[params.mode]
    except KeyError:
        raise ValueError(
            f"no exploration policy named {params.mode!r}; registered: {', '.join(_POLICIES)}"
        ) from None
    return cls(params)


@dataclass(frozen=True)
class Search:
    """Where an endpoint's walk goes: its rotation search and the gap's other end."""

    schedule: geo.RotationSchedule
    target: np.ndarray | None
    target_tangent: np.ndarray | None


@dataclass(frozen=True)
class Descent:
    """One descent: guarded (one move, the touch test at the tactile rate) or in Δz steps."""

    guarded: bool
    max_travel_m: float  # from the safe height; never past max_depth_below_plane_m
    touch_threshold_m: float  # the guarded move's stop (a step's check: params.touch_threshold_m)


@dataclass(frozen=True)
class Verdict:
    """A contact decision and the event that explains it (``kind`` and fields), if any."""

    decision: Decision
    event: dict | None = None


class ExplorationPolicy:
    """The seed's Algorithm 2 (the ``paper`` policy); subclasses change its choices."""

    name = ""

    def __init__(self, params: ExplorationParams) -> None:
        self.params = params

    def uses(self, idea: str) -> bool:
        """Whether ``idea`` (one of :data:`~behaviours.backends.IDEAS`) is on: never here."""
        return False

    # -- setting out -------------------------------------------------------------------------
    def search(self, task: EndpointTask, R_d: np.ndarray) -> Search:
        """θ rotations one way within ``rotation_cone``, about R_d; the ordering's target."""
        schedule = geo.RotationSchedule(self.params.theta, self.params.rotation_cone, "paper")
        schedule.reset(R_d)
        return Search(schedule, task.target, task.target_tangent)

    def probe(
        self, task: EndpointTask, plane: Plane
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """A seen point to touch before the endpoint, and the tangent there: none."""
        return None, None

    # -- one touch ---------------------------------------------------------------------------
    def descent(self) -> Descent:
        p = self.params
        limit = min(p.max_descent_m, p.safe_height_m + p.max_depth_below_plane_m)
        return Descent(False, limit, p.touch_threshold_m)

    @property
    def averages_map(self) -> bool:
        """The tactile map is the mean of a ``dwell_s`` pause (else the first frame)."""
        return False

    def flips_pad(self, st: ExplorationState) -> bool:
        """Whether this step's unreachable pose is retried with the pad turned 180°: never."""
        return False

    def classify(self, st: ExplorationState, indicator: float) -> Verdict:
        """‖H‖ > t_H: cable, else plane."""
        return Verdict(Decision.CABLE if indicator > self.params.t_H else Decision.PLANE)

    def contact_point(self, st: ExplorationState) -> np.ndarray:
        """The tactile map's centroid, in the world, projected on the plane."""
        c = tactile.contact_centroid(st.tactile_map, self.params.pad_pitch_m)
        return geo.tactile_point_to_world(st.contact_pose, c, st.plane.point, st.plane.normal)

    # -- the walk ----------------------------------------------------------------------------
    def next_heading(self, st: ExplorationState, p_new: np.ndarray) -> np.ndarray:
        """R_d from the last point to p_new (ValueError when they coincide)."""
        return geo.orientation_from(st.plane.normal, st.last_point, p_new)

    def after_probe(self, st: ExplorationState, felt: np.ndarray) -> None:
        """What a registration probe's felt point changes in the walk: nothing."""

    def suspects_crossing(self, st: ExplorationState) -> dict | None:
        """A cable contact that is the other branch at a crossing (its event), or None."""
        return None

    def steps_over(self, st: ExplorationState) -> bool:
        """Whether a ``crossing`` decision is stepped over now."""
        return False

    def step_over(self, st: ExplorationState) -> tuple[np.ndarray, np.ndarray]:
        """(p_new, R_d) of a step over a crossing."""
        raise NotImplementedError(f"the {self.name} policy does not step over crossings")

    # -- the stop test -----------------------------------------------------------------------
    def stop_exclusions(self, st: ExplorationState) -> list[int]:
        """Endpoints the stop test ignores: the start (every other counts, the seed's
        "at least one endpoint"; a reached one is no longer a start but still an end)."""
        return [st.task.index]

    def joins_seen(self, st: ExplorationState) -> bool:
        """Whether the walk has joined the seen cable (away from its start): never."""
        return False

    @property
    def repairs_gaps(self) -> bool:
        """Whether a bridge to another endpoint than expected re-pairs the gaps."""
        return False

    # -- after the explorations --------------------------------------------------------------
    @property
    def registers_touches(self) -> bool:
        """Whether the registration probes shift the visual points (``RegisterTouch``)."""
        return False

    def splice(self, cable: CableWork) -> np.ndarray | None:
        """The cable's points in order, spliced from its segments and walks; None: the
        merged points are sorted again (the seed's second ``EndpointsDetection``)."""
        return None


register_policy("paper")(ExplorationPolicy)
PaperPolicy = ExplorationPolicy


@register_policy("default")
class DefaultPolicy(ExplorationPolicy):
    """The project's method: the seed plus every idea of :data:`IDEAS` that is on."""

    def __init__(self, params: ExplorationParams) -> None:
        super().__init__(params)
        self.ideas = frozenset(i for i in IDEAS if params.uses(i))

    def uses(self, idea: str) -> bool:
        if idea not in IDEAS:
            raise ValueError(f"unknown idea {idea!r}; one of {IDEAS}")
        return idea in self.ideas

    def _in_gap(self, task: EndpointTask) -> bool:
        if self.uses("repair_gaps"):
            return task.index in task.cable.partner
        return task.target is not None

    def search(self, task: EndpointTask, R_d: np.ndarray) -> Search:
        p = self.params
        cone = p.rotation_cone
        if self.uses("end_cone") and not self._in_gap(task):
            cone = min(p.end_cone, p.rotation_cone)  # a likely true end: search narrower
        order = "default" if self.uses("alternating_rotation") else "paper"
        schedule = geo.RotationSchedule(p.theta, cone, order)
        schedule.reset(R_d)
        target, tangent = task.target, task.target_tangent
        cable = task.cable
        if self.uses("repair_gaps") and cable.ordering is not None:
            other = cable.partner.get(task.index)
            target = None if other is None else np.asarray(cable.endpoints[other])
            tangent = None if other is None else -np.asarray(cable.ordering.directions[other])
        return Search(schedule, target, tangent)

    def probe(self, task, plane):
        if not self.uses("touch_registration"):
            return None, None
        return walk.registration_probe(
            task.history,
            plane.point,
            plane.normal,
            self.params.registration_back_m,
            self.params.registration_min_extra_m,
        )

    def descent(self) -> Descent:
        d = super().descent()
        thr = d.touch_threshold_m
        if self.uses("firm_press"):
            thr = max(thr, self.params.press_depth_m)
        return Descent(self.uses("guarded_descent"), d.max_travel_m, thr)

    @property
    def averages_map(self) -> bool:
        return self.uses("averaged_map")

    def flips_pad(self, st):
        # the 6 x 2 pad is symmetric under a half turn about its normal: the felt point (the
        # map's centroid through the contact pose) and the column balance are the same. Only
        # for the directions nearest the heading (the search's base, +θ, -θ): a wider try
        # seldom finds the cable, and each flipped try is one more touch (cs2_occluded: 3)
        return self.uses("pad_flip") and st.schedule.tries <= 2

    def _crossing_walk(self, st: ExplorationState) -> bool:
        return self.uses("crossing_step") and self._in_gap(st.task) and st.felt_any

    def _short_gap(self, st: ExplorationState) -> bool:
        """A gap walk whose other end lies within d_min of its start (vision lost the
        cable for less than a stop distance, as under the upper cable of a crossing)."""
        if st.target is None or not self._in_gap(st.task):
            return False
        z = st.plane.normal
        chord = np.asarray(st.target) - np.asarray(st.task.point)
        return float(np.linalg.norm(chord - (chord @ z) * z)) < self.params.d_min

    def classify(self, st, indicator):
        verdict = self._classify_height(st, indicator)
        if verdict.decision == Decision.CABLE and self.uses("other_cable"):
            return self._other_cable(st) or verdict
        return verdict

    def _other_cable(self, st: ExplorationState) -> Verdict | None:
        """A single-cable-high contact whose felt point lies on another cluster's seen body
        (within ``other_cable_near_radii`` of this cable's radius, across the plane): that
        cable, not this one going on (a walk past a seen tip onto a neighbour, or along
        it). Higher contacts (crossings, obstacles) are the height checks' to judge."""
        others = st.task.cable.others_seen
        p, r = self.params, st.task.cable.radius_m
        if (
            len(others) == 0
            or st.contact_height > p.obstacle_height_radii * r + p.obstacle_margin_m
        ):
            return None
        near2 = geo.squared_distances_in_plane(others, self.contact_point(st), st.plane.normal)
        dist = float(np.sqrt(np.min(near2)))
        if dist > p.other_cable_near_radii * r:
            return None
        return Verdict(
            Decision.PLANE,
            {
                "kind": "other_cable",
                "cable": st.task.cable.index,
                "endpoint": st.task.index,
                "distance_m": dist,
                "point": st.target_point.tolist(),
            },
        )

    def _classify_height(self, st: ExplorationState, indicator: float) -> Verdict:
        verdict = super().classify(st, indicator)
        if verdict.decision != Decision.CABLE or not self.uses("height_check"):
            return verdict
        p, r = self.params, st.task.cable.radius_m
        h = st.contact_height
        where = {"cable": st.task.cable.index, "endpoint": st.task.index, "height_m": h}
        if h < p.support_height_radii * r:
            # the pad went down as low as the support itself (on a cable it stops about a
            # diameter up): what curved the map was the support's texture or a cable's side
            # at the pad's edge, and the felt point is not on a cable's axis
            return Verdict(
                Decision.PLANE, {"kind": "support", **where, "point": st.target_point.tolist()}
            )
        limit = p.obstacle_height_radii * r + p.obstacle_margin_m
        first_in_short_gap = self.uses("crossing_step") and self._short_gap(st) and not st.added
        balance = walk.column_balance(st.tactile_map)
        if first_in_short_gap and h <= limit and balance < p.crossing_min_balance:
            # the first step into a gap shorter than d_min clips a cable end with one
            # column: the other end's tip (or another cable's), not the cable going on
            return Verdict(
                Decision.PLANE,
                {
                    "kind": "clip",
                    "cable": st.task.cable.index,
                    "endpoint": st.task.index,
                    "balance": balance,
                    "point": st.target_point.tolist(),
                },
            )
        crossing = p.crossing_height_radii * r + p.obstacle_margin_m
        crossing_walk = self._crossing_walk(st) or first_in_short_gap
        if limit < h <= crossing and crossing_walk:
            # as high as two cables: one over the other. A walk already on the raised
            # (upper) branch feels its own cable there. The first step into a gap shorter
            # than d_min counts too: the cable goes on under the other one there
            upper = st.crossing.on_raised
            return Verdict(
                Decision.CABLE if upper else Decision.CROSSING,
                {"kind": "crossing", **where, "upper": upper, "point": st.target_point.tolist()},
            )
        if h > limit:  # the pad stopped on something standing on the support
            return Verdict(
                Decision.PLANE,
                {"kind": "obstacle", **where, "limit_m": limit, "point": st.target_point.tolist()},
            )
        return verdict

    def contact_point(self, st):
        point = super().contact_point(st)
        if not self.uses("axis_height"):
            return point
        n = st.plane.normal
        point = point + st.task.cable.radius_m * n  # on the cable axis, like the seen points
        raise_m = st.contact_raise
        if (
            self.uses("crossing_step")
            and self._in_gap(st.task)
            and raise_m > self.params.crossing_min_raise_m
        ):
            point = point + raise_m * n  # the cable lies raised, over the other branch
        return point

    def _predicted(self, st: ExplorationState, hist: np.ndarray) -> np.ndarray:
        z = st.plane.normal
        target = (
            st.target if walk.target_ahead(hist, st.target, z, self.params.target_cone) else None
        )
        d = geo.predict_direction(
            hist,
            z,
            target=target,
            target_tangent=st.target_tangent if target is not None else None,
            step=self.params.delta_y,
        )
        return geo.orientation_along(z, d)

    def next_heading(self, st, p_new):
        if not self.uses("prediction"):
            return super().next_heading(st, p_new)
        return self._predicted(st, np.vstack([*st.history[-4:], p_new]))

    def after_probe(self, st, felt):
        if self.uses("probe_shift"):
            tangent = (
                st.registration_tangent if st.registration_tangent is not None else st.R_d[:, 1]
            )
            d = walk.shift_across(
                felt - st.target_point, tangent, st.plane.normal, self.params.probe_max_shift_m
            )
            if d is not None:
                st.history = [q + d for q in st.history]
                st.last_point = st.last_point + d
        st.crossing.ref_height = st.contact_height
        if st.contact_height is not None and self.uses("crossing_step"):
            # the pad's stop on the cable lying flat: less the lift the camera saw there (a
            # probe on a pass over another cable read 4 mm high, and a walk rising onto
            # a crossing under a sheet later felt itself 0.7 mm "raised" only)
            st.crossing.ref_height -= self._seen_lift(st)

    @staticmethod
    def _seen_lift(st: ExplorationState) -> float:
        """How far (m) above its axis height (the plane + r) the seen cable lies at the
        registration probe: the visual point nearest the probe, 0 where it lies lower."""
        seen = np.asarray(st.task.history, dtype=float).reshape(-1, 3)
        if st.target_point is None or not len(seen):
            return 0.0
        z = st.plane.normal
        near = int(np.argmin(geo.squared_distances_in_plane(seen, st.target_point, z)))
        axis = float((seen[near] - st.plane.point) @ z)
        return max(0.0, axis - st.task.cable.radius_m)

    def suspects_crossing(self, st):
        p = self.params
        if not (self._crossing_walk(st) and st.crossing.crossed < p.crossing_max_steps):
            return None
        balance = walk.column_balance(st.tactile_map)
        turn = walk.turn_angle(
            st.schedule.base[:, 1], st.new_points[0] - st.last_point, st.plane.normal
        )
        if balance < p.crossing_min_balance or turn > p.crossing_max_turn:
            # a corner clip (the cable under one column only) or a felt point off the
            # heading: near a crossing, the other branch (or the cloth it tents)
            return {
                "kind": "crossing",
                "cable": st.task.cable.index,
                "endpoint": st.task.index,
                "balance": balance,
                "turn_deg": float(np.degrees(turn)),
                "point": st.target_point.tolist(),
            }
        return None

    def steps_over(self, st):
        return st.crossing.crossed < self.params.crossing_max_steps

    def step_over(self, st):
        """Along the last good heading (or the curve predicted from it): the cable goes
        on under (or over) the other branch."""
        z = st.plane.normal
        R_d = st.schedule.base
        if self.uses("prediction"):  # the curve (and the gap's other end) ahead
            try:
                R_d = self._predicted(st, np.vstack(st.history[-4:]))
            except ValueError:
                pass  # too short a history: the last good heading
        ahead = geo.project_on_plane(
            geo.exploration_point(st.last_point, R_d, self.params.delta_y), st.plane.point, z
        )
        p_new = ahead
        if self.uses("axis_height"):
            p_new = ahead + st.task.cable.radius_m * z
            if st.crossing.on_raised:
                p_new = p_new + max(st.contact_raise, 0.0) * z  # the walk is the upper branch
        return p_new, R_d

    def stop_exclusions(self, st):
        exclude = super().stop_exclusions(st)
        cable = st.task.cable
        if self.uses("directed_stop") and cable.ordering is not None and len(st.history) > 1:
            exclude += walk.departing_endpoints(
                st.history[-1] - st.history[-2], cable.ordering.directions, self.params.arrival_cone
            )
        return exclude

    def joins_seen(self, st):
        if not self.uses("join_stop"):
            return False
        seen = walk.seen_points(
            st.task.cable.segments,
            st.task.history,
            self.params.join_exclude_d_min * self.params.d_min,
        )
        return bool(len(seen)) and geo.within(st.last_point, seen, self.params.d_min) is not None

    @property
    def repairs_gaps(self):
        return self.uses("repair_gaps")

    @property
    def registers_touches(self):
        return self.uses("touch_registration")

    def splice(self, cable):
        """The walks' topology, each visual end facing a gap that a walk felt its way into
        cut back to its registration probe (``exploration.splice_*_m``), one nothing was
        felt past less its endpoint only; None when that is not one open chain."""
        if not self.uses("splice_order"):
            return None
        return splice_walks(cable, bridge=True, tolerances=self.params.splice_tolerances)


__all__ = [
    "DefaultPolicy", "Descent", "ExplorationPolicy", "PaperPolicy", "Search", "Verdict",
    "policy_for", "policy_names", "register_policy",
]  # fmt: skip
