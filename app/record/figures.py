"""The seed paper's figures of one run record, as PNG files (matplotlib, Agg backend).

:func:`render_figures` reads a run record (see ``docs/CONTRACTS.md``) and writes
one PNG per figure into ``<run>/figures/`` (900 x 600 px by default):

=====================  ===================================================================
``rgb``                camera RGB image
``segmentation``       segmentation overlay (support blue, cables red, clusters outlined)
``segmented``          segmented cables, support surface and the colour clusters
``skeleton_support``   skeleton cloud of every cable and the support cloud (3-D)
``downsampled``        downsampled + merged (t_P) cloud and its projection on the plane
``first_sort``         first sorted cloud with its endpoints in red
``touches_image``      every touch on the image: cable contacts vs plane contacts
``touches_3d``         every touch in 3-D with the pad's y axis, over the visual cloud
``merged``             merged visual + tactile cloud
``second_sort``        second sort with the true endpoints in red
``spline``             interpolated B-spline of every cable
``error``              the reconstruction on the true centreline, error coloured along it
=====================  ===================================================================

A run that failed early lacks files: every figure draws what its inputs allow;
a figure with nothing to draw is skipped and :class:`FigureSet` names the files
it missed. Nothing here raises on a missing or unreadable input.
"""

from __future__ import annotations

import json
import logging
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from app.record.store import LoadedRecord, load_record  # noqa: E402

log = logging.getLogger(__name__)

WIDTH_PX = 900
HEIGHT_PX = 600
DPI = 100
MAX_PLOT_POINTS = 4000  # clouds are subsampled to this many points per artist

DECISION_STYLE = {
    "cable": {"color": "tab:green", "marker": "o", "label": "cable contact"},
    "plane": {"color": "tab:orange", "marker": "x", "label": "plane contact"},
    "none": {"color": "0.5", "marker": ".", "label": "no contact"},
    "crossing": {"color": "tab:red", "marker": "^", "label": "crossing (other branch)"},
}
CABLE_COLORS = ("tab:blue", "tab:purple", "tab:brown", "tab:olive", "tab:cyan", "tab:pink")
_CABLE_FILE = re.compile(r"cable(\d+)_")
_CLUSTER_FILE = re.compile(r"cluster_(\d+)\.png$")


class NothingToDraw(Exception):
    """None of a figure's inputs exist in the record."""


