"""Scene description of the simulated cell: a validated YAML schema.

A scene file is one YAML mapping; unknown keys are errors. Lengths are metres,
angles in keys ending ``_deg`` are degrees, colours are ``[r, g, b]`` in 0-255.

``name`` (str), ``description`` (str), ``seed`` (int, seeds every noise source).

``plane`` — the support surface, a slab whose top face is the plane:
  ``center`` [x, y, z] world; ``rpy_deg`` [roll, pitch, yaw] (extrinsic x-y-z,
  i.e. R = Rz(yaw) Ry(pitch) Rx(roll)); ``size`` [sx, sy] along the plane's own
  x and y; ``thickness``; ``color``; ``texture_amplitude`` (0-1, relative
  brightness variation of a procedural texture) and ``texture_scale`` (m).
  *Plane coordinates* ``[u, v]`` (or ``[u, v, w]``) are metres along the
  plane's x and y from its centre (and w along its normal).

``cables`` — list of: ``name``; ``control_points`` [[u, v], ...] in plane
  coordinates (an interpolating spline passes through them); ``radius``
  (0.002-0.008); ``color``; optional ``connectors`` ``{start, end}`` each
  ``{length, radius, color}`` (a thicker cylinder continuing the end tangent).
  Crossings are found and lifted by :mod:`robot.sim.world` (later cable /
  later part of the same cable on top), never declared.

``occluders`` — list of: ``name``; ``kind`` (``box`` | ``sheet``);
  ``center`` [u, v] plane coordinates; ``yaw_deg`` about the plane normal;
  ``size`` [sx, sy, sz] (a sheet's sz is its thickness); ``elevation``
  (height of its underside above the plane; ``null``: a box stands on the
  plane, a sheet rests 1 mm above the highest cable top under it);
  ``color``; ``see_through`` (the tactile pad feels through it: paper, cloth;
  defaults to true for sheets, false for boxes).

``glare`` — list of ``{center [u, v], radius, strength}``: on cable pixels
  inside the disc the colour washes out towards the plane's and depth drops out.

``camera`` — ``position``, ``look_at``, ``up_hint`` (world direction that
  appears as "up" in the image), ``width``, ``height``, ``fx``, ``fy``,
  ``cx``, ``cy`` (colour intrinsics; depth is aligned to this grid).

``lighting`` — ``direction`` (world vector towards the light), ``ambient``,
  ``diffuse``, ``cable_specular`` and ``cable_shininess`` (Blinn-Phong
  highlight along the cables' insulation).

``noise`` — ``color_sigma`` (counts), ``depth_sigma_d_px`` (σ_d),
  ``depth_baseline_m`` (b), ``depth_focal_px`` (f of the depth imager),
  ``depth_quantize_mm``, ``edge_jump_m`` and ``edge_band_px`` (dropout at
  depth discontinuities), ``stereo_shadow`` (no depth where the stereo pair's
  second imager, ``depth_baseline_m`` to the right, cannot see the point),
  ``grazing_deg`` (dropout beyond this incidence),
  ``dark_dropout`` (max probability of a depth dropout on a black surface),
  ``depth_min_m``, ``depth_max_m``.

``board`` — optional ChArUco calibration board printed on the support (OpenCV's
  aruco module draws it): ``squares_x``, ``squares_y``, ``square_m``,
  ``marker_m``, ``dictionary`` (an OpenCV name, e.g. ``DICT_5X5_100``),
  ``center`` [u, v] plane coordinates of its middle, ``yaw_deg`` about the
  plane normal. Its frame (OpenCV's board frame: origin at the first corner,
  x along its squares_x side, z into the support) is :func:`robot.sim.board.world_T_board`.

``peg`` — optional ball-ended pin standing on the support, for ``cabletouch calibrate
  pad-mount`` (the pad presses on its rounded tip): ``center`` [u, v] plane coordinates,
  ``radius`` (of the pin and of its hemispherical tip), ``height`` of the tip over the
  plane, ``color``. The camera sees a cylinder; the pad feels the tip's sphere.

``background`` — ``floor_height`` (a table top under the plane, ``null`` for
  none) and ``floor_color``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from robot.yaml_file import read_yaml

SCENES_DIR = Path(__file__).with_name("scenes")

# The door's ranges: every float finite (``allow_inf_nan=False`` below), positions within
# MAX_COORDINATE_M of the origin, sizes at least MIN_SIZE_M and at most MAX_SIZE_M.
MAX_COORDINATE_M = 10.0
MIN_SIZE_M = 1e-4
MAX_SIZE_M = 5.0

Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M)]
Vec2 = tuple[Coordinate, Coordinate]
Vec3 = tuple[Coordinate, Coordinate, Coordinate]
Angle = Annotated[float, Field(ge=-360.0, le=360.0)]
Angles = tuple[Angle, Angle, Angle]
Color = tuple[
    Annotated[int, Field(ge=0, le=255)],
    Annotated[int, Field(ge=0, le=255)],
    Annotated[int, Field(ge=0, le=255)],
]
PositiveLength = Annotated[float, Field(ge=MIN_SIZE_M, le=MAX_SIZE_M)]
FocalPx = Annotated[float, Field(ge=1.0, le=100_000.0)]


class SceneError(ValueError):
    """A scene file or name is bad; the message names the file and the key."""


class _Strict(BaseModel):
    """Base of every part: unknown keys refused, frozen, no NaN or infinity in any float."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PlaneSpec(_Strict):
    center: Vec3 = (0.42, 0.0, 0.10)
    rpy_deg: Angles = (0.0, 0.0, 90.0)
    size: tuple[PositiveLength, PositiveLength] = (0.40, 0.30)
    thickness: PositiveLength = 0.01
    color: Color = (196, 178, 150)
    texture_amplitude: Annotated[float, Field(ge=0.0, le=1.0)] = 0.08
    texture_scale: PositiveLength = 0.01


