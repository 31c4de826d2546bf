"""The cell configuration: a typed, validated schema loaded from YAML.

One file per cell (``config/cell.sim.yaml`` is the default,
``config/cell.real.yaml`` describes the paper's hardware). Unknown keys, wrong
types and out-of-range values raise :class:`ConfigError` whose message names
the key path and what is allowed, e.g.::

    cell.sim.yaml: parameters.d_min: Input should be greater than 0 (got -0.01)

The defaults of ``parameters`` are the seed paper's table. Calibration
(hand-eye, pad offset, tactile volts -> metres) is data here, never constants
in code.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from robot.yaml_file import read_yaml

CONFIG_DIR = Path(__file__).resolve().parent / "defaults"
DEFAULT_CONFIG = CONFIG_DIR / "cell.sim.yaml"

# Lower bound of every period and timeout, upper bound of every rate (the door's own
# rule, applied by name to every field of every section, new ones included).
MIN_PERIOD_S = 1e-4
MAX_RATE_HZ = 1.0 / MIN_PERIOD_S
MAX_COORDINATE_M = 10.0  # any position in the cell (workspace, calibration) lies within 10 m


PositiveM = Annotated[float, Field(gt=0.0, le=1.0)]
Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M)]
Angle = Annotated[float, Field(ge=-360.0, le=360.0)]  # degrees
JointAngle = Annotated[float, Field(ge=-2 * math.pi, le=2 * math.pi)]  # radians


class ConfigError(ValueError):
    """A configuration file that does not validate; the message names the key."""


def _floats(value: Any) -> list[float]:
    if isinstance(value, float):
        return [value]
    if isinstance(value, tuple | list):
        return [x for v in value for x in _floats(v)]
    return []


class _Strict(BaseModel):
    """Base of every section: unknown keys refused, values frozen, every float finite.

    ``allow_inf_nan=False`` refuses NaN and infinity in every float field (nested
    tuples and lists too); :meth:`_unit_ranges` adds the rules that follow from a
    field's unit suffix: ``*_period_s`` and ``*_timeout_s`` at least
    :data:`MIN_PERIOD_S`, ``*_hz`` at most :data:`MAX_RATE_HZ`.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="after")
    def _unit_ranges(self) -> Any:
        for name in type(self).model_fields:
            value = getattr(self, name)
            vals = _floats(value) if not isinstance(value, BaseModel) else []
            if not vals:
                continue
            if name.endswith(("_period_s", "_timeout_s")) and min(vals) < MIN_PERIOD_S:
                raise ValueError(f"{name} must be at least {MIN_PERIOD_S} s (got {min(vals)})")
            if name.endswith("_hz") and max(vals) > MAX_RATE_HZ:
                raise ValueError(f"{name} must be at most {MAX_RATE_HZ:g} Hz (got {max(vals)})")
        return self


class Parameters(_Strict):
    """The seed's parameter table (Tab. I) and the method's mode."""

    mode: Literal["paper", "default"] = "default"
    d_min: PositiveM = 0.015
    d_m: PositiveM = 0.020
    t_P: PositiveM = 0.008
    t_H: PositiveM = 0.0011
    delta_y: PositiveM = 0.010
    delta_z: PositiveM = 0.0015
    theta_deg: Annotated[float, Field(gt=0.0, lt=180.0)] = 15.0

    @property
    def theta(self) -> float:
        return math.radians(self.theta_deg)