class RecordData:
    """Read-only access to a run record's files; a missing or bad file reads as ``None``.

    The manifest, the streams and ``result.json`` come from
    :func:`app.record.store.load_record` (the one reader of records: a damaged
    record raises :class:`~app.errors.RecordError` there); the frames, masks,
    clouds and per-cable JSON files are read here. Every miss is remembered
    (``misses``) so the report can name it. Loaded files are cached, so figures
    sharing an input read it once.
    """

    def __init__(self, run_dir: str | Path | LoadedRecord) -> None:
        self.record = run_dir if isinstance(run_dir, LoadedRecord) else load_record(run_dir)
        self.run_dir = self.record.path
        self.misses: list[str] = []
        self._cache: dict[str, Any] = {}

    # -- bookkeeping -----------------------------------------------------
    def _miss(self, rel: str, why: str = "missing") -> None:
        entry = rel if why == "missing" else f"{rel} ({why})"
        if entry not in self.misses:
            self.misses.append(entry)

    def _load(self, rel: str, reader: Callable[[Path], Any]) -> Any:
        if rel in self._cache:
            value = self._cache[rel]
            if value is None:
                self._miss(rel)
            return value
        path = self.run_dir / rel
        value = None
        if not path.is_file():
            self._miss(rel)
        else:
            try:
                value = reader(path)
            except Exception as err:  # a torn or corrupt file must not stop the report
                log.warning("%s: unreadable: %s", path, err)
                self._miss(rel, f"unreadable: {err}")
        self._cache[rel] = value
        return value

    def miss_all(self, pattern: str) -> None:
        """Note that no file of a per-cable pattern exists (no cable in the record)."""
        self._miss(pattern)

    # -- typed readers ---------------------------------------------------
    def json(self, rel: str) -> Any:
        return self._load(rel, lambda p: json.loads(p.read_text()))

    def image(self, rel: str) -> np.ndarray | None:
        """An RGB (H, W, 3) uint8 image, or a 2-D array for grey / 16-bit images."""

        def read(p: Path) -> np.ndarray:
            import cv2

            a = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            if a is None:
                raise ValueError("not an image")
            if a.ndim == 3 and a.shape[2] == 4:
                a = a[:, :, :3]
            if a.ndim == 3:
                a = a[:, :, ::-1].copy()
            return a

        return self._load(rel, read)

    def mask(self, rel: str) -> np.ndarray | None:
        a = self.image(rel)
        if a is None:
            return None
        return (a if a.ndim == 2 else a.max(axis=2)) > 0

    def cloud(self, rel: str) -> np.ndarray | None:
        """An (N, 3) float array of a PLY file's points (``None`` when absent or empty)."""

        def read(p: Path) -> np.ndarray | None:
            import open3d as o3d

            # an empty cloud is a valid record entry: keep open3d's "no vertex" warning quiet
            with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                pts = np.asarray(o3d.io.read_point_cloud(str(p)).points, dtype=float)
            return pts.reshape(-1, 3)

        return self._load(rel, read)

    # -- the record's named contents -------------------------------------
    def rgb(self) -> np.ndarray | None:
        a = self.image("frames/rgb.png")
        if a is not None and a.ndim == 2:
            a = np.repeat(a[:, :, None], 3, axis=2)
        return a

    def intrinsics(self) -> np.ndarray | None:
        d = self.json("frames/intrinsics.json")
        if d is None:
            return None
        return np.array([[d["fx"], 0.0, d["cx"]], [0.0, d["fy"], d["cy"]], [0.0, 0.0, 1.0]])

    def camera_pose(self) -> np.ndarray | None:
        d = self.json("frames/camera_pose.json")
        return None if d is None else np.asarray(d, dtype=float).reshape(4, 4)

    def result(self) -> dict[str, Any] | None:
        if self.record.result is None:
            self._miss("result.json")
        return self.record.result

    def ground_truth(self) -> dict[str, Any] | None:
        return self.json("ground_truth.json")

    def touches(self) -> list[dict[str, Any]]:
        if not (self.run_dir / "touches.jsonl").is_file():
            self._miss("touches.jsonl")
        return self.record.touches

    def cable_indices(self) -> list[int]:
        """Cables the record holds files of (clouds, endpoints); else those of result.json.

        A colour cluster the pipeline dropped (no clouds) is not a cable here.
        """
        found: set[int] = set()
        for sub in ("clouds", "endpoints"):
            folder = self.run_dir / sub
            if folder.is_dir():
                for p in folder.iterdir():
                    m = _CABLE_FILE.match(p.name)
                    if m:
                        found.add(int(m.group(1)))
        if not found:
            found.update(self.result_cables())
        return sorted(found)

    def result_cables(self) -> dict[int, dict[str, Any]]:
        """result.json's cable models by cable index.

        A model naming its ``index`` is placed there; otherwise the models are
        the cables with an interpolated cloud, in index order (how the tree
        publishes them), or positional when the counts disagree.
        """
        cables = [
            c for c in ((self.record.result or {}).get("cables") or []) if isinstance(c, dict)
        ]
        if cables and all(isinstance(c.get("index"), int) for c in cables):
            return {c["index"]: c for c in cables}
        folder = self.run_dir / "clouds"
        with_curve = (
            sorted(
                int(m.group(1))
                for p in folder.glob("cable*_interpolated.ply")
                if (m := _CABLE_FILE.match(p.name))
            )
            if folder.is_dir()
            else []
        )
        if len(with_curve) == len(cables):
            return dict(zip(with_curve, cables, strict=True))
        return dict(enumerate(cables))

    def cluster_indices(self) -> list[int]:
        folder = self.run_dir / "masks"
        if not folder.is_dir():
            return []
        return sorted(
            int(m.group(1)) for p in folder.iterdir() if (m := _CLUSTER_FILE.match(p.name))
        )

    def stage(self, cable: int, stage: str) -> np.ndarray | None:
        return self.cloud(f"clouds/cable{cable}_{stage}.ply")

    def sort(self, cable: int, which: str) -> dict[str, Any] | None:
        return self.json(f"endpoints/cable{cable}_{which}.json")

    def reconstruction(self, cable: int) -> np.ndarray | None:
        """The cable's interpolated points: result.json's, else the interpolated PLY."""
        model = self.result_cables().get(cable)
        if model is not None:
            pts = model.get("samples") or model.get("points")
            if pts:
                return np.asarray(pts, dtype=float).reshape(-1, 3)
            spline = model.get("spline")
            if spline:
                try:
                    return sample_spline(spline)
                except (ValueError, KeyError, TypeError) as err:
                    self._miss(f"result.json spline of cable {cable}", f"unusable: {err}")
        return self.stage(cable, "interpolated")


