"""The simulated cell's geometry, built once from a :class:`~robot.sim.scene.Scene`.

Cable centrelines: the control points (plane coordinates) are joined by a
chord-length-parametrised interpolating cubic spline (``scipy``), resampled at
equal arc length with spacing <= 1 mm, and laid on the plane (centre height =
radius). Crossings: wherever two pieces of centreline (two cables, or two
parts of one cable more than ``max(5 cm, 8 r)`` apart along it) come closer
in the plane than ``r1 + r2``, the *upper* one (the later cable, or the later
part of the same cable) is lifted by a raised-cosine bump so that it rests on
the lower one: at the crossing its centre sits ``r1 + r2`` above the lower
centre, and the bump's half-width is ``1.5 (r1 + r2) / sin(angle)`` clipped to
2-6 cm. A non-penetration pass then raises any sample still closer than
``r1 + r2`` to a lower sample, so the geometry is physically consistent.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.interpolate import CubicSpline, make_interp_spline
from scipy.spatial import cKDTree

from robot.sim import meshes
from robot.sim.scene import CableSpec, OccluderSpec, Scene, SceneError

SAMPLE_SPACING_M = 0.001


@dataclass(frozen=True)
class Connector:
    """A connector: a short thicker cylinder continuing a cable's end tangent."""

    start: np.ndarray  # (3,) world, at the cable end
    end: np.ndarray  # (3,) world, the connector's tip
    radius: float
    color: tuple[int, int, int]


@dataclass
class Cable:
    index: int
    name: str
    radius: float
    color: tuple[int, int, int]
    centerline: np.ndarray  # (N, 3) world, <= 1 mm spacing, crossings lifted
    plane_uvw: np.ndarray  # (N, 3) plane coordinates of the centreline (w = centre height)
    arc_length: np.ndarray  # (N,) metres from the first sample
    connectors: list[Connector] = field(default_factory=list)

    @property
    def length(self) -> float:
        return float(self.arc_length[-1])

    @property
    def endpoints(self) -> np.ndarray:
        """(2, 3) first and last centreline sample."""
        return self.centerline[[0, -1]]


@dataclass(frozen=True)
class Crossing:
    """Where the ``upper`` cable's sample ``upper_sample`` rests on the ``lower`` one."""

    upper: int
    upper_sample: int
    lower: int
    lower_sample: int
    angle_rad: float
    lift_m: float


@dataclass(frozen=True)
class Occluder:
    index: int
    name: str
    kind: str
    world_T_box: np.ndarray  # (4, 4) box centre
    size: np.ndarray  # (3,)
    color: tuple[int, int, int]
    see_through: bool


@dataclass(frozen=True)
class Peg:
    """A ball-ended pin on the support: its axis from ``base`` to the tip's centre ``ball``."""

    base: np.ndarray  # (3,) world, on the plane
    ball: np.ndarray  # (3,) centre of the hemispherical tip
    radius: float
    color: tuple[int, int, int]

    @property
    def tip(self) -> np.ndarray:
        """(3,) the highest point."""
        n = (self.ball - self.base) / np.linalg.norm(self.ball - self.base)
        return self.ball + self.radius * n


@dataclass(frozen=True)
class Glare:
    center: np.ndarray  # (3,) world, on the plane
    radius: float
    strength: float


@dataclass(frozen=True)
class SceneObject:
    """One mesh in the world, with what it is (``plane``, ``cable``, ``occluder``, ``floor``)."""

    kind: str
    index: int
    mesh: meshes.Mesh
    color: tuple[int, int, int]
    part: str = "body"  # "connector" for a cable's connector


def _centerline_uv(spec: CableSpec) -> np.ndarray:
    """Interpolating spline through the control points, resampled at <= 1 mm arc length."""
    pts = np.asarray(spec.control_points, dtype=float)
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if len(pts) == 2:
        curve = make_interp_spline(t, pts, k=1)
    else:
        curve = CubicSpline(t, pts, bc_type="natural")
    dense_t = np.linspace(0.0, t[-1], max(200, int(t[-1] / 1e-4)))
    dense = curve(dense_t)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    n = int(np.ceil(s[-1] / SAMPLE_SPACING_M)) + 1
    return curve(np.interp(np.linspace(0.0, s[-1], n), s, dense_t))


def _arc(uv: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])