class ConnectorSpec(_Strict):
    length: Annotated[float, Field(gt=0.0, le=0.06)] = 0.02
    radius: Annotated[float, Field(ge=0.002, le=0.012)] = 0.006
    color: Color = (40, 40, 40)


class ConnectorsSpec(_Strict):
    start: ConnectorSpec | None = None
    end: ConnectorSpec | None = None


class CableSpec(_Strict):
    name: str
    control_points: Annotated[list[Vec2], Field(min_length=2, max_length=1000)]
    radius: Annotated[float, Field(ge=0.002, le=0.008)]
    color: Color = (20, 20, 20)
    connectors: ConnectorsSpec = ConnectorsSpec()

    @model_validator(mode="after")
    def _distinct_points(self) -> CableSpec:
        pts = np.asarray(self.control_points, dtype=float)
        gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(gaps < 1e-4):
            i = int(np.argmin(gaps))
            raise ValueError(f"control_points {i} and {i + 1} coincide (< 0.1 mm apart)")
        return self


class OccluderSpec(_Strict):
    name: str
    kind: Literal["box", "sheet"]
    center: Vec2
    yaw_deg: Angle = 0.0
    size: tuple[PositiveLength, PositiveLength, PositiveLength]
    elevation: Annotated[float, Field(ge=0.0, le=MAX_SIZE_M)] | None = None
    color: Color = (90, 120, 160)
    see_through: bool | None = None

    @model_validator(mode="after")
    def _check_size(self) -> OccluderSpec:
        if min(self.size) <= 0:
            raise ValueError(f"size must be positive, got {list(self.size)}")
        if self.kind == "sheet" and self.size[2] > 0.003:
            raise ValueError(f"size[2] of a sheet is its thickness, <= 0.003 m, got {self.size[2]}")
        return self

    @property
    def feels_through(self) -> bool:
        """Whether the tactile pad ignores this occluder (paper, cloth)."""
        return self.kind == "sheet" if self.see_through is None else self.see_through


class GlareSpec(_Strict):
    center: Vec2
    radius: Annotated[float, Field(gt=0.0, le=0.2)]
    strength: Annotated[float, Field(ge=0.0, le=1.0)] = 0.9