def sample_spline(spline: dict[str, Any], n: int = 400) -> np.ndarray:
    """Evaluate a ``{"knots", "coefficients", "degree"}`` B-spline at n parameters (scipy),
    raised onto its ``floor`` (``{"point", "normal", "height_m"}``) when it has one."""
    from scipy.interpolate import BSpline

    from perception.spline import Floor

    t = np.asarray(spline["knots"], dtype=float)
    c = np.asarray(spline["coefficients"], dtype=float)
    k = int(spline["degree"])
    if c.ndim == 2 and c.shape[0] == 3 and c.shape[1] != 3:
        c = c.T  # coefficients stored per axis
    bs = BSpline(t, c, k)
    u = np.linspace(t[k], t[len(t) - k - 1], n)
    pts = np.asarray(bs(u), dtype=float).reshape(n, -1)[:, :3]
    floor = spline.get("floor")
    return pts if floor is None else Floor.from_dict(floor).raise_to(pts)


# -- drawing helpers ------------------------------------------------------
def _subsample_index(count: int, n: int = MAX_PLOT_POINTS) -> np.ndarray:
    """Evenly spread indices of at most n of count points (deterministic)."""
    if count <= n:
        return np.arange(count)
    return np.linspace(0, count - 1, n).astype(int)


def _ax3d(fig: Figure, pos: int | tuple[int, int, int] = 111, title: str = "") -> Any:
    ax = fig.add_subplot(*(pos if isinstance(pos, tuple) else (pos,)), projection="3d")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.set_zlabel("z [m]", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.locator_params(nbins=5)
    ax.view_init(elev=40, azim=-70)
    return ax


def _equal_3d(ax: Any, clouds: list[np.ndarray]) -> None:
    pts = [c for c in clouds if c is not None and len(c)]
    if not pts:
        return
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = max(float((hi - lo).max()), 2e-3)
    # equal scale on every axis, but a flat scene keeps a flat box (at least 1/5 as tall)
    ranges = np.maximum(hi - lo, 0.2 * span) * 1.05
    centre = (lo + hi) / 2
    ax.set_xlim(centre[0] - ranges[0] / 2, centre[0] + ranges[0] / 2)
    ax.set_ylim(centre[1] - ranges[1] / 2, centre[1] + ranges[1] / 2)
    ax.set_zlim(centre[2] - ranges[2] / 2, centre[2] + ranges[2] / 2)
    ax.set_box_aspect(tuple(ranges / ranges.max()), zoom=1.1)


def _scatter(ax: Any, pts: np.ndarray, **kw: Any) -> None:
    """A 3-D scatter of at most MAX_PLOT_POINTS points (per-point colours subsampled alike)."""
    idx = _subsample_index(len(pts))
    c = kw.get("c")
    if c is not None and np.ndim(c) >= 1 and len(c) == len(pts):
        kw["c"] = np.asarray(c)[idx]
    p = pts[idx]
    ax.scatter(p[:, 0], p[:, 1], p[:, 2], depthshade=False, **kw)


def _line(ax: Any, pts: np.ndarray, **kw: Any) -> None:
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], **kw)