def _resample_3d(uvw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Resample a lifted centreline at equal 3-D arc length <= 1 mm.

    Returns the new samples and, for each old sample, the index of the nearest new one.
    """
    s = _arc(uvw)
    n = int(np.ceil(s[-1] / SAMPLE_SPACING_M)) + 1
    s_new = np.linspace(0.0, s[-1], n)
    out = np.column_stack([np.interp(s_new, s, uvw[:, k]) for k in range(3)])
    return out, np.rint(s / s[-1] * (n - 1)).astype(int)


class _CrossingSolver:
    """Finds crossings among planar centrelines and lifts the upper pieces."""

    def __init__(self, uvs: list[np.ndarray], radii: list[float]) -> None:
        self.uvs, self.radii = uvs, radii
        self.arcs = [_arc(uv) for uv in uvs]
        self.heights = [np.full(len(uv), r) for uv, r in zip(uvs, radii, strict=True)]
        self.tangents = [np.gradient(uv, axis=0) for uv in uvs]
        for t in self.tangents:
            t /= np.linalg.norm(t, axis=1, keepdims=True)

    def _pairs(self) -> list[tuple[int, np.ndarray, int, np.ndarray]]:
        """Groups of close sample pairs: (upper cable, upper idx, lower cable, lower idx)."""
        cable_of = np.concatenate([np.full(len(uv), c) for c, uv in enumerate(self.uvs)])
        sample_of = np.concatenate([np.arange(len(uv)) for uv in self.uvs])
        tree = cKDTree(np.vstack(self.uvs))
        pairs = tree.query_pairs(2 * max(self.radii), output_type="ndarray")
        if len(pairs) == 0:
            return []
        ca, cb = cable_of[pairs[:, 0]], cable_of[pairs[:, 1]]
        sa, sb = sample_of[pairs[:, 0]], sample_of[pairs[:, 1]]
        ra, rb = np.asarray(self.radii)[ca], np.asarray(self.radii)[cb]
        uv_all = np.vstack(self.uvs)
        d = np.linalg.norm(uv_all[pairs[:, 0]] - uv_all[pairs[:, 1]], axis=1)
        keep = d < ra + rb
        same = ca == cb
        if same.any():
            arc_gap = np.zeros(len(pairs))
            for c in np.unique(ca[same]):
                m = same & (ca == c)
                arc_gap[m] = np.abs(self.arcs[c][sa[m]] - self.arcs[c][sb[m]])
            keep &= ~same | (arc_gap > np.maximum(0.05, 8 * ra))
        ca, cb, sa, sb = ca[keep], cb[keep], sa[keep], sb[keep]
        # upper = later cable, or later part of the same cable
        swap = (ca < cb) | ((ca == cb) & (sa < sb))
        uc, us = np.where(swap, cb, ca), np.where(swap, sb, sa)
        lc, ls = np.where(swap, ca, cb), np.where(swap, sa, sb)
        groups = []
        for key in sorted({(int(a), int(b)) for a, b in zip(uc, lc, strict=True)}):
            m = (uc == key[0]) & (lc == key[1])
            order = np.argsort(us[m], kind="stable")
            u_idx, l_idx = us[m][order], ls[m][order]
            splits = np.nonzero(np.diff(u_idx) > 5)[0] + 1
            for ui, li in zip(np.split(u_idx, splits), np.split(l_idx, splits), strict=True):
                groups.append((key[0], ui, key[1], li))
        groups.sort(key=lambda g: (g[0], int(g[1].min())))
        return groups

    def solve(self) -> list[Crossing]:
        groups = self._pairs()
        crossings: list[Crossing] = []
        for sweep in range(3):
            for upper, ui, lower, li in groups:
                ru, rl = self.radii[upper], self.radii[lower]
                reach = ru + rl
                d = np.linalg.norm(self.uvs[upper][ui] - self.uvs[lower][li], axis=1)
                required = self.heights[lower][li] + np.sqrt(np.maximum(reach**2 - d**2, 0.0))
                k = int(np.argmin(d))
                cu, cl = int(ui[k]), int(li[k])
                tu, tl = self.tangents[upper][cu], self.tangents[lower][cl]
                sin_a = abs(float(tu[0] * tl[1] - tu[1] * tl[0]))
                half_width = float(np.clip(1.5 * reach / max(sin_a, 1e-3), 0.02, 0.06))
                peak = float(required.max())
                lift = peak - ru
                x = (self.arcs[upper] - self.arcs[upper][cu]) / half_width
                bump = np.where(np.abs(x) < 1, 0.5 * (1 + np.cos(np.pi * x)), 0.0)
                h = self.heights[upper]
                np.maximum(h, ru + lift * bump, out=h)
                np.maximum.at(h, ui, required)
                if sweep == 2:
                    crossings.append(
                        Crossing(upper, cu, lower, cl, float(np.arcsin(min(sin_a, 1.0))), lift)
                    )
        return crossings


def _box_pose(world_T_plane: np.ndarray, u: float, v: float, w: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.eye(4)
    local[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    local[:3, 3] = [u, v, w]
    return world_T_plane @ local


class World:
    """Geometry of the cell in the world frame: plane, cables, occluders, glare."""

    def __init__(
        self,
        scene: Scene,
        world_T_plane: np.ndarray,
        cables: list[Cable],
        crossings: list[Crossing],
        occluders: list[Occluder],
        glare: list[Glare],
    ) -> None:
        self.scene = scene
        self.world_T_plane = world_T_plane
        self.cables = cables
        self.crossings = crossings
        self.occluders = occluders
        self.glare = glare
        self.peg: Peg | None = None  # set from the scene's ``peg`` (calibrate pad-mount)

    @property
    def plane_point(self) -> np.ndarray:
        return self.world_T_plane[:3, 3].copy()

    @property
    def plane_normal(self) -> np.ndarray:
        return self.world_T_plane[:3, 2].copy()

    @property
    def plane_size(self) -> np.ndarray:
        return np.asarray(self.scene.plane.size, dtype=float)

    def to_plane(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) in plane coordinates (u, v, w)."""
        R, t = self.world_T_plane[:3, :3], self.world_T_plane[:3, 3]
        return (np.asarray(points, float) - t) @ R

    def from_plane(self, uvw: np.ndarray) -> np.ndarray:
        """Plane coordinates (N, 3) in the world frame."""
        R, t = self.world_T_plane[:3, :3], self.world_T_plane[:3, 3]
        return np.asarray(uvw, float) @ R.T + t

    @classmethod
    def from_scene(cls, scene: Scene) -> World:
        """Build the geometry: centrelines with crossings lifted, connectors, occluders."""
        world_T_plane = scene.world_T_plane()
        uvs = [_centerline_uv(c) for c in scene.cables]
        half = np.asarray(scene.plane.size) / 2
        for i, (uv, spec) in enumerate(zip(uvs, scene.cables, strict=True)):
            out = np.any(np.abs(uv) > half - spec.radius, axis=1)
            if out.any():
                k = int(np.argmax(out))
                raise SceneError(
                    f"cables.{i}.control_points: the interpolated centreline leaves the plane "
                    f"near ({uv[k, 0]:.3f}, {uv[k, 1]:.3f}); move the control points inwards"
                )
        radii = [c.radius for c in scene.cables]
        solver = _CrossingSolver(uvs, radii)
        crossings = solver.solve()
        half = np.asarray(scene.plane.size) / 2
        R = world_T_plane[:3, :3]
        cables = []
        index_maps = []
        for i, spec in enumerate(scene.cables):
            uvw, index_map = _resample_3d(np.column_stack([uvs[i], solver.heights[i]]))
            index_maps.append(index_map)
            centerline = uvw @ R.T + world_T_plane[:3, 3]
            connectors = []
            for end, conn in (("start", spec.connectors.start), ("end", spec.connectors.end)):
                if conn is None:
                    continue
                a, b = (0, 1) if end == "start" else (-1, -2)
                direction = uvs[i][a] - uvs[i][b]
                direction /= np.linalg.norm(direction)
                tip = uvs[i][a] + conn.length * direction
                if np.any(np.abs(tip) > half):
                    raise SceneError(
                        f"cables.{i}.connectors.{end}: the connector's tip "
                        f"({tip[0]:.3f}, {tip[1]:.3f}) lies outside the plane"
                    )
                p0 = np.array([*uvs[i][a], conn.radius]) @ R.T + world_T_plane[:3, 3]
                p1 = np.array([*tip, conn.radius]) @ R.T + world_T_plane[:3, 3]
                connectors.append(Connector(p0, p1, conn.radius, conn.color))
            cables.append(
                Cable(
                    i,
                    spec.name,
                    spec.radius,
                    spec.color,
                    centerline,
                    uvw,
                    _arc(uvw),
                    connectors,
                )
            )
        crossings = [
            replace(
                x,
                upper_sample=int(index_maps[x.upper][x.upper_sample]),
                lower_sample=int(index_maps[x.lower][x.lower_sample]),
            )
            for x in crossings
        ]
        occluders = []
        for i, occ in enumerate(scene.occluders):
            elevation = occ.elevation
            if elevation is None:
                elevation = 0.0 if occ.kind == "box" else rest_height(occ, cables) + 0.001
            pose = _box_pose(
                world_T_plane,
                occ.center[0],
                occ.center[1],
                elevation + occ.size[2] / 2,
                np.radians(occ.yaw_deg),
            )
            occluders.append(
                Occluder(
                    i,
                    occ.name,
                    occ.kind,
                    pose,
                    np.asarray(occ.size, float),
                    occ.color,
                    occ.feels_through,
                )
            )
        glare = [
            Glare(np.array([*g.center, 0.0]) @ R.T + world_T_plane[:3, 3], g.radius, g.strength)
            for g in scene.glare
        ]
        world = cls(scene, world_T_plane, cables, crossings, occluders, glare)
        if scene.peg is not None:
            p = scene.peg
            base = world.from_plane(np.array([[*p.center, 0.0]]))[0]
            world.peg = Peg(base, base + (p.height - p.radius) * R[:, 2], p.radius, p.color)
        return world

    def objects(self, tube_sides: int = 16) -> list[SceneObject]:
        """Every mesh of the world, plane first."""
        normal = self.plane_normal
        plane = self.scene.plane
        slab_T = self.world_T_plane.copy()
        slab_T[:3, 3] -= normal * plane.thickness / 2
        objs = [
            SceneObject("plane", 0, meshes.box(slab_T, [*plane.size, plane.thickness]), plane.color)
        ]
        for cable in self.cables:
            objs.append(
                SceneObject(
                    "cable",
                    cable.index,
                    meshes.tube(cable.centerline, cable.radius, normal, tube_sides),
                    cable.color,
                )
            )
            for conn in cable.connectors:
                objs.append(
                    SceneObject(
                        "cable",
                        cable.index,
                        meshes.cylinder(conn.start, conn.end, conn.radius, normal, tube_sides),
                        conn.color,
                        "connector",
                    )
                )
        for occ in self.occluders:
            objs.append(
                SceneObject("occluder", occ.index, meshes.box(occ.world_T_box, occ.size), occ.color)
            )
        if self.peg is not None:  # seen as a cylinder up to the tip's height
            across = self.world_T_plane[:3, 0]  # the ring's reference: not along the pin's axis
            pin = meshes.cylinder(self.peg.base, self.peg.tip, self.peg.radius, across, tube_sides)
            objs.append(SceneObject("occluder", len(self.occluders), pin, self.peg.color))
        floor = self.scene.background.floor_height
        if floor is not None:
            T = np.eye(4)
            T[:3, 3] = [self.plane_point[0], self.plane_point[1], floor - 0.005]
            objs.append(
                SceneObject(
                    "floor", 0, meshes.box(T, [3.0, 3.0, 0.01]), self.scene.background.floor_color
                )
            )
        return objs

    def touchable_spheres(self, spacing: float = SAMPLE_SPACING_M) -> tuple[np.ndarray, np.ndarray]:
        """Cables and connectors as a union of spheres: centres (M, 3), radii (M,)."""
        centers = [c.centerline for c in self.cables]
        radii = [np.full(len(c.centerline), c.radius) for c in self.cables]
        for cable in self.cables:
            for conn in cable.connectors:
                n = int(np.ceil(np.linalg.norm(conn.end - conn.start) / spacing)) + 1
                centers.append(np.linspace(conn.start, conn.end, n))
                radii.append(np.full(n, conn.radius))
        if self.peg is not None:  # the pin's tip; the pad never reaches its sides
            centers.append(self.peg.ball[None, :])
            radii.append(np.array([self.peg.radius]))
        return np.vstack(centers), np.concatenate(radii)


def rest_height(occ: OccluderSpec, cables: list[Cable]) -> float:
    """Highest cable top (plane w) under an occluder's footprint, 0 if none."""
    yaw = np.radians(occ.yaw_deg)
    c, s = np.cos(yaw), np.sin(yaw)
    top = 0.0
    for cable in cables:
        rel = cable.plane_uvw[:, :2] - np.asarray(occ.center)
        local = rel @ np.array([[c, -s], [s, c]])
        inside = np.all(np.abs(local) <= np.asarray(occ.size[:2]) / 2 + cable.radius, axis=1)
        if inside.any():
            top = max(top, float((cable.plane_uvw[inside, 2] + cable.radius).max()))
    return top