class CameraSpec(_Strict):
    position: Vec3 = (0.42, 0.0, 0.52)
    look_at: Vec3 = (0.42, 0.0, 0.10)
    up_hint: Vec3 = (1.0, 0.0, 0.0)
    width: Annotated[int, Field(ge=16, le=4096)] = 1280
    height: Annotated[int, Field(ge=16, le=4096)] = 720
    fx: FocalPx = 910.0
    fy: FocalPx = 910.0
    cx: Annotated[float, Field(ge=-8192.0, le=8192.0)] = 645.0
    cy: Annotated[float, Field(ge=-8192.0, le=8192.0)] = 360.0

    @model_validator(mode="after")
    def _check_view(self) -> CameraSpec:
        view = np.subtract(self.look_at, self.position)
        if np.linalg.norm(view) < 1e-3:
            raise ValueError("look_at must differ from position")
        up = np.asarray(self.up_hint, dtype=float)
        if np.linalg.norm(np.cross(view, up)) < 1e-6 * np.linalg.norm(view) * max(
            float(np.linalg.norm(up)), 1e-12
        ):
            raise ValueError("up_hint must not be parallel to the viewing direction")
        return self

    @property
    def K(self) -> np.ndarray:
        """3 x 3 colour intrinsics."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def world_T_camera(self) -> np.ndarray:
        """The home pose as a 4 x 4 OpenCV optical frame (z forward, y down)."""
        z = np.subtract(self.look_at, self.position).astype(float)
        z /= np.linalg.norm(z)
        up = np.asarray(self.up_hint, dtype=float)
        x = np.cross(z, up)  # image right = forward x up
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, self.position
        return T


class LightingSpec(_Strict):
    direction: Vec3 = (0.3, -0.2, 1.0)

    @model_validator(mode="after")
    def _has_direction(self) -> LightingSpec:
        if float(np.linalg.norm(self.direction)) < 1e-6:
            raise ValueError("direction must not be the zero vector")
        return self

    ambient: Annotated[float, Field(ge=0.0, le=1.0)] = 0.35
    diffuse: Annotated[float, Field(ge=0.0, le=1.5)] = 0.65
    cable_specular: Annotated[float, Field(ge=0.0, le=1.0)] = 0.25
    cable_shininess: Annotated[float, Field(ge=1.0, le=500.0)] = 30.0


class NoiseSpec(_Strict):
    color_sigma: Annotated[float, Field(ge=0.0, le=255.0)] = 2.0
    depth_sigma_d_px: Annotated[float, Field(ge=0.0, le=10.0)] = 0.08
    depth_baseline_m: Annotated[float, Field(ge=MIN_SIZE_M, le=1.0)] = 0.050
    depth_focal_px: FocalPx = 424.0
    depth_quantize_mm: bool = True
    edge_jump_m: PositiveLength = 0.008
    edge_band_px: Annotated[int, Field(ge=0, le=5)] = 1
    stereo_shadow: bool = True
    grazing_deg: Annotated[float, Field(gt=0.0, le=90.0)] = 75.0
    dark_dropout: Annotated[float, Field(ge=0.0, le=1.0)] = 0.03
    depth_min_m: Annotated[float, Field(ge=0.0, le=MAX_SIZE_M)] = 0.105
    depth_max_m: Annotated[float, Field(ge=0.01, le=100.0)] = 3.0

    @model_validator(mode="after")
    def _depth_range(self) -> NoiseSpec:
        if self.depth_max_m <= self.depth_min_m:
            raise ValueError(
                f"depth_max_m ({self.depth_max_m}) must exceed depth_min_m ({self.depth_min_m})"
            )
        return self


ARUCO_DICTIONARIES = (
    "DICT_4X4_50",
    "DICT_4X4_100",
    "DICT_4X4_250",
    "DICT_5X5_50",
    "DICT_5X5_100",
    "DICT_5X5_250",
    "DICT_6X6_50",
    "DICT_6X6_100",
    "DICT_6X6_250",
)


class BoardSpec(_Strict):
    squares_x: Annotated[int, Field(ge=3, le=30)] = 7
    squares_y: Annotated[int, Field(ge=3, le=30)] = 5
    square_m: Annotated[float, Field(ge=0.004, le=0.2)] = 0.03
    marker_m: Annotated[float, Field(ge=0.002, le=0.2)] = 0.022
    dictionary: Literal[ARUCO_DICTIONARIES] = "DICT_5X5_100"  # type: ignore[valid-type]
    center: Vec2 = (0.0, 0.0)
    yaw_deg: Angle = 0.0

    @model_validator(mode="after")
    def _marker_fits(self) -> BoardSpec:
        if self.marker_m >= self.square_m:
            raise ValueError(
                f"marker_m ({self.marker_m}) must be smaller than square_m ({self.square_m})"
            )
        return self


class PegSpec(_Strict):
    center: Vec2 = (0.0, 0.0)
    radius: Annotated[float, Field(ge=0.001, le=0.01)] = 0.003
    height: Annotated[float, Field(ge=0.003, le=0.03)] = 0.012
    color: Color = (200, 60, 40)

    @model_validator(mode="after")
    def _tip_fits(self) -> PegSpec:
        if self.height < 2 * self.radius:
            raise ValueError(f"height ({self.height}) must be at least the tip's diameter")
        return self


class BackgroundSpec(_Strict):
    floor_height: Coordinate | None = 0.0
    floor_color: Color = (110, 110, 115)


class Scene(_Strict):
    """A whole simulated cell: support plane, cables, occluders, sensors."""

    name: str
    description: str = ""
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    plane: PlaneSpec = PlaneSpec()
    cables: Annotated[list[CableSpec], Field(min_length=1, max_length=100)]
    occluders: Annotated[list[OccluderSpec], Field(max_length=100)] = []
    glare: Annotated[list[GlareSpec], Field(max_length=100)] = []
    camera: CameraSpec = CameraSpec()
    lighting: LightingSpec = LightingSpec()
    noise: NoiseSpec = NoiseSpec()
    background: BackgroundSpec = BackgroundSpec()
    board: BoardSpec | None = None
    peg: PegSpec | None = None

    @model_validator(mode="after")
    def _inside_plane(self) -> Scene:
        half = np.asarray(self.plane.size) / 2
        if self.board is not None:
            b = self.board
            c, s = np.cos(np.radians(b.yaw_deg)), np.sin(np.radians(b.yaw_deg))
            ext = np.array([b.squares_x, b.squares_y]) * b.square_m / 2
            reach = np.abs(np.array([[c, -s], [s, c]])) @ ext + np.abs(b.center)
            if np.any(reach > half + 1e-9):
                raise ValueError(
                    f"board does not fit on the plane (it reaches {reach.round(3)}"
                    f" m from the centre, the plane {half.round(3)} m)"
                )
        if self.peg is not None and np.any(np.abs(self.peg.center) + self.peg.radius > half + 1e-9):
            raise ValueError(f"peg at {list(self.peg.center)} does not stand on the plane")
        for ci, cable in enumerate(self.cables):
            pts = np.abs(np.asarray(cable.control_points))
            bad = np.nonzero(np.any(pts > half - cable.radius, axis=1))[0]
            if len(bad):
                raise ValueError(
                    f"cables.{ci}.control_points.{int(bad[0])} lies outside the plane "
                    f"(|u|, |v| must be <= {half[0] - cable.radius:.3f}, "
                    f"{half[1] - cable.radius:.3f} m)"
                )
        names = [c.name for c in self.cables]
        if len(set(names)) != len(names):
            raise ValueError(f"cables: names must be unique, got {names}")
        return self

    def world_T_plane(self) -> np.ndarray:
        """4 x 4 pose of the plane frame (origin at the centre of the top face)."""
        from scipy.spatial.transform import Rotation

        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", self.plane.rpy_deg, degrees=True).as_matrix()
        T[:3, 3] = self.plane.center
        return T


def _format_error(source: str, err: ValidationError) -> str:
    first = err.errors()[0]
    key = ".".join(str(p) for p in first["loc"]) or "<root>"
    msg = first["msg"].removeprefix("Value error, ")
    more = f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else ""
    return f"{source}: {key}: {msg}{more}"


def scene_from_dict(data: object, source: str = "<scene>") -> Scene:
    """Validate a mapping into a :class:`Scene`; errors name the key."""
    if not isinstance(data, dict):
        raise SceneError(f"{source}: a scene must be a YAML mapping, got {type(data).__name__}")
    try:
        return Scene.model_validate(data)
    except ValidationError as err:
        raise SceneError(_format_error(source, err)) from None


def list_scenes() -> list[str]:
    """Names of the built-in scenes."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.yaml"))


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a built-in scene by name, or a scene file by path."""
    text = str(name_or_path)
    path = SCENES_DIR / f"{text}.yaml" if text in list_scenes() else Path(text)
    if not path.is_file():
        raise SceneError(
            f"no scene named or at {text!r} (built-in scenes: {', '.join(list_scenes())})"
        )
    return scene_from_dict(read_yaml(path, SceneError, "a YAML scene"), str(path))


def scene_to_yaml(scene: Scene) -> str:
    """The scene as YAML text that :func:`load_scene` reads back identically."""
    data = scene.model_dump(mode="json", exclude_none=False)
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write a scene file."""
    Path(path).write_text(scene_to_yaml(scene))