class Exploration(_Strict):
    """Choices where the seed is silent (see behaviours/ and perception/exploration.py)."""

    safe_height_m: Annotated[float, Field(gt=0.0, le=0.2)] = 0.02
    max_steps_per_endpoint: Annotated[int, Field(ge=1, le=500)] = 40
    rotation_cone_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 60.0
    touch_threshold_m: Annotated[float, Field(gt=0.0, le=0.005)] = 0.0002
    descent_speed_m_s: Annotated[float, Field(gt=0.0, le=0.1)] = 0.02
    max_descent_m: Annotated[float, Field(gt=0.0, le=0.2)] = 0.04
    max_depth_below_plane_m: Annotated[float, Field(gt=0.0, le=0.05)] = 0.003
    touch_retries: Annotated[int, Field(ge=0, le=10)] = 2
    # default mode only (see behaviours/backends.py ExplorationParams and docs/blackboard.md)
    end_cone_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 30.0
    transit_height_m: Annotated[float, Field(gt=0.0, le=0.3)] = 0.05
    hover_height_m: Annotated[float, Field(gt=0.0, le=0.3)] = 0.02
    obstacle_margin_m: Annotated[float, Field(gt=0.0, le=0.05)] = 0.003
    press_depth_m: Annotated[float, Field(gt=0.0, le=0.005)] = 0.001
    dwell_s: Annotated[float, Field(gt=0.0, le=2.0)] = 0.05
    settle_s: Annotated[float, Field(gt=0.0, le=2.0)] = 0.02
    registration_back_m: Annotated[float, Field(gt=0.0, le=0.1)] = 0.025
    # the default policy's tuning (behaviours/policy.py), by idea, with units
    registration_min_extra_m: Annotated[float, Field(gt=0.0, le=0.1)] = 0.005
    probe_max_shift_m: Annotated[float, Field(gt=0.0, le=0.05)] = 0.008
    target_cone_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 60.0
    obstacle_height_radii: Annotated[float, Field(gt=0.0, le=20.0)] = 2.0
    support_height_radii: Annotated[float, Field(gt=0.0, le=2.0)] = 0.5
    crossing_height_radii: Annotated[float, Field(gt=0.0, le=20.0)] = 4.0
    crossing_max_steps: Annotated[int, Field(ge=0, le=20)] = 3
    crossing_max_turn_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 60.0
    crossing_min_balance: Annotated[float, Field(gt=0.0, le=1.0)] = 0.1
    crossing_min_raise_m: Annotated[float, Field(gt=0.0, le=0.05)] = 0.003
    other_cable_near_radii: Annotated[float, Field(gt=0.0, le=5.0)] = 0.5
    clearance_radius_m: Annotated[float, Field(gt=0.0, le=0.2)] = 0.013
    clearance_margin_m: Annotated[float, Field(gt=0.0, le=0.1)] = 0.002
    arrival_cone_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 60.0
    join_exclude_d_min: Annotated[float, Field(gt=0.0, le=20.0)] = 3.0
    # splice_order: a visual end facing a gap a walk felt into cut back to its registration probe
    # (perception/splicing.py SpliceTolerances)
    splice_probe_near_m: Annotated[float, Field(gt=0.0, le=0.05)] = 0.005
    splice_probe_back_m: Annotated[float, Field(gt=0.0, le=0.2)] = 0.04
    splice_min_gap_m: Annotated[float, Field(gt=0.0, le=0.02)] = 0.002
    splice_window_m: Annotated[float, Field(gt=0.0, le=0.2)] = 0.03
    splice_max_off_m: Annotated[float, Field(gt=0.0, le=0.05)] = 0.006
    disabled_ideas: list[str] = []
    enabled_ideas: list[str] = []

    @field_validator("disabled_ideas", "enabled_ideas")
    @classmethod
    def _known_ideas(cls, v: list[str]) -> list[str]:
        from behaviours.backends import IDEAS

        unknown = sorted(set(v) - set(IDEAS))
        if unknown:
            raise ValueError(f"unknown idea(s) {unknown}; known: {', '.join(IDEAS)}")
        return v


