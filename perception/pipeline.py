"""The whole visual pipeline as one function, returning every intermediate.

Algorithm 1 of the seed up to the endpoints (and the B-spline of what vision
sees): segment → process masks → RANSAC plane → cable instances (``paper``:
HDBSCAN colour clusters; ``default``: topology on the skeleton of all cable
pixels, :mod:`perception.instances`) → per instance: skeleton → point cloud →
downsample and filter → projection on the plane → endpoint detection → B-spline.

:func:`centerlines_from_mask` is the 2-D path (mask + rgb → instances → ordered
centrelines in pixels), for photos without depth or intrinsics.

``mode="paper"`` follows the seed: skeleton pixels deprojected with the depth
(rays ∩ plane where depth is missing), voxel downsampling d_m, close-point
merging t_P, projection on the plane, the greedy sort.

``mode="default"`` (the project's method): the skeleton is traced into
ordered chains through crossings (:mod:`perception.skeleton_graph`); chain
pixels are deprojected by intersecting their rays with the fitted plane
lifted to the cable's top (noise-free, unlike raw depth) and, where a pass
lies over another cable, by the lift the depth shows
(:func:`perception.deprojection.crossing_lift`); each chain is resampled every
``step_m`` (ends kept), projected onto the cable axis (one radius below the
top) and the chains are linked across gaps
(:func:`perception.ordering.ordering_from_segments`).

Used by ``cabletouch perceive`` and the benchmark; the tree's leaves
(``behaviours/vision.py``, ``behaviours/cable.py``) call the same stage
functions one by one (:func:`support_plane`, :func:`find_clusters`,
:func:`skeleton_trace`, :func:`image_to_point_cloud`, :func:`downsample_stage`,
:func:`plane_projection`, :func:`endpoints_detection`): one Algorithm 1.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from perception.cloud import (
    arc_length,
    downsample_and_filter,
    project_on_plane,
    resample_chain,
)
from perception.clustering import (
    Clusters,
    cable_half_width_px,
    cluster_cables,
    give_blended_seams,
    give_edge_slivers,
)
from perception.deprojection import (
    MAX_LIFT_RADII,
    InvalidDepthError,
    check_intrinsics,
    crossing_lift,
    deproject_pixels,
    depth_to_camera_points,
    has_valid_depth,
    to_world,
    valid_depth,
)
from perception.free_tips import TipView, clip_free_tips
from perception.instances import (
    CableInstances,
    InstanceParams,
    crossing_layers,
    link_across_gaps,
    separate_instances,
)
from perception.mask_distance import MaskDistance
from perception.masks import binarize, check_same_shape, process_cable_mask
from perception.off_support import drop_off_support
from perception.ordering import (
    MODES,
    Ordering,
    OrderingParams,
    detect_endpoints,
    ordering_from_segments,
)
from perception.pixels import union_of
from perception.plain_view import gap_in_plain_view
from perception.plane import Plane, fit_plane
from perception.segmentation import (
    DEFAULT_PROMPT,
    SegmentationBackend,
    SegmentationResult,
)
from perception.segmenters import segment
from perception.skeleton import radius_px, skeleton_pixels, skeletonize
from perception.skeleton_graph import SkeletonTrace, trace_skeleton
from perception.spline import CableSpline, Floor, fit_bspline

NO_CABLE = "no cable found"


@dataclass(frozen=True)
class VisualParams:
    """Parameters of the visual pipeline (metres, pixels where named)."""

    mode: str = "default"
    d_m: float = 0.020  # voxel edge (paper)
    t_P: float = 0.008  # close-point merge distance (paper)
    step_m: float = 0.005  # default mode: resampling step along a chain
    blur_kernel_px: int = 5
    min_area_px: int = 150
    cluster_max_samples: int = 1000
    min_cable_length_m: float = 0.05  # clusters whose curves are all shorter are dropped
    min_chain_length_m: float = 0.015
    plane_step_px: int = 4  # RANSAC on every 4th support pixel (the tree's FitPlane)
    ransac_threshold_m: float = 0.003
    paper_ordering: OrderingParams = field(
        default_factory=lambda: OrderingParams(max_step_m=0.045, max_turn_rad=np.deg2rad(60.0))
    )
    default_ordering: OrderingParams = field(
        default_factory=lambda: OrderingParams(
            max_step_m=0.02,
            join_gap_m=0.012,
            max_gap_m=0.30,
            max_gap_angle_rad=np.deg2rad(70.0),
            min_bend_radius_m=0.02,
        )
    )
    min_instance_length_radii: float = 6.0  # default mode: shorter chains are dropped
    # default mode's 3-D ClusterCables: "colour" (HDBSCAN, then crossing-aware tracing)
    # or "topology" (perception.instances). The 2-D path always uses topology.
    partition: str = "colour"
    seed: int = 0

    def instance_params(self) -> InstanceParams:
        return InstanceParams(
            min_length_radii=self.min_instance_length_radii,
            min_cluster_px=self.min_area_px,
            cluster_max_samples=self.cluster_max_samples,
            seed=self.seed,
        )

    def ordering_params(self) -> OrderingParams:
        return self.paper_ordering if self.mode == "paper" else self.default_ordering


@dataclass
class ClusterResult:
    """Intermediates of one colour cluster."""

    mask: np.ndarray
    skeleton: np.ndarray
    radius_m: float
    points_skeleton: np.ndarray  # P_skeleton (world)
    points_down: np.ndarray  # P_down (paper) / resampled chains (default)
    points_proj: np.ndarray  # P_proj
    ordering: Ordering
    trace: SkeletonTrace | None = None
    half_width_px: float | None = None  # the trace's, when the caller had it
    tips_cut: bool = True  # False: free tips left as traced (split_by_cables' pass)


@dataclass
class CableResult:
    """One cable curve found by vision: its ordered segments, gaps and spline."""

    cluster: int
    chain: int
    points: np.ndarray  # (N, 3) ordered, world
    spline: CableSpline | None
    centerline_px: np.ndarray  # (M, 2) (u, v) of the spline samples
    endpoints: np.ndarray  # (2, 3) outer ends
    endpoints_px: np.ndarray  # (2, 2)
    segments: int
    gaps: int


@dataclass
class PipelineResult:
    """Everything the visual pipeline produced, plus per-stage timings (ms)."""

    segmentation: SegmentationResult | None
    cable_mask: np.ndarray
    plane: Plane
    clusters: Clusters
    cluster_results: list[ClusterResult]
    cables: list[CableResult]
    timings_ms: dict[str, float]
    params: VisualParams
    message: str = ""
    instances: CableInstances | None = None  # default mode: the cable instances

    @property
    def found(self) -> bool:
        return len(self.cables) > 0


class _Timer:
    """Time per named stage (ms, ``clock``: wall time). A stage run inside another (the
    stages ``find_clusters`` runs on a cluster it splits) counts as its own stage and
    not also as the outer one's: the stages add up to the whole."""

    clock = staticmethod(time.perf_counter)

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}
        self._inner: list[float] = []  # per open stage: the time of the stages inside it

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = self.clock()
        self._inner.append(0.0)
        try:
            yield
        finally:
            dt = self.clock() - t0
            inner = self._inner.pop()
            self.ms[name] = self.ms.get(name, 0.0) + 1e3 * (dt - inner)
            if self._inner:
                self._inner[-1] += dt