def _color(i: int) -> str:
    return CABLE_COLORS[i % len(CABLE_COLORS)]


def _image_ax(fig: Figure, pos: tuple[int, int, int], img: np.ndarray, title: str) -> Any:
    ax = fig.add_subplot(*pos)
    ax.imshow(img)
    ax.set_title(title, fontsize=10)
    ax.set_axis_off()
    return ax


def _legend(ax: Any) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        uniq = dict(zip(labels, handles))
        ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc="upper right")


def project_to_image(
    points_world: np.ndarray, K: np.ndarray, world_T_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N, 2) of world points (perception's projection) and a mask of
    those in front of the camera (the others' pixels are NaN)."""
    from perception.pipeline import project_to_image as project

    pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
    pose = np.asarray(world_T_camera, dtype=float)
    front = (pts - pose[:3, 3]) @ pose[:3, 2] > 1e-6  # depth along the optical axis
    uv = np.full((len(pts), 2), np.nan)
    if front.any():
        uv[front] = project(pts[front], K, pose)
    return uv, front


def touch_point(record: dict[str, Any]) -> np.ndarray | None:
    """Where a touch happened: its contact point, else the pad's origin."""
    if record.get("point") is not None:
        return np.asarray(record["point"], dtype=float).reshape(3)
    pose = record.get("pad_pose")
    if pose is None:
        return None
    return np.asarray(pose, dtype=float).reshape(4, 4)[:3, 3]


# -- the figures ----------------------------------------------------------
def _fig_rgb(data: RecordData, fig: Figure) -> None:
    rgb = data.rgb()
    if rgb is None:
        raise NothingToDraw
    _image_ax(fig, (1, 1, 1), rgb, f"camera RGB ({rgb.shape[1]} x {rgb.shape[0]})")


def _overlay(
    rgb: np.ndarray, mask: np.ndarray, color: tuple[int, int, int], alpha: float = 0.5
) -> np.ndarray:
    out = rgb.astype(float)
    out[mask] = (1 - alpha) * out[mask] + alpha * np.asarray(color, dtype=float)
    return out.astype(np.uint8)


def _fig_segmentation(data: RecordData, fig: Figure) -> None:
    rgb = data.rgb()
    support = data.mask("masks/support.png")
    cables = data.mask("masks/cables.png")
    if rgb is None and support is None and cables is None:
        raise NothingToDraw
    base = (
        rgb
        if rgb is not None
        else np.full((*(support if support is not None else cables).shape, 3), 255, np.uint8)
    )
    img = base.copy()
    if support is not None and support.shape == img.shape[:2]:
        img = _overlay(img, support, (40, 90, 255), 0.45)
    if cables is not None and cables.shape == img.shape[:2]:
        img = _overlay(img, cables, (255, 30, 30), 0.7)
    ax = _image_ax(fig, (1, 1, 1), img, "segmentation: support (blue), cables (red)")
    for i in data.cluster_indices():
        m = data.mask(f"masks/cluster_{i}.png")
        if m is not None and m.shape == img.shape[:2] and m.any():
            ax.contour(m.astype(float), levels=[0.5], colors=[_color(i)], linewidths=0.8)
            ys, xs = np.nonzero(m)
            ax.text(
                xs.min(),
                max(ys.min() - 8, 0),
                f"cluster {i}",
                color=_color(i),
                fontsize=8,
                bbox={"facecolor": "white", "alpha": 0.8, "pad": 1, "edgecolor": "none"},
            )


def _fig_segmented(data: RecordData, fig: Figure) -> None:
    rgb = data.rgb()
    support = data.mask("masks/support.png")
    cables = data.mask("masks/cables.png")
    clusters = [
        (i, m)
        for i in data.cluster_indices()
        if (m := data.mask(f"masks/cluster_{i}.png")) is not None
    ]
    panels: list[tuple[str, np.ndarray]] = []
    for title, m in (("segmented cables", cables), ("support surface", support)):
        if m is None:
            continue
        img = np.full((*m.shape, 3), 245, np.uint8)  # masked-out pixels in light grey
        if rgb is not None and rgb.shape[:2] == m.shape:
            img[m] = rgb[m]
        else:
            img[m] = 0
        panels.append((title, img))
    if clusters:
        shape = clusters[0][1].shape
        img = np.full((*shape, 3), 245, np.uint8)
        for i, m in clusters:
            if m.shape == shape:
                img[m] = (np.asarray(matplotlib.colors.to_rgb(_color(i))) * 255).astype(np.uint8)
        panels.append((f"{len(clusters)} colour cluster(s)", img))
    if not panels:
        raise NothingToDraw
    rows, cols = (1, len(panels)) if len(panels) < 3 else (2, 2)
    for k, (title, img) in enumerate(panels):
        _image_ax(fig, (rows, cols, k + 1), img, title)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.94, bottom=0.02, wspace=0.05, hspace=0.12)


def _per_cable(data: RecordData, stage: str) -> list[tuple[int, np.ndarray]]:
    cables = data.cable_indices()
    if not cables:
        data.miss_all(f"clouds/cable*_{stage}.ply")
    return [(i, p) for i in cables if (p := data.stage(i, stage)) is not None and len(p)]


def _fig_skeleton_support(data: RecordData, fig: Figure) -> None:
    skel = _per_cable(data, "skeleton")
    support = data.cloud("clouds/support.ply")
    if not skel and (support is None or not len(support)):
        raise NothingToDraw
    ax = _ax3d(fig, 121, "skeleton cloud")
    for i, p in skel:
        _scatter(ax, p, s=2, color=_color(i), label=f"cable {i} ({len(p)} pts)")
    _equal_3d(ax, [p for _, p in skel])
    _legend(ax)
    ax2 = _ax3d(fig, 122, "support cloud")
    if support is not None and len(support):
        _scatter(ax2, support, s=1, c=support[:, 2], cmap="viridis")
        ax2.set_title(f"support cloud ({len(support)} pts)", fontsize=10)
        _equal_3d(ax2, [support])


def _fig_downsampled(data: RecordData, fig: Figure) -> None:
    down = _per_cable(data, "down")
    proj = _per_cable(data, "proj")
    if not down and not proj:
        raise NothingToDraw
    for k, (title, clouds) in enumerate(
        (("downsampled + merged (d_m, t_P)", down), ("projected on the plane", proj))
    ):
        ax = _ax3d(fig, 121 + k, title)
        for i, p in clouds:
            _scatter(ax, p, s=12, color=_color(i), label=f"cable {i} ({len(p)} pts)")
        _equal_3d(ax, [p for _, p in down + proj])
        _legend(ax)


def _sort_segments(sort: dict[str, Any]) -> list[np.ndarray]:
    """The ordered segments of a sort; a spliced sort (one ordered ``points`` chain) is one."""
    segs = sort.get("segments")
    if not segs and sort.get("points"):
        segs = [sort["points"]]
    return [np.asarray(s, dtype=float).reshape(-1, 3) for s in segs or [] if len(s)]


def _sort_endpoints(sort: dict[str, Any], segments: list[np.ndarray]) -> np.ndarray | None:
    """A sort's endpoints; a spliced chain's are its two ends."""
    if sort.get("endpoints"):
        return np.asarray(sort["endpoints"], dtype=float).reshape(-1, 3)
    if len(segments) == 1 and len(segments[0]) >= 2:
        return segments[0][[0, -1]]
    return None


def _draw_sort(
    data: RecordData, fig: Figure, which: str, fallback_stage: str | None, title: str
) -> None:
    ax = _ax3d(fig, 111, title)
    drawn: list[np.ndarray] = []
    if not data.cable_indices():
        data.miss_all(f"endpoints/cable*_{which}.json")
    for i in data.cable_indices():
        sort = data.sort(i, which)
        segments = _sort_segments(sort) if sort else []
        if not segments and fallback_stage:
            p = data.stage(i, fallback_stage)
            segments = [p] if p is not None and len(p) else []
        for j, seg in enumerate(segments):
            _line(
                ax,
                seg,
                color=_color(i),
                lw=1.2,
                label=f"cable {i}: {len(segments)} segment(s)" if j == 0 else None,
            )
            order = np.linspace(0, 1, len(seg))
            ax.scatter(
                seg[:, 0], seg[:, 1], seg[:, 2], c=order, cmap="viridis", s=10, depthshade=False
            )
            drawn.append(seg)
        e = _sort_endpoints(sort, segments) if sort else None
        if e is not None:
            ax.scatter(
                e[:, 0],
                e[:, 1],
                e[:, 2],
                color="red",
                s=60,
                depthshade=False,
                label="endpoints",
                zorder=5,
            )
            drawn.append(e)
    if not drawn:
        raise NothingToDraw
    _equal_3d(ax, drawn)
    _legend(ax)


def _fig_first_sort(data: RecordData, fig: Figure) -> None:
    _draw_sort(data, fig, "first", "sorted", "first sort (order coloured), endpoints in red")


def _fig_second_sort(data: RecordData, fig: Figure) -> None:
    _draw_sort(data, fig, "second", None, "second sort of the merged cloud, endpoints in red")


def _fig_touches_image(data: RecordData, fig: Figure) -> None:
    rgb, K, pose = data.rgb(), data.intrinsics(), data.camera_pose()
    touches = data.touches()
    if rgb is None or K is None or pose is None:
        raise NothingToDraw
    ax = _image_ax(fig, (1, 1, 1), rgb, f"{len(touches)} touch(es) on the image")
    pts = [(t.get("decision", "none"), p) for t in touches if (p := touch_point(t)) is not None]
    if pts:
        uv, front = project_to_image(np.array([p for _, p in pts]), K, pose)
        for (decision, _), (u, v), ok in zip(pts, uv, front, strict=True):
            if not ok:
                continue
            style = DECISION_STYLE.get(decision, DECISION_STYLE["none"])
            ax.scatter(
                [u],
                [v],
                s=28,
                color=style["color"],
                marker=style["marker"],
                label=style["label"],
                linewidths=1.5,
            )
    ax.set_xlim(0, rgb.shape[1])
    ax.set_ylim(rgb.shape[0], 0)
    _legend(ax)


def _fig_touches_3d(data: RecordData, fig: Figure) -> None:
    touches = data.touches()
    visual = _per_cable(data, "proj") or _per_cable(data, "down")
    if not touches and not visual:
        raise NothingToDraw
    ax = _ax3d(fig, 111, f"{len(touches)} touch(es) in 3-D, pad y axis as arrows")
    drawn = []
    for _, p in visual:
        _scatter(ax, p, s=6, color="0.6", label="visual points")
        drawn.append(p)
    for t in touches:
        p = touch_point(t)
        if p is None:
            continue
        style = DECISION_STYLE.get(t.get("decision", "none"), DECISION_STYLE["none"])
        ax.scatter(
            [p[0]],
            [p[1]],
            [p[2]],
            color=style["color"],
            marker=style["marker"],
            s=30,
            label=style["label"],
            depthshade=False,
        )
        if t.get("pad_pose") is not None:
            T = np.asarray(t["pad_pose"], dtype=float).reshape(4, 4)
            o, y = T[:3, 3], T[:3, 1] * 0.006
            ax.quiver(o[0], o[1], o[2], y[0], y[1], y[2], color=style["color"], linewidth=0.7)
            drawn.append(o[None])
        drawn.append(p[None])
    _equal_3d(ax, drawn)
    _legend(ax)


def _fig_merged(data: RecordData, fig: Figure) -> None:
    ax = _ax3d(fig, 111, "merged visual + tactile cloud")
    drawn = []
    if not data.cable_indices():
        data.miss_all("clouds/cable*_merged.ply")
    for i in data.cable_indices():
        visual = data.stage(i, "proj")
        tactile = data.stage(i, "tactile")
        if visual is None and tactile is None:
            merged = data.stage(i, "merged")
            if merged is not None and len(merged):
                _scatter(ax, merged, s=8, color=_color(i), label=f"cable {i} merged")
                drawn.append(merged)
            continue
        if visual is not None and len(visual):
            _scatter(ax, visual, s=8, color=_color(i), label=f"cable {i} visual ({len(visual)})")
            drawn.append(visual)
        if tactile is not None and len(tactile):
            _scatter(
                ax,
                tactile,
                s=22,
                color="tab:green",
                marker="^",
                label=f"cable {i} tactile ({len(tactile)})",
            )
            drawn.append(tactile)
    if not drawn:
        raise NothingToDraw
    _equal_3d(ax, drawn)
    _legend(ax)


def _fig_spline(data: RecordData, fig: Figure) -> None:
    ax = _ax3d(fig, 111, "interpolated B-spline")
    drawn = []
    data.result()
    models = data.result_cables()
    if not data.cable_indices():
        data.miss_all("clouds/cable*_interpolated.ply")
    for i in data.cable_indices():
        curve = data.reconstruction(i)
        if curve is None or not len(curve):
            continue
        merged = data.stage(i, "merged")
        if merged is not None and len(merged):
            _scatter(ax, merged, s=6, color="0.55", label="merged points")
        length = (models.get(i) or {}).get("length_m")
        label = f"cable {i}" + (f" ({length * 1000:.0f} mm)" if length else "")
        _line(ax, curve, color=_color(i), lw=2, label=label)
        drawn.append(curve)
    if not drawn:
        raise NothingToDraw
    _equal_3d(ax, drawn)
    _legend(ax)


def centerline_errors(points: np.ndarray, centerlines: list[np.ndarray]) -> np.ndarray:
    """Distance (m) of every point to the nearest true centreline (perception's metric)."""
    from perception.metrics import point_to_polyline

    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return np.min([point_to_polyline(pts, cl) for cl in centerlines], axis=0)


def _fig_error(data: RecordData, fig: Figure) -> None:
    gt = data.ground_truth()
    if not gt or not gt.get("cables"):
        raise NothingToDraw
    truth = [np.asarray(c["centerline"], dtype=float).reshape(-1, 3) for c in gt["cables"]]
    recon = [
        (i, c) for i in data.cable_indices() if (c := data.reconstruction(i)) is not None and len(c)
    ]
    ax = _ax3d(fig, 111, "")
    for k, (c, spec) in enumerate(zip(truth, gt["cables"], strict=True)):
        hidden = np.asarray(spec.get("hidden") or [False] * len(c), dtype=bool)
        _line(ax, c, color="0.3", lw=1, label="true centreline" if k == 0 else None)
        if hidden.shape == (len(c),) and hidden.any():
            h = c[hidden]
            ax.scatter(
                h[:, 0],
                h[:, 1],
                h[:, 2],
                color="0.75",
                s=2,
                depthshade=False,
                label="hidden from the camera",
            )
    if not recon:
        ax.set_title("ground truth only: no reconstruction in the record", fontsize=10)
        _equal_3d(ax, truth)
        _legend(ax)
        return
    errs = [centerline_errors(c, truth) for _, c in recon]
    allerr = np.concatenate(errs) * 1000
    vmax = max(float(allerr.max()), 1e-3)
    sc = None
    for (_, c), e in zip(recon, errs, strict=True):
        sc = ax.scatter(
            c[:, 0],
            c[:, 1],
            c[:, 2],
            c=e * 1000,
            cmap="plasma",
            vmin=0,
            vmax=vmax,
            s=10,
            depthshade=False,
        )
    fig.colorbar(sc, ax=ax, shrink=0.7, pad=0.12, label="distance to the true centreline [mm]")
    ax.set_title(
        f"reconstruction to the true centreline: mean {allerr.mean():.2f} mm, "
        f"max {allerr.max():.2f} mm (one-sided)",
        fontsize=10,
    )
    _equal_3d(ax, truth + [c for _, c in recon])
    _legend(ax)


@dataclass(frozen=True)
class FigureSpec:
    """One figure: its file stem, the caption the report shows, and how to draw it."""

    name: str
    caption: str
    draw: Callable[[RecordData, Figure], None]


FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("rgb", "Camera RGB image at the home pose.", _fig_rgb),
    FigureSpec(
        "segmentation", 'Semantic segmentation (prompt "shelf and cables").', _fig_segmentation
    ),
    FigureSpec(
        "segmented",
        "Segmented cables and support surface, and the colour clusters.",
        _fig_segmented,
    ),
    FigureSpec(
        "skeleton_support",
        "Point clouds of the skeletonised cables and of the support surface.",
        _fig_skeleton_support,
    ),
    FigureSpec(
        "downsampled",
        "The skeleton downsampled (voxel d_m), closer points than t_P "
        "merged to their midpoint, then projected on the RANSAC plane.",
        _fig_downsampled,
    ),
    FigureSpec(
        "first_sort", "First sorted point cloud with the endpoints in red.", _fig_first_sort
    ),
    FigureSpec(
        "touches_image",
        "Every touch on the camera image: cable contacts vs plane contacts.",
        _fig_touches_image,
    ),
    FigureSpec(
        "touches_3d",
        "Every touch in 3-D: cable contacts vs plane contacts, with the "
        "pad's y axis (the exploration direction).",
        _fig_touches_3d,
    ),
    FigureSpec(
        "merged", "Point cloud obtained by merging the visual and tactile clouds.", _fig_merged
    ),
    FigureSpec(
        "second_sort", "Result of the new sorting step on the merged cloud.", _fig_second_sort
    ),
    FigureSpec("spline", "Interpolated B-spline of every cable.", _fig_spline),
    FigureSpec(
        "error",
        "The reconstruction overlaid on the true centreline, with its error coloured along it.",
        _fig_error,
    ),
)