class Pose(_Strict):
    """A rigid transform as translation (m) and roll-pitch-yaw (deg, XYZ fixed axes)."""

    xyz: tuple[Coordinate, Coordinate, Coordinate] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[Angle, Angle, Angle] = (0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        r, p, y = (math.radians(a) for a in self.rpy_deg)
        cr, sr = math.cos(r), math.sin(r)
        cp, sp = math.cos(p), math.sin(p)
        cy, sy = math.cos(y), math.sin(y)
        T = np.eye(4)
        T[:3, :3] = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
        T[:3, 3] = self.xyz
        return T


class CameraConfig(_Strict):
    backend: Literal["sim", "real"] = "sim"
    width: Annotated[int, Field(ge=64, le=4096)] = 1280
    height: Annotated[int, Field(ge=48, le=4096)] = 720
    depth_width: Annotated[int, Field(ge=64, le=4096)] = 848
    depth_height: Annotated[int, Field(ge=48, le=4096)] = 480
    fps: Annotated[int, Field(ge=1, le=90)] = 30
    serial: str | None = None
    warmup_frames: Annotated[int, Field(ge=0, le=300)] = 10


class ArmConfig(_Strict):
    # emulated-motoros: the simulated cell with its arm behind the MotoROS client, talking to
    # the FS100 emulator on 127.0.0.1 (wall-clock paced, like tactile emulated-serial)
    backend: Literal["sim", "real", "emulated-motoros"] = "sim"
    host: str = "192.168.255.1"
    motion_port: Annotated[int, Field(ge=1, le=65535)] = 50240
    state_port: Annotated[int, Field(ge=1, le=65535)] = 50241
    byte_order: Literal["little", "big"] = "big"  # the FS100's (MotoROS on a PowerPC)
    home_q: (
        tuple[JointAngle, JointAngle, JointAngle, JointAngle, JointAngle, JointAngle, JointAngle]
        | None
    ) = None
    acceleration_limit: Annotated[float, Field(gt=0.0, le=50.0)] = 3.0
    jerk_limit: Annotated[float, Field(gt=0.0, le=1000.0)] = 30.0
    control_period_s: Annotated[float, Field(gt=0.0, le=0.05)] = 0.001
    connect_timeout_s: Annotated[float, Field(gt=0.0, le=60.0)] = 5.0
    reply_timeout_s: Annotated[float, Field(gt=0.0, le=10.0)] = 1.0
    # START_TRAJ_MODE is answered once servo power is on and INIT_ROS waits: seconds
    start_traj_timeout_s: Annotated[float, Field(ge=6.0, le=60.0)] = 10.0


def _bounds(lo_min: float, hi_max: float):
    """A validator for a ``[min, max]`` pair of seconds within ``(lo_min, hi_max]``."""

    def check(v: tuple[float, float]) -> tuple[float, float]:
        lo, hi = v
        if not (lo_min < lo <= hi <= hi_max):
            raise ValueError(f"must be {lo_min} < min <= max <= {hi_max}, got [{lo}, {hi}]")
        return v

    return check


class TactileConfig(_Strict):
    """The SUNTouch pad and its link (docs/suntouch.md: the finger variants, the adapter).

    ``rows`` x ``cols`` must match the finger (checked at connect: the answer to one poll
    is ``rows * cols * 2`` bytes). ``pacing``: ``schedule`` polls at ``poll_rate_hz`` (a
    finger answering slower sets the rate, counted as ``finger_limited``, not lost);
    ``on-answer`` polls again as soon as an answer is in. ``frame_timeout_s`` /
    ``bias_timeout_s``: null derives them from the round trip measured at connect, within
    the ``*_bounds_s``; a number fixes them. ``slow_round_trip_s``: above it, connect warns
    and names the fix (low-latency mode, the latency timer). ``emulator_timing``: how the
    ``emulated-serial`` backend's emulator answers (``robot/suntouch/emulator.py``).
    """

    backend: Literal["sim", "real", "emulated-serial"] = "sim"
    port: str = "/dev/ttyUSB0"
    baud: Annotated[int, Field(ge=9600, le=4_000_000)] = 1_000_000
    rows: Annotated[int, Field(ge=1, le=32)] = 6
    cols: Annotated[int, Field(ge=1, le=32)] = 2
    poll_rate_hz: Annotated[float, Field(gt=0.0, le=2000.0)] = 1000.0
    pacing: Literal["schedule", "on-answer"] = "schedule"
    frame_timeout_s: Annotated[float, Field(gt=0.0, le=2.0)] | None = None
    frame_timeout_bounds_s: tuple[float, float] = (0.005, 0.1)
    bias_timeout_s: Annotated[float, Field(gt=0.0, le=60.0)] | None = None
    bias_timeout_bounds_s: tuple[float, float] = (1.0, 10.0)
    low_latency: bool = True
    slow_round_trip_s: Annotated[float, Field(gt=0.0, le=1.0)] = 0.004
    emulator_timing: Literal[
        "instant", "low-latency", "ftdi-1ms", "ftdi-16ms", "chunked", "jittered", "finger-500hz"
    ] = "instant"
    glitch_threshold_v: Annotated[float, Field(gt=0.0, le=3.3)] = 0.05
    pitch_m: Annotated[float, Field(gt=0.0, le=0.05)] = 0.004

    _frame_bounds = field_validator("frame_timeout_bounds_s")(_bounds(0.0, 2.0))
    _bias_bounds = field_validator("bias_timeout_bounds_s")(_bounds(0.0, 60.0))

    def driver_options(self) -> dict[str, Any]:
        """The ``SUNTouchDriver`` keyword arguments these settings give (link and pacing)."""
        return dict(
            baudrate=self.baud,
            rows=self.rows,
            cols=self.cols,
            rate_hz=self.poll_rate_hz,
            pacing=self.pacing,
            frame_timeout_s=self.frame_timeout_s,
            frame_timeout_bounds_s=self.frame_timeout_bounds_s,
            bias_timeout_s=self.bias_timeout_s,
            bias_timeout_bounds_s=self.bias_timeout_bounds_s,
            low_latency=self.low_latency,
            slow_round_trip_s=self.slow_round_trip_s,
            glitch_threshold_v=self.glitch_threshold_v,
        )


class TactileCalibration(_Strict):
    """Per-taxel linear map volts -> deformation: d = gain * (bias - volts) + offset."""

    gain_m_per_V: float | list[float] = 0.002
    offset_m: float | list[float] = 0.0

    @field_validator("gain_m_per_V", "offset_m")
    @classmethod
    def _bounded(cls, v: float | list[float]) -> float | list[float]:
        vals = v if isinstance(v, list) else [v]
        if not vals or not all(math.isfinite(x) and abs(x) <= 1.0 for x in vals):
            raise ValueError("must be finite numbers within [-1, 1] (metres, metres per volt)")
        return v


class Calibration(_Strict):
    flange_T_camera: Pose = Pose()
    flange_T_pad: Pose = Pose()
    tactile: TactileCalibration = TactileCalibration()


class Workspace(_Strict):
    min: tuple[Coordinate, Coordinate, Coordinate] = (0.15, -0.35, 0.0)
    max: tuple[Coordinate, Coordinate, Coordinate] = (0.70, 0.35, 0.80)

    @model_validator(mode="after")
    def _ordered(self) -> Workspace:
        if any(lo >= hi for lo, hi in zip(self.min, self.max, strict=True)):
            raise ValueError(f"min {self.min} must be below max {self.max} on every axis")
        return self


class Safety(_Strict):
    workspace: Workspace = Workspace()
    max_depth_below_plane_m: Annotated[float, Field(ge=0.0, le=0.05)] = 0.004
    max_pad_deformation_m: Annotated[float, Field(gt=0.0, le=0.01)] = 0.0025
    velocity_scaling: Annotated[float, Field(gt=0.0, le=1.0)] = 1.0
    joint_margin_deg: Annotated[float, Field(ge=0.0, le=20.0)] = 2.0


class PerceptionConfig(_Strict):
    """Segmentation backend; for ``foundation``, where the published model folders
    are and which variant and decoding to use (see README, "Foundation models").

    ``detector_dir`` (Florence-2) and ``segmenter_dir`` (SAM2) are separate
    folders, each as downloaded; relative ones are taken inside ``model_dir``.
    ``model_variant`` picks the files by suffix (``fp32`` none, ``fp16``,
    ``quantized``, ``int8``, ``uint8``, ``q4``, ``q4f16``, ``bnb4``);
    ``detector_variant``/``segmenter_variant`` override it per model.
    ``num_beams``/``max_new_tokens`` of ``null`` are Florence-2's reference
    decoding (3 beams, 1024 tokens; the n-gram ban from ``generation_config.json``).
    ``sam2_encoder_file``/``sam2_decoder_file`` name the SAM2 files when the
    folder holds several models."""

    segmentation: Literal["classical", "foundation"] = "classical"
    model_dir: str = "models"
    detector_dir: str = "Florence-2-base"
    segmenter_dir: str = "sam2.1-hiera-tiny"
    model_variant: str = "fp32"
    detector_variant: str | None = None
    segmenter_variant: str | None = None
    num_beams: Annotated[int, Field(ge=1, le=16)] | None = None
    max_new_tokens: Annotated[int, Field(ge=1, le=4096)] | None = None
    sam2_encoder_file: str | None = None
    sam2_decoder_file: str | None = None
    providers: list[str] = ["CPUExecutionProvider"]
    prompt: str = "shelf and cables"

    @field_validator("model_variant", "detector_variant", "segmenter_variant")
    @classmethod
    def _known_variant(cls, v: str | None) -> str | None:
        from perception.florence import VARIANTS

        if v is not None and v not in VARIANTS:
            raise ValueError(f"unknown model variant {v!r}; known: {', '.join(VARIANTS)}")
        return v

    def foundation_options(self) -> dict[str, Any]:
        """Keyword arguments of :class:`perception.segment_foundation.FoundationSegmenter`."""
        root = Path(self.model_dir)
        return {
            "detector_dir": str(root / self.detector_dir),  # an absolute dir stays as it is
            "segmenter_dir": str(root / self.segmenter_dir),
            "providers": list(self.providers),
            "variant": self.model_variant,
            "detector_variant": self.detector_variant,
            "segmenter_variant": self.segmenter_variant,
            "num_beams": self.num_beams,
            "max_new_tokens": self.max_new_tokens,
            "sam2_encoder_file": self.sam2_encoder_file,
            "sam2_decoder_file": self.sam2_decoder_file,
        }


class SimConfig(_Strict):
    """Settings of the simulated cell only."""

    calibration_error_m: Annotated[float, Field(ge=0.0, le=0.05)] = 0.001
    calibration_error_deg: Annotated[float, Field(ge=0.0, le=10.0)] = 0.3
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    # The mount the simulated hardware was built to: its true flange -> camera / pad are this
    # perturbed by the calibration error. None: the ``calibration`` section. A calibration
    # overlay (``extends:``) sets it to the extended file's calibration, so calibrating
    # changes what the application is told, never the simulated hardware.
    nominal_calibration: Calibration | None = None


class RunConfig(_Strict):
    # >= 1 ms: the tree is ticked once per period of robot time, so a shorter period only
    # multiplies the ticks (1e-9 s would need 1e9 ticks per robot second: no progress)
    tick_period_s: Annotated[float, Field(ge=0.001, le=1.0)] = 0.02
    max_robot_time_s: Annotated[float, Field(gt=0.0, le=86_400.0)] = 3600.0
    out_dir: str = "runs"


class CellConfig(_Strict):
    """The whole cell."""

    name: str = "sim"
    parameters: Parameters = Parameters()
    exploration: Exploration = Exploration()
    camera: CameraConfig = CameraConfig()
    arm: ArmConfig = ArmConfig()
    tactile: TactileConfig = TactileConfig()
    calibration: Calibration = Calibration()
    safety: Safety = Safety()
    perception: PerceptionConfig = PerceptionConfig()
    sim: SimConfig = SimConfig()
    run: RunConfig = RunConfig()

    @model_validator(mode="after")
    def _exploration_inside_the_envelope(self) -> CellConfig:
        if self.exploration.max_depth_below_plane_m > self.safety.max_depth_below_plane_m:
            raise ValueError(
                f"exploration.max_depth_below_plane_m ({self.exploration.max_depth_below_plane_m})"
                f" must not exceed safety.max_depth_below_plane_m "
                f"({self.safety.max_depth_below_plane_m}): every descent would be refused"
            )
        if self.exploration.press_depth_m > self.safety.max_pad_deformation_m:
            raise ValueError(
                f"exploration.press_depth_m ({self.exploration.press_depth_m}) must not exceed "
                f"safety.max_pad_deformation_m ({self.safety.max_pad_deformation_m})"
            )
        self._descents_inside_the_envelope()
        self._one_cell()
        return self

    def _one_cell(self) -> None:
        """The backends build one cell: a simulated one (``camera.backend: sim``; the arm
        and the pad simulated, or their real drivers against emulators) or the real one
        (every backend ``real``). A mix has no builder, so it is refused here, naming it."""
        cell = self.camera.backend
        allowed = {
            "sim": {"arm": ("sim", "emulated-motoros"), "tactile": ("sim", "emulated-serial")},
            "real": {"arm": ("real",), "tactile": ("real",)},
        }[cell]
        for section, backends in allowed.items():
            backend = getattr(self, section).backend
            if backend not in backends:
                raise ValueError(
                    f"{section}.backend {backend!r} does not go with camera.backend {cell!r} "
                    f"(a {'simulated' if cell == 'sim' else 'real'} cell takes "
                    f"{' or '.join(repr(b) for b in backends)})"
                )

    def _descents_inside_the_envelope(self) -> None:
        """A touch must be felt before the pad overloads, and a blind Δz step (paper mode:
        checked only after it ends) must not be able to press past the limit: the step
        before it ended under the touch threshold, so the pad can end up at most
        ``touch_threshold_m + delta_z`` compressed."""
        e, limit = self.exploration, self.safety.max_pad_deformation_m
        if e.touch_threshold_m >= limit:
            raise ValueError(
                f"exploration.touch_threshold_m ({e.touch_threshold_m}) must be below "
                f"safety.max_pad_deformation_m ({limit}): every descent would overload the pad"
            )
        if e.touch_threshold_m + self.parameters.delta_z > limit + 1e-12:
            raise ValueError(
                f"parameters.delta_z ({self.parameters.delta_z} m) + "
                f"exploration.touch_threshold_m ({e.touch_threshold_m} m) must not exceed "
                f"safety.max_pad_deformation_m ({limit} m): one blind Δz step could press the "
                f"pad past its limit"
            )

    def with_overrides(self, **sections: dict[str, Any]) -> CellConfig:
        """A copy with some fields of some sections replaced, validated again."""
        data = self.model_dump()
        for section, fields in sections.items():
            data[section] = {**data[section], **fields}
        return validate_config(data, source="<override>")

    def digest(self) -> str:
        """A short hash of the effective configuration (for reports)."""
        blob = json.dumps(self.model_dump(mode="json"), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:12]


def _format_errors(err: ValidationError, source: str) -> str:
    lines = []
    for e in err.errors():
        path = ".".join(str(p) for p in e["loc"]) or "<root>"
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        got = e.get("input")
        got_s = "" if isinstance(got, dict) or e["type"] == "extra_forbidden" else f" (got {got!r})"
        lines.append(f"{source}: {path}: {msg}{got_s}")
    return "\n".join(lines)


def validate_config(data: Any, source: str = "<config>") -> CellConfig:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping, got {type(data).__name__}")
    try:
        return CellConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_errors(err, source)) from None