def fit_support_plane(
    support_mask: np.ndarray,
    depth_m: np.ndarray,
    K: np.ndarray,
    camera_pose: np.ndarray,
    step_px: int = 6,
    threshold_m: float = 0.003,
    seed: int = 0,
) -> Plane:
    """RANSAC plane (world frame, ẑ toward the camera) of the support pixels' depth."""
    pts_c, _ = depth_to_camera_points(depth_m, K, support_mask, step_px)
    if pts_c.shape[0] < 3:
        pts_c, _ = depth_to_camera_points(depth_m, K, None, step_px)
    if pts_c.shape[0] < 3:
        raise InvalidDepthError("depth image has too few valid pixels to fit the support plane")
    pts_w = to_world(pts_c, camera_pose)
    return fit_plane(pts_w, threshold_m, viewpoint=np.asarray(camera_pose)[:3, 3], seed=seed)


def support_plane(
    support_mask: np.ndarray,
    depth_m: np.ndarray,
    K: np.ndarray,
    camera_pose: np.ndarray,
    p: VisualParams,
) -> Plane:
    """The support plane (world frame, ẑ toward the camera): RANSAC on the support
    pixels' depth, every ``plane_step_px`` (:func:`fit_support_plane`)."""
    return fit_support_plane(
        support_mask, depth_m, K, camera_pose, p.plane_step_px, p.ransac_threshold_m, p.seed
    )


@dataclass(frozen=True)
class FoundClusters(Clusters):
    """The clusters of ``ClusterCables``; in default mode one per cable instance (its
    pixels, shared with the other cable at a crossing) and the instances themselves.

    ``stages``: per cluster, its stages after clustering (:class:`ClusterResult`) where
    :func:`split_by_cables` already ran them on exactly this mask (a colour cluster of
    one cable), else None; :func:`run_visual_pipeline` takes them instead of running the
    same stages again."""

    instances: CableInstances | None = None
    stages: tuple[ClusterResult | None, ...] = ()


