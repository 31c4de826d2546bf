"""What the leaves are given: devices, the motion layer, the recorder, parameters.

The runner (app layer) builds one :class:`Backends` and the tree builder
injects it into every leaf through ``functools.partial`` factories. Leaves only
see the Protocols below, never a concrete driver or ``robot.sim``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np

from perception.splicing import SpliceTolerances
from robot.interfaces import Camera, Clock, MotionHandle, TactileFrame, TactileSensor

MODES = ("paper", "default")
IDEAS = (
    "guarded_descent",  # one guarded descent checked at the tactile rate (paper: Δz steps)
    "prediction",  # next direction predicted from the curve / toward the gap's other end
    "alternating_rotation",  # search ±θ, ±2θ … closest first (paper: θ, 2θ … one way)
    "end_cone",  # narrower search at an endpoint facing no gap (a likely true end)
    "join_stop",  # stop when the exploration joins a seen segment
    "axis_height",  # tactile points on the cable axis (plane + radius), like the visual ones
    "firm_press",  # the descent stops at press_depth_m of deformation, not at first touch
    "averaged_map",  # the tactile map is the mean of the frames of a dwell_s pause
    "repair_gaps",  # a gap bridged to another endpoint than expected re-pairs the others
    "splice_order",  # the final order is spliced from the explorations' walks, not re-sorted
    "touch_registration",  # the visual cloud is shifted onto where the pad felt the cable
    "height_check",  # a "cable" contact far above the plane is an obstacle's edge, not the cable
    "directed_stop",  # stop at an endpoint only when arriving along it (not across, at a crossing)
    "crossing_step",  # at a cable-on-cable contact (self-crossing) the walk steps over it
    "probe_shift",  # the walk starts shifted by its registration probe's across-cable offset
    "pad_flip",  # a pose the arm cannot reach is tried again with the pad turned 180° about ẑ
    "other_cable",  # a contact on another cable's seen body is that cable, not this one going on
    "visual_clearance",  # lateral moves clear what the camera sees standing; no touch on top of it
)
# Ideas the default mode leaves off unless ``enabled_ideas`` names them: measured not to pay
# on the simulated cell (firm_press: cs2_occluded 72 touches vs 43 without, same accuracy;
# visual_clearance: random seeds 1000-1029, feelable completeness median 92.9 -> 91.7 %
# (mean 89.9 -> 87.5 %) for 30 % fewer touches and 22 % less robot time, topology 11/30 both).
DEFAULT_OFF = ("firm_press", "visual_clearance")


@runtime_checkable
class MotionController(Protocol):
    """The motion layer (``robot/motion.py``): every call returns a non-blocking handle."""

    def move_to(self, world_T_frame: np.ndarray, frame: str) -> MotionHandle: ...

    def move_linear(self, world_T_frame: np.ndarray, frame: str) -> MotionHandle: ...

    def guarded_move(
        self,
        direction_world: np.ndarray,
        speed: float,
        max_distance: float,
        stop_predicate: Callable[[TactileFrame], bool],
        frame: str,
    ) -> MotionHandle: ...

    def set_plane(self, point: np.ndarray, normal: np.ndarray) -> None: ...


@runtime_checkable
class Recorder(Protocol):
    """Where leaves put what the run record keeps (the app implements it over the record)."""

    def event(self, kind: str, **fields: Any) -> None: ...

    def touch(self, record: dict) -> None: ...

    def save_image(self, name: str, array: np.ndarray) -> None: ...

    def save_cloud(
        self, name: str, points: np.ndarray, colors: np.ndarray | None = None
    ) -> None: ...

    def save_json(self, name: str, obj: Any) -> None: ...


class MemoryRecorder:
    """A :class:`Recorder` that keeps everything in lists (tests, dry runs)."""

    def __init__(self) -> None:
        self.events: list[dict] = []
        self.touches: list[dict] = []
        self.images: dict[str, np.ndarray] = {}
        self.clouds: dict[str, np.ndarray] = {}
        self.json: dict[str, Any] = {}

    def event(self, kind: str, **fields: Any) -> None:
        self.events.append({"kind": kind, **fields})

    def touch(self, record: dict) -> None:
        self.touches.append(record)

    def save_image(self, name: str, array: np.ndarray) -> None:
        self.images[name] = np.asarray(array)

    def save_cloud(self, name: str, points: np.ndarray, colors: np.ndarray | None = None) -> None:
        self.clouds[name] = np.asarray(points)

    def save_json(self, name: str, obj: Any) -> None:
        self.json[name] = obj

    def kinds(self, kind: str) -> list[dict]:
        return [e for e in self.events if e["kind"] == kind]


@dataclass(frozen=True)
class ExplorationParams:
    """The seed's parameter table plus the choices where the seed is silent.

    Seed (Tab. I): ``d_min``, ``d_m``, ``t_P``, ``t_H`` (m), ``delta_y``,
    ``delta_z`` (m), ``theta`` (rad; the table's 15°). ``mode`` is ``paper``
    (the seed exactly) or ``default`` (the project's method).
    Beyond the seed: ``safe_height_m`` above the plane for lateral moves,
    ``max_steps_per_endpoint``, ``rotation_cone`` (rad, half-angle of the
    rotation search), ``end_cone`` (rad, ``default`` only: the narrower search
    at an endpoint the visual ordering says faces no gap, i.e. a likely true
    end), ``touch_threshold_m`` (deformation that counts as a
    touch), ``descent_speed_m_s`` and ``max_descent_m`` (the longest
    descent from the safe height) of a descent, ``max_depth_below_plane_m``
    (a descent ends at most this far below the plane; keep it under the
    safety envelope's limit so the motion layer never refuses a descent),
    ``touch_retries`` (extra tries of a failed touch), ``hover_height_m`` for
    the inspection pass, ``transit_height_m`` (above the plane, for the move
    to an endpoint's first exploration point), ``obstacle_margin_m``
    (``default``: a contact higher than the cable diameter + this is an
    obstacle), ``pad_pitch_m`` (taxel pitch), ``press_depth_m``
    (``default``: deformation at which a descent stops; keep it under the
    safety envelope's pad deformation limit), ``dwell_s`` (``default``: the
    pause whose frames are averaged into the tactile map), ``settle_s``
    (``paper``: the pause after each Δz step before its touch check),
    ``disabled_ideas`` / ``enabled_ideas`` (``default`` mode ideas switched
    off / on, for ablations; see :data:`IDEAS` and :data:`DEFAULT_OFF`).
    The default policy's tuning (``behaviours/policy.py``), each commented
    below with its idea and unit, ends the list.
    """

    mode: str = "default"
    d_min: float = 0.015
    d_m: float = 0.020
    t_P: float = 0.008
    t_H: float = 0.0011
    delta_y: float = 0.010
    delta_z: float = 0.0015
    theta: float = math.radians(15.0)
    safe_height_m: float = 0.02
    max_steps_per_endpoint: int = 40
    rotation_cone: float = math.radians(60.0)
    end_cone: float = math.radians(30.0)
    touch_threshold_m: float = 0.0002
    descent_speed_m_s: float = 0.02
    max_descent_m: float = 0.04
    max_depth_below_plane_m: float = 0.003
    touch_retries: int = 2
    hover_height_m: float = 0.02
    transit_height_m: float = 0.05
    obstacle_margin_m: float = 0.003
    pad_pitch_m: float = 0.004
    press_depth_m: float = 0.001
    dwell_s: float = 0.05
    settle_s: float = 0.02
    disabled_ideas: tuple[str, ...] = ()
    enabled_ideas: tuple[str, ...] = ()
    registration_back_m: float = 0.025  # touch_registration: probe this far before the endpoint
    registration_min_extra_m: float = 0.005  # touch_registration: seen arc needed past the probe
    probe_max_shift_m: float = 0.008  # probe_shift: a larger across-cable offset is a bad probe
    target_cone: float = math.radians(60.0)  # prediction: aim at the gap's end only within this
    obstacle_height_radii: float = 2.0  # height_check: higher pad stops (cable radii) = obstacle
    support_height_radii: float = 0.5  # height_check: lower "cable" stops (radii) = the support
    crossing_height_radii: float = 4.0  # crossing_step: up to this high = cable over cable
    crossing_max_steps: int = 3  # crossing_step: at most this many steps in a row over one
    crossing_max_turn: float = math.radians(60.0)  # crossing_step: a sharper turn = other branch
    crossing_min_balance: float = 0.1  # crossing_step: column balance below = a corner clip
    crossing_min_raise_m: float = 0.003  # crossing_step: a stop this much higher = raised branch
    other_cable_near_radii: float = 0.5  # other_cable: felt this near another's seen body (radii)
    clearance_radius_m: float = 0.013  # visual_clearance: the pad face's half-length + 1 mm
    clearance_margin_m: float = 0.002  # visual_clearance: kept over what the camera sees standing
    arrival_cone: float = math.radians(60.0)  # directed_stop: arriving = within this of inward
    join_exclude_d_min: float = 3.0  # join_stop: own segment this many d_min from the start
    # splice_order: a visual end facing a gap a walk felt into cut back to its probe (metres)
    splice_probe_near_m: float = SpliceTolerances.probe_near_m  # the probe this near its segment
    splice_probe_back_m: float = SpliceTolerances.probe_back_m  # and this much arc before the end
    splice_min_gap_m: float = SpliceTolerances.min_gap_m  # seen points this near the felt dropped
    splice_window_m: float = SpliceTolerances.window_m  # the cut searched over this last arc
    splice_max_off_m: float = SpliceTolerances.max_off_m  # no cut when the felt point is farther

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"ExplorationParams.mode must be one of {MODES}, got {self.mode!r}")
        for name in (f.name for f in fields(self) if f.type in ("float", float)):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"ExplorationParams.{name} must be finite and > 0, got {value}")
        unknown = (set(self.disabled_ideas) | set(self.enabled_ideas)) - set(IDEAS)
        if unknown:
            raise ValueError(
                f"ExplorationParams ideas: unknown {sorted(unknown)}; "
                f"the default mode's ideas are {IDEAS}"
            )
        if self.max_steps_per_endpoint < 1:
            raise ValueError("ExplorationParams.max_steps_per_endpoint must be >= 1")
        if self.crossing_max_steps < 0:
            raise ValueError("ExplorationParams.crossing_max_steps must be >= 0")
        if self.touch_retries < 0:
            raise ValueError("ExplorationParams.touch_retries must be >= 0")

    @property
    def splice_tolerances(self) -> SpliceTolerances:
        """The ``splice_*_m`` tolerances, for :func:`perception.splicing.splice_walks`."""
        return SpliceTolerances(
            probe_near_m=self.splice_probe_near_m,
            probe_back_m=self.splice_probe_back_m,
            min_gap_m=self.splice_min_gap_m,
            window_m=self.splice_window_m,
            max_off_m=self.splice_max_off_m,
        )

    def uses(self, idea: str) -> bool:
        """Whether the ``default`` mode's ``idea`` (one of :data:`IDEAS`) is on.

        ``paper`` uses none of them; ``default`` all but ``disabled_ideas``
        and :data:`DEFAULT_OFF` (unless in ``enabled_ideas``), for ablations.
        """
        if idea not in IDEAS:
            raise ValueError(f"unknown idea {idea!r}; one of {IDEAS}")
        if self.mode != "default" or idea in self.disabled_ideas:
            return False
        return idea not in DEFAULT_OFF or idea in self.enabled_ideas


Segmenter = Callable[..., Any]
"""``segment(rgb, depth_m, K, prompt) -> SegmentationResult`` (perception/segmentation.py)."""


@dataclass
class Backends:
    """Everything a leaf may use, filled by the runner (or by tests with fakes)."""

    camera: Camera
    motion: MotionController
    tactile: TactileSensor
    clock: Clock
    recorder: Recorder = field(default_factory=MemoryRecorder)
    params: ExplorationParams = field(default_factory=ExplorationParams)
    segmenter: Segmenter | None = None
    ground_truth: Any | None = None
    prompt: str = "shelf and cables"
    pad_frame: str = "pad"
    camera_frame: str = "camera"

    @classmethod
    def offline(cls, params: ExplorationParams | None = None) -> Backends:
        """Backends without devices: enough to build a tree to render or inspect it.

        Ticking such a tree fails in the first leaf that needs a device.
        """
        from robot.clock import VirtualClock

        return cls(
            camera=None,
            motion=None,
            tactile=None,
            clock=VirtualClock(),  # type: ignore[arg-type]
            params=params or ExplorationParams(),
        )