MAX_EXTENDS_DEPTH = 8


def load_config(path: str | Path | None = None) -> CellConfig:
    """Load and validate a cell configuration (the simulated cell by default).

    A file whose top level has ``extends: OTHER`` (a path relative to the file, or
    ``default`` for the built-in simulated cell) is an *overlay*: its keys are merged
    into OTHER's, mapping by mapping (lists and numbers replaced whole), and the result
    is validated like any configuration. ``cabletouch calibrate`` writes such overlays
    holding only ``calibration``. Overlays may extend overlays (at most 8 deep, no cycles).
    """
    p = Path(path) if path is not None else DEFAULT_CONFIG
    data = _load_layers(p, [])
    return validate_config(data, source=p.name)


def _read_config_file(p: Path) -> Any:
    if not p.is_file():
        raise ConfigError(f"configuration file not found: {p}")
    data = read_yaml(p, ConfigError)
    if data is None:
        raise ConfigError(
            f"{p}: the file is empty (an empty configuration is not the defaults;"
            " write '{}' for them)"
        )
    return data


def _load_layers(p: Path, chain: list[Path]) -> Any:
    """The merged data of ``p`` and every file it extends (see :func:`load_config`)."""
    data = _read_config_file(p)
    if not isinstance(data, dict) or "extends" not in data:
        return data
    base_ref = data.pop("extends")
    if not isinstance(base_ref, str) or not base_ref.strip():
        raise ConfigError(f"{p.name}: extends: must be a file path or 'default' (got {base_ref!r})")
    base = DEFAULT_CONFIG if base_ref == "default" else (p.parent / base_ref)
    chain = [*chain, p.resolve()]
    if base.resolve() in chain:
        raise ConfigError(f"{p.name}: extends: {base_ref} makes a cycle")
    if len(chain) > MAX_EXTENDS_DEPTH:
        raise ConfigError(f"{p.name}: extends: more than {MAX_EXTENDS_DEPTH} files deep")
    try:
        base_data = _load_layers(base, chain)
    except ConfigError as err:
        raise ConfigError(f"{p.name}: extends: {err}") from None
    if base_data is None:
        base_data = {}
    if not isinstance(base_data, dict):
        raise ConfigError(f"{base.name}: the top level must be a mapping")
    if "calibration" in data:  # the simulated hardware stays what the base describes
        sim_data = base_data.get("sim")
        sim: dict[str, Any] = sim_data if isinstance(sim_data, dict) else {}
        if sim.get("nominal_calibration") is None:
            nominal = validate_config(
                {"calibration": base_data.get("calibration", {})}, source=base.name
            ).calibration
            base_data = {**base_data, "sim": {**sim, "nominal_calibration": nominal.model_dump()}}
    return merge_config_data(base_data, data)


def merge_config_data(base: dict[str, Any], overlay: dict[str, Any]) -> dict[str, Any]:
    """``overlay`` merged into ``base``: mappings key by key, anything else replaced."""
    out = dict(base)
    for key, value in overlay.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge_config_data(out[key], value)
        else:
            out[key] = value
    return out


def dump_config(cfg: CellConfig) -> str:
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)