def find_clusters(
    rgb: np.ndarray,
    cable_mask: np.ndarray,
    plane: Plane,
    K: np.ndarray,
    camera_pose: np.ndarray,
    p: VisualParams,
    depth_m: np.ndarray | None = None,
    timer: _Timer | None = None,
) -> FoundClusters:
    """``ClusterCables``: the cables of the processed cable mask.

    ``paper`` (and ``partition="colour"``, today's default): the seed's HDBSCAN
    colour clusters (:func:`cluster_cables`; pieces shorter than
    ``min_cable_length_m`` at the plane's distance, connectors, join the cluster they
    touch); ``default`` then gives the slivers of blended colour along the seam of two
    touching cables back to them (:func:`give_blended_seams`), a cable's shaded edge put
    in another colour's cluster back to its cable (:func:`give_edge_slivers`), drops
    (with depth) the pieces that cannot be a cable on the support, far higher above the
    plane or far wider than a cable (a block's edge, a sheet's face:
    :func:`perception.off_support.drop_off_support`), and splits a colour cluster that
    holds several cables (same colour) into one cluster per cable, as its own traced and
    ordered chains show them, cut where they span the bare support in plain view
    (:func:`split_by_cables`; ``depth_m`` for their lift).
    ``partition="topology"``: by topology (:func:`separate_instances` on the skeleton
    of all cable pixels, chains linked across gaps only on evidence by
    :func:`link_across_gaps`), one cluster per linked cable; each cluster is then
    skeletonised and traced on its own (:func:`cluster_stages`). With vision alone
    (``bench/bench_partition.py``, 6 named + 30 random scenes) topology is far less
    accurate than colour (random scenes: 13 % vs 33 % topology right, 57.5 % vs 80.5 %
    complete at be54158): it links across an occluder only on 2-D evidence, in separate
    clusters that the 3-D ordering can no longer join, so colour stays the 3-D default;
    the ``twins`` scene (two identical cables) is right with both. ``timer`` times the
    stages run on each cluster while splitting (:func:`run_visual_pipeline`'s)."""
    if p.partition not in ("colour", "topology"):
        raise ValueError(f"partition must be 'colour' or 'topology', got {p.partition!r}")
    mask = np.asarray(cable_mask, dtype=bool)
    if p.mode == "paper" or p.partition == "colour":
        z = float(np.linalg.norm(plane.point - np.asarray(camera_pose)[:3, 3]))
        # the clusters' union is the mask, before and after the seams' repairs: its
        # half-width, worked out once, is theirs
        half_width = cable_half_width_px(mask) if mask.any() else None
        c = cluster_cables(
            rgb,
            mask,
            p.cluster_max_samples,
            min_cluster_px=p.min_area_px,
            fragment_extent_px=p.min_cable_length_m * K[0, 0] / max(z, 1e-6),
            seed=p.seed,
            half_width_px=half_width,
        )
        if p.mode != "paper":  # the seed's partition stays exactly HDBSCAN's
            c = give_blended_seams(c, rgb, half_width_px=half_width)
            c = give_edge_slivers(c, half_width_px=half_width)
            if depth_m is not None:
                kept = drop_off_support(c.masks, depth_m, K, camera_pose, plane)
                idx = [i for i, m in enumerate(kept) if m.any()]
                c = Clusters([kept[i] for i in idx], np.asarray(c.centres_lab)[idx])
            split = [_split_by_cables(m, depth_m, K, camera_pose, plane, p, timer) for m in c.masks]
            parts = [ms for ms, _ in split]
            c = Clusters(
                [m for ms in parts for m in ms],
                np.asarray([c.centres_lab[i] for i, ms in enumerate(parts) for _ in ms]),
            )
            stages = tuple(cr for ms, cr in split for _ in ms)
            return FoundClusters(c.masks, c.centres_lab, stages=stages)
        return FoundClusters(c.masks, c.centres_lab)
    instances = separate_instances(mask, rgb, "default", p.instance_params())
    groups = link_across_gaps(instances, mask, rgb, p.instance_params())
    c = instances_as_clusters(instances, groups, rgb, mask)
    return FoundClusters(c.masks, c.centres_lab, instances=instances)


def split_by_cables(
    cluster_mask: np.ndarray,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane,
    p: VisualParams,
) -> list[np.ndarray]:
    """One mask per cable of a colour cluster: the cluster's own stages (skeleton, trace
    through crossings, ordering across gaps, :func:`cluster_stages`) give its cables; with
    two or more of at least ``min_cable_length_m`` (a chain is cut where it spans a gap
    or a join in plain view of the support: two identical cables' ends meeting in a V, not one
    cable, :func:`_cut_in_plain_view`) each pixel goes to the nearest cable's
    curve in the image and also to every other one within a cable radius (the pixels of a
    crossing belong to both), so each cable is traced on its own and the tree, which fits
    one spline per cluster, reconstructs each (two cables of one colour). A cluster of one
    cable comes back unchanged."""
    return _split_by_cables(cluster_mask, depth_m, K, camera_pose, plane, p)[0]