@dataclass
class FigureResult:
    """What became of one figure: its PNG (or ``None``) and the inputs it missed."""

    spec: FigureSpec
    path: Path | None
    missing: list[str] = field(default_factory=list)
    error: str | None = None


@dataclass
class FigureSet:
    """Every figure of a record, drawn or not."""

    figures: list[FigureResult]

    @property
    def produced(self) -> list[FigureResult]:
        return [f for f in self.figures if f.path is not None]

    @property
    def skipped(self) -> list[FigureResult]:
        return [f for f in self.figures if f.path is None]


def render_figures(
    run_dir: str | Path | LoadedRecord,
    out_dir: str | Path | None = None,
    width_px: int = WIDTH_PX,
    height_px: int = HEIGHT_PX,
) -> FigureSet:
    """Draw every figure of :data:`FIGURES` from the record at ``run_dir`` into PNG files.

    ``out_dir`` defaults to ``<run_dir>/figures``. A figure whose inputs are all
    missing is skipped (its PNG removed if an older one is there); a failure of
    one figure never stops the others.
    """
    data = RecordData(run_dir)
    out = Path(out_dir) if out_dir is not None else data.run_dir / "figures"
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for spec in FIGURES:
        data.misses = []
        fig = plt.figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
        path: Path | None = out / f"{spec.name}.png"
        error = None
        try:
            spec.draw(data, fig)
            tmp = out / f".{spec.name}.{os.getpid()}.tmp.png"
            fig.savefig(tmp, dpi=DPI, format="png")
            os.replace(tmp, path)
        except NothingToDraw:
            path = None
        except Exception as err:  # one broken figure must not stop the report
            log.warning("figure %s failed: %s", spec.name, err, exc_info=True)
            error = f"{type(err).__name__}: {err}"
            path = None
        finally:
            plt.close(fig)
            (out / f".{spec.name}.{os.getpid()}.tmp.png").unlink(missing_ok=True)
        if path is None:
            (out / f"{spec.name}.png").unlink(missing_ok=True)
        results.append(FigureResult(spec, path, list(data.misses), error))
    return FigureSet(results)