def _split_by_cables(
    cluster_mask: np.ndarray,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane,
    p: VisualParams,
    timer: _Timer | None = None,
) -> tuple[list[np.ndarray], ClusterResult | None]:
    """:func:`split_by_cables`, and the cluster's stages when it comes back unchanged
    (None when it was split: each part's stages are its own), free tips not cut
    (``tips_cut`` False: :func:`with_free_tips_cut` makes them final)."""
    timer = timer or _Timer()
    mask = np.asarray(cluster_mask, dtype=bool)
    pose = np.asarray(camera_pose, dtype=np.float64)
    with timer.stage("skeleton"):
        skel = skeletonize(mask)
    with timer.stage("to_point_cloud"):
        radius = cable_radius_m(mask, skel, depth_m, K, pose, plane)
    with timer.stage("trace_skeleton"):
        half_width_px = radius_px(mask, skel)  # the trace's, and the split's below
    # the split reads the chains as traced, tips and all (a cut tip must not move the
    # line between two cables); run_visual_pipeline cuts the free tips of the stages it
    # takes back (with_free_tips_cut), the tree traces each cable again anyway
    stages = cluster_stages(
        mask, skel, depth_m, K, pose, plane, radius, p, timer, half_width_px, cut_tips=False
    )
    o = stages.ordering
    r_px = max(1.0, half_width_px)
    curves = [
        c
        for k in range(len(o.chains))
        for c in _cut_in_plain_view(
            o.chain_points(k), mask, depth_m, K, pose, plane, radius, r_px, p.step_m
        )
    ]
    curves = [c for c in curves if c.shape[0] >= 2 and arc_length(c)[-1] >= p.min_cable_length_m]
    if len(curves) < 2:
        return [mask], stages
    dist = []
    for c in curves:
        line = np.full(mask.shape, 255, np.uint8)
        uv = np.round(project_to_image(c, K, pose)).astype(np.int32)
        cv2.polylines(line, [uv.reshape(-1, 1, 2)], False, 0, 1)
        dist.append(cv2.distanceTransform(line, cv2.DIST_L2, 5))
    d = np.stack(dist)
    nearest = np.argmin(d, axis=0)
    return [mask & ((nearest == i) | (d[i] <= r_px)) for i in range(len(curves))], None


def _cut_in_plain_view(
    curve: np.ndarray,
    mask: np.ndarray,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    pose: np.ndarray,
    plane: Plane,
    radius: float,
    r_px: float,
    step_m: float,
) -> list[np.ndarray]:
    """One ordered curve (N, 3), cut wherever two consecutive points farther apart than
    1.5 ``step_m`` (a gap, or close ends joined) span the bare support in plain view
    (:func:`perception.plain_view.gap_in_plain_view`: nothing there could hide a cable,
    so the ends are two cables' ends); without depth, the curve whole."""
    if depth_m is None or curve.shape[0] < 2:
        return [curve]
    jumps = np.flatnonzero(np.linalg.norm(np.diff(curve, axis=0), axis=1) > 1.5 * step_m)
    cuts = [
        int(k) + 1
        for k in jumps
        if gap_in_plain_view(
            project_to_image(curve[k : k + 2], K, pose), mask, depth_m, K, pose, plane, radius, r_px
        )
    ]
    return np.split(curve, cuts) if cuts else [curve]


def cable_radius_m(
    mask: np.ndarray,
    skel: np.ndarray,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane,
) -> float:
    """Cable radius: half the median height of the skeleton (the cable's top) above
    the plane; from the mask width and the plane distance when depth is missing."""
    if depth_m is not None:
        pix = skeleton_pixels(skel)
        pix = pix[valid_depth(np.asarray(depth_m)[pix[:, 1], pix[:, 0]])]  # at the skeleton only
        if pix.shape[0] >= 10:
            pts = deproject_pixels(pix, depth_m, K, camera_pose, plane).points
            h = plane.signed_distance(pts)
            r = 0.5 * float(np.median(h))
            if r > 0:
                return r
    rpx = radius_px(mask, skel)
    pix = skeleton_pixels(skel)
    if pix.shape[0] == 0:
        return 0.0
    pts = deproject_pixels(
        pix[:: max(1, pix.shape[0] // 50)], np.zeros((1, 1)), K, camera_pose, plane, use_depth=False
    ).points
    z = np.linalg.norm(pts - np.asarray(camera_pose)[:3, 3], axis=1)
    return float(rpx * np.nanmedian(z) / K[0, 0])


def project_to_image(points: np.ndarray, K: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """Pixel ``(u, v)`` (N, 2) of world points."""
    T = np.linalg.inv(np.asarray(camera_pose, dtype=np.float64))
    pc = np.asarray(points, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    uv = pc[:, :2] / pc[:, 2:3]
    return uv * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]


@dataclass(frozen=True)
class StageCloud:
    """One cluster's cloud after a stage of Algorithm 1 (world frame, m).

    ``points`` (N, 3); ``chains``: in ``default`` mode the ordered 3-D chains
    that ``points`` stacks (empty in ``paper`` mode, whose clouds are unordered).
    """

    points: np.ndarray
    chains: tuple[np.ndarray, ...] = ()

    @classmethod
    def of_chains(cls, chains: Iterable[np.ndarray]) -> StageCloud:
        chains = tuple(chains)
        return cls(np.vstack(chains) if chains else np.zeros((0, 3)), chains)


def skeleton_trace(
    mask: np.ndarray,
    skel: np.ndarray,
    p: VisualParams,
    half_width_px: float | None = None,
    tips: TipView | None = None,
) -> SkeletonTrace | None:
    """``default``: the skeleton traced into ordered pixel chains through crossings
    (:func:`perception.skeleton_graph.trace_skeleton`), and, given the depth and the
    plane (``tips``), each chain's free tips cut back to the cable's cut
    (:func:`perception.free_tips.clip_free_tips`); ``paper``: None (no tracing).
    ``half_width_px``: the mask's :func:`~perception.skeleton.radius_px` on this
    skeleton, when the caller has it (else worked out here)."""
    if p.mode == "paper":
        return None
    r = radius_px(mask, skel) if half_width_px is None else half_width_px
    trace = trace_skeleton(skel, r)
    if tips is None or tips.depth_m is None:
        return trace
    return clip_free_tips(trace, mask, tips, r, p.instance_params())


def image_to_point_cloud(
    skel: np.ndarray,
    trace: SkeletonTrace | None,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    pose: np.ndarray,
    plane: Plane,
    radius: float,
    p: VisualParams,
    mask: np.ndarray | None = None,
) -> StageCloud:
    """``ImageToPointCloud`` of one cluster: P_skeleton.

    ``paper``: every skeleton pixel with its depth (the ray ∩ the plane where
    depth is missing). ``default``: each traced chain's pixels, their rays
    intersected with the plane lifted to the cable's axis (one radius; the ray
    through the middle of a round cable's silhouette passes through its axis
    at any viewing angle, while the ray's point at the top's height lies r·tan α
    short of it, 1.4 mm at the support's edge) and, where the pass lies over a
    cable, by the lift the depth shows (:func:`perception.deprojection.crossing_lift`;
    the cluster's ``mask`` tells a connector, wider than the cable along all its
    chains, from a raised chain end), then raised one radius along ẑ to the cable's
    top (insensitive to depth noise); chains with fewer than two points are dropped.
    """
    if p.mode == "paper":
        pix = skeleton_pixels(skel)
        depth = depth_m if depth_m is not None else np.zeros(skel.shape, np.float32)
        dep = deproject_pixels(pix, depth, K, pose, plane, use_depth=depth_m is not None)
        return StageCloud(dep.points[np.isfinite(dep.points).all(axis=1)])
    chains = []
    traced = trace.chains if trace is not None else ()
    widths = MaskDistance(np.asarray(mask, dtype=bool)) if mask is not None else None
    # the cable's half-width, worked out once and only if a raised chain end needs it
    half_px = functools.cache(lambda: _half_width_along(traced, widths))
    for chain in traced:
        lift = (
            crossing_lift(
                chain, depth_m, K, pose, plane, radius, widths=widths, cable_half_px=half_px
            )
            if depth_m is not None
            else 0.0
        )
        dep = deproject_pixels(
            chain,
            np.zeros((1, 1)),
            K,
            pose,
            plane,
            use_depth=False,
            plane_offset_m=radius + lift,
        )
        q = dep.points[np.isfinite(dep.points).all(axis=1)] + radius * plane.normal
        if len(q) >= 2:
            chains.append(q)
    return StageCloud.of_chains(chains)


def _half_width_along(chains: Sequence[np.ndarray], widths: MaskDistance | None) -> float | None:
    """The cable's half-width (px): the median of the mask's half-width (``widths``)
    at all its chains' pixels; None without a mask or a chain."""
    if widths is None or not len(chains):
        return None
    return float(np.median(widths.along(np.concatenate(chains))))


def downsample_stage(cloud: StageCloud, p: VisualParams) -> StageCloud:
    """``DownsampleAndFilter``: P_down. ``paper``: voxel centroids of edge d_m, then
    points closer than t_P merged; ``default``: each ordered chain resampled every
    ``step_m`` of arc length (its order and ends kept)."""
    if p.mode == "paper":
        return StageCloud(downsample_and_filter(cloud.points, p.d_m, p.t_P))
    return StageCloud.of_chains(resample_chain(c, p.step_m) for c in cloud.chains)


def plane_projection(cloud: StageCloud, plane: Plane, radius: float, p: VisualParams) -> StageCloud:
    """``PlaneProjection`` along ẑ: P_proj. ``paper``: onto the plane. ``default``:
    onto the cable axis, one radius below the top (a crossing's lift above the
    diameter, at most ``MAX_LIFT_RADII`` radii, kept); chains shorter than
    ``min_chain_length_m`` along the plane are dropped (a lift is no length: a 12 mm
    stub raised 10 mm at one end is still a stub)."""
    if p.mode == "paper":
        return StageCloud(project_on_plane(cloud.points, plane))
    chains = []
    for ch in cloud.chains:
        if arc_length(project_on_plane(ch, plane))[-1] < p.min_chain_length_m:
            continue
        lift = np.clip(plane.signed_distance(ch) - 2.0 * radius, 0.0, MAX_LIFT_RADII * radius)
        chains.append(project_on_plane(ch, plane, offset_m=radius + lift))
    return StageCloud.of_chains(chains)


def endpoints_detection(cloud: StageCloud, plane: Plane, p: VisualParams) -> Ordering:
    """``EndpointsDetection`` (the first sort): ``paper``: the seed's sort of P_proj;
    ``default``: the ordered chains linked across gaps (``ordering_from_segments``)."""
    if p.mode == "paper":
        return detect_endpoints(cloud.points, "paper", p.paper_ordering, plane.normal)
    return ordering_from_segments(list(cloud.chains), "default", p.default_ordering, plane.normal)


def cluster_stages(
    mask: np.ndarray,
    skel: np.ndarray,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    pose: np.ndarray,
    plane: Plane,
    radius: float,
    p: VisualParams,
    timer: _Timer | None = None,
    half_width_px: float | None = None,
    cut_tips: bool = True,
    trace: SkeletonTrace | None = None,
) -> ClusterResult:
    """One cluster's stages after the skeleton, in the tree's order: trace (default;
    free tips cut back unless ``cut_tips`` is False; ``trace``: one already made)
    → P_skeleton → P_down → P_proj → the first sort (``half_width_px``: as
    :func:`skeleton_trace` takes it)."""
    timer = timer or _Timer()
    if trace is None:
        with timer.stage("trace_skeleton"):
            tips = TipView(depth_m, K, pose, plane, radius) if cut_tips else None
            trace = skeleton_trace(mask, skel, p, half_width_px, tips)
    with timer.stage("to_point_cloud"):
        p_skel = image_to_point_cloud(skel, trace, depth_m, K, pose, plane, radius, p, mask)
    with timer.stage("downsample_filter"):
        p_down = downsample_stage(p_skel, p)
    with timer.stage("project_on_plane"):
        p_proj = plane_projection(p_down, plane, radius, p)
    with timer.stage("endpoints"):
        ordering = endpoints_detection(p_proj, plane, p)
    return ClusterResult(
        mask,
        skel,
        radius,
        p_skel.points,
        p_down.points,
        p_proj.points,
        ordering,
        trace,
        half_width_px,
        tips_cut=cut_tips,
    )


def with_free_tips_cut(
    stages: ClusterResult,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    pose: np.ndarray,
    plane: Plane,
    p: VisualParams,
    timer: _Timer | None = None,
) -> ClusterResult:
    """``stages`` (of ``cluster_stages(..., cut_tips=False)``) as :func:`cluster_stages`
    makes them: the same when no tip is free, else the stages after the trace made again
    on the trace with its free tips cut."""
    if stages.tips_cut or stages.trace is None or depth_m is None:
        return stages
    timer = timer or _Timer()
    with timer.stage("trace_skeleton"):
        r = stages.half_width_px
        r = radius_px(stages.mask, stages.skeleton) if r is None else r
        view = TipView(depth_m, K, pose, plane, stages.radius_m)
        cut = clip_free_tips(stages.trace, stages.mask, view, r, p.instance_params())
    if all(len(a) == len(b) for a, b in zip(cut.chains, stages.trace.chains, strict=True)):
        return replace(stages, tips_cut=True)  # no tip was free
    return cluster_stages(
        stages.mask,
        stages.skeleton,
        depth_m,
        K,
        pose,
        plane,
        stages.radius_m,
        p,
        timer,
        r,
        trace=cut,
    )


def process_cluster(
    cluster_mask: np.ndarray,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane,
    params: VisualParams | None = None,
) -> ClusterResult:
    """Everything after clustering for one cluster (what a ForEach over clusters
    runs): skeleton, radius, then the mode's stages up to the endpoints."""
    p = params or VisualParams()
    K = check_intrinsics(K)
    pose = np.asarray(camera_pose, dtype=np.float64)
    mask = np.asarray(cluster_mask, dtype=bool)
    skel = skeletonize(mask)
    radius = cable_radius_m(mask, skel, depth_m, K, pose, plane)
    return cluster_stages(mask, skel, depth_m, K, pose, plane, radius, p)


def run_visual_pipeline(
    rgb: np.ndarray,
    depth_m: np.ndarray | None,
    K: np.ndarray,
    camera_pose: np.ndarray,
    params: VisualParams | None = None,
    cable_mask: np.ndarray | None = None,
    plane: Plane | None = None,
    backend: str | SegmentationBackend = "classical",
    prompt: str = DEFAULT_PROMPT,
) -> PipelineResult:
    """Run the visual pipeline on one RGB-D image.

    ``cable_mask`` skips segmentation (a given cable mask). ``plane`` (world
    frame) skips the RANSAC fit; it is required when ``depth_m`` is None.
    An image without cables gives a result with ``message == "no cable found"``; when
    most of what stood out was taken for obstacles the message says so instead
    (:meth:`SegmentationResult.obstacle_note`), with or without cables found.
    """
    p = params or VisualParams()
    if p.mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {p.mode!r}")
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must have shape (H, W, 3), got {tuple(rgb.shape)}")
    K = check_intrinsics(K)
    pose = np.asarray(camera_pose, dtype=np.float64)
    if pose.shape != (4, 4):
        raise ValueError(f"camera_pose must have shape (4, 4), got {pose.shape}")
    if depth_m is not None:
        depth_m = np.asarray(depth_m, dtype=np.float32)
        check_same_shape("rgb", rgb, "depth_m", depth_m)
        if not has_valid_depth(depth_m):
            raise InvalidDepthError("depth image is entirely invalid (no finite value > 0)")
    elif plane is None:
        raise ValueError("without depth_m a plane must be given")
    timer = _Timer()
    seg = None
    with timer.stage("segmentation"):
        if cable_mask is None:
            seg = segment(rgb, depth_m, K, prompt, backend)
            raw_mask = seg.cable_mask
        else:
            check_same_shape("rgb", rgb, "cable_mask", np.asarray(cable_mask))
            raw_mask = binarize(cable_mask, "cable mask")
    with timer.stage("mask_processing"):
        mask = process_cable_mask(raw_mask, p.blur_kernel_px, p.min_area_px)
    with timer.stage("plane"):
        if plane is None:
            assert depth_m is not None  # checked at the door: no plane needs depth_m
            plane = support_plane(
                seg.support_mask if seg is not None else ~mask, depth_m, K, pose, p
            )
    with timer.stage("clustering"):
        clusters = find_clusters(rgb, mask, plane, K, pose, p, depth_m, timer)
    results: list[ClusterResult] = []
    cables: list[CableResult] = []
    for ci, cmask in enumerate(clusters.masks):
        done = clusters.stages[ci] if clusters.stages else None
        if done is not None:  # split_by_cables ran this cluster's stages already
            cr = with_free_tips_cut(done, depth_m, K, pose, plane, p, timer)
        else:
            with timer.stage("skeleton"):
                skel = skeletonize(cmask)
            with timer.stage("to_point_cloud"):
                radius = cable_radius_m(cmask, skel, depth_m, K, pose, plane)
            cr = cluster_stages(cmask, skel, depth_m, K, pose, plane, radius, p, timer)
        results.append(cr)
        with timer.stage("bspline"):
            cables.extend(_cables_of(ci, cr, K, pose, plane, p))
    message = "" if cables else NO_CABLE
    note = seg.obstacle_note() if seg is not None else ""
    if note:
        message = f"{message}: {note}" if message else note
    return PipelineResult(
        seg, mask, plane, clusters, results, cables, timer.ms, p, message, clusters.instances
    )


def group_trace(instances: CableInstances, group: list[int]) -> SkeletonTrace:
    """The chains of one cable (a group of :func:`~perception.instances.link_across_gaps`,
    ``~k`` = chain k reversed), in order along it."""
    chains = [
        instances.centerlines_px[k] if k >= 0 else instances.centerlines_px[~k][::-1] for k in group
    ]
    flags = [instances.bridged[k] if k >= 0 else instances.bridged[~k][::-1] for k in group]
    return SkeletonTrace(chains, flags)


def instances_as_clusters(
    instances: CableInstances, groups: list[list[int]], rgb: np.ndarray, mask: np.ndarray
) -> Clusters:
    """Default mode's ClusterCables: one 'cluster' per cable (the pixels of its
    instances, shared with the other cable at a crossing) with its mean Lab colour."""
    per_chain = instances.masks(mask)
    masks = [union_of([per_chain[k if k >= 0 else ~k] for k in g]) for g in groups]
    cent = np.zeros((len(masks), 3))
    for i, m in enumerate(masks):
        if m.any():
            px = np.ascontiguousarray(rgb[m], dtype=np.uint8).reshape(-1, 1, 3)
            cent[i] = cv2.cvtColor(px, cv2.COLOR_RGB2LAB).reshape(-1, 3).mean(axis=0)
    return Clusters(masks, cent)


@dataclass
class CenterlineResult:
    """The 2-D path's result: ordered centrelines in pixels and the stage timings."""

    instances: CableInstances | None
    groups: list[list[int]]  # per cable, its chains in order (~k: chain k reversed)
    cable_mask: np.ndarray
    timings_ms: dict[str, float]
    message: str = ""
    under: list[np.ndarray] | None = None  # per chain: samples under another cable
    # (None: over/under not decided, without rgb or without ``layers``)

    @property
    def centerlines_px(self) -> list[np.ndarray]:
        """One ordered polyline per cable (its chains joined across their gaps)."""
        if self.instances is None:
            return []
        return [np.vstack(group_trace(self.instances, g).chains) for g in self.groups]

    def under_px(self, cable: int) -> np.ndarray:
        """Per sample of ``centerlines_px[cable]``: passes under another cable at a
        crossing (:func:`~perception.instances.crossing_layers`; all False without rgb)."""
        assert self.instances is not None
        if self.under is None:
            return np.zeros(self.centerlines_px[cable].shape[0], bool)
        return np.concatenate(
            [self.under[k] if k >= 0 else self.under[~k][::-1] for k in self.groups[cable]]
        )

    def visible_px(self, cable: int) -> np.ndarray:
        """Per sample of ``centerlines_px[cable]``: seen (True), or inferred where the
        cable passes under another one (False). Samples across a crossing whose
        over/under could not be decided (strands of one colour) count as seen."""
        return ~self.under_px(cable)

    def hidden_spans(self, cable: int) -> list[tuple[int, int]]:
        """``(start, stop)`` sample ranges (stop exclusive) of ``centerlines_px[cable]``
        inferred under another cable, in order along it."""
        f = np.concatenate([[False], self.under_px(cable), [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(f))
        return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]

    def segments_px(self, cable: int) -> list[np.ndarray]:
        """The visible pieces of one cable, in order (consecutive ones face a gap)."""
        assert self.instances is not None
        return group_trace(self.instances, self.groups[cable]).chains


def centerlines_from_mask(
    rgb: np.ndarray | None,
    cable_mask: np.ndarray,
    mode: str = "default",
    params: VisualParams | None = None,
    process_mask: bool = True,
    layers: bool = False,
) -> CenterlineResult:
    """Mask (+ rgb) → cable instances → ordered centrelines in pixels, with no depth
    and no intrinsics (what ``perceive --rgb --mask`` returns without depth).

    ``process_mask`` applies the paper's mask processing (blur, contour removal)
    first; ``layers`` (with rgb) decides over/under at each crossing. A mask without
    cable pixels gives ``message == "no cable found"``.
    """
    p = params or VisualParams(mode=mode)
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if rgb is not None:
        check_same_shape("rgb", np.asarray(rgb), "cable_mask", np.asarray(cable_mask))
    timer = _Timer()
    with timer.stage("mask_processing"):
        mask = binarize(cable_mask, "cable mask")
        if process_mask:
            mask = process_cable_mask(mask, p.blur_kernel_px, p.min_area_px)
    if not mask.any():
        return CenterlineResult(None, [], mask, timer.ms, NO_CABLE)
    with timer.stage("instances"):
        inst = separate_instances(mask, rgb, mode, p.instance_params())
    with timer.stage("gaps"):
        groups = (
            [[k] for k in range(len(inst))]
            if mode == "paper"
            else link_across_gaps(inst, mask, rgb, p.instance_params())
        )
    under = None
    if layers and rgb is not None and len(inst):
        with timer.stage("layers"):
            under = crossing_layers(inst, rgb, cable_mask=mask)
    return CenterlineResult(inst, groups, mask, timer.ms, "" if len(inst) else NO_CABLE, under)


FLOOR_RADII = 0.5  # the spline's floor, in cable radii above the support


def support_floor(plane: Plane, radius_m: float, mode: str) -> Floor | None:
    """``default``: the floor of a cable's spline, ``FLOOR_RADII`` radii above the support.
    The axis lies one radius up where the cable rests on the support, and the spline
    wavers about that height by its points' noise (a floor at one radius raised half of
    cs1's samples); half a radius lets that be and stops an overshoot into the support
    (random_1020: 1.2 mm under it, where a cable lying on another drops to the support).
    ``paper``: none, the seed's spline as it comes."""
    if mode == "paper":
        return None
    return Floor(np.asarray(plane.point), np.asarray(plane.normal), FLOOR_RADII * float(radius_m))


def _cables_of(
    ci: int, cr: ClusterResult, K: np.ndarray, pose: np.ndarray, plane: Plane, p: VisualParams
) -> list[CableResult]:
    o = cr.ordering
    floor = support_floor(plane, cr.radius_m, p.mode)
    out = []
    for c in range(len(o.chains)):
        pts = o.chain_points(c)
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        if length < p.min_cable_length_m:
            continue
        spline = fit_bspline(pts, floor=floor) if pts.shape[0] >= 2 else None
        samples = spline.samples if spline is not None else pts
        e0, e1 = o.chain_endpoints(c)
        ends = o.endpoints[[e0, e1]]
        out.append(
            CableResult(
                ci,
                c,
                pts,
                spline,
                project_to_image(samples, K, pose),
                ends,
                project_to_image(ends, K, pose),
                len(o.chains[c]),
                len(o.chains[c]) - 1,
            )
        )
    return out
