"""Do the perception outputs stay the same? Store them once, compare after each change.

Outputs stored (every array, exactly):

* 2-D path (:func:`perception.pipeline.centerlines_from_mask`, ``default`` with layers
  and ``paper``) on every ``--every``-th mBEST photo of each split, at the native
  672 x 896 and at 480 x 640: each cable's ordered centreline, its under-pass flags,
  the groups, the skeleton and the crossings;
* the photo segmenter (:func:`perception.segment_photo.segment_photo`) on the same
  photos (the mask) and the 2-D path on its mask;
* the whole 3-D pipeline (classical segmentation, 1280 x 720) on the case-study scenes
  and ``twins`` (``--scenes``) rendered at their camera pose and, with ``--cell-frames``,
  on the frame a full run acquires (the simulated cell's camera: calibration error,
  noise seed; a change can leave the first alone and move the second), in ``paper`` and
  ``default`` mode and with ``partition="topology"``:
  the segmentation masks, the plane, every cluster's mask, skeleton and stage clouds,
  every cable's points, spline samples and centreline in pixels.

    python bench/check_identical.py --save /tmp/perc_outputs_base.npz
    python bench/check_identical.py --compare /tmp/perc_outputs_base.npz

``--compare`` prints each key that differs (shape, or the largest absolute difference)
and exits 1 when any does. The data set is GPL: the file goes outside the repository.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.datasets import SPLITS, find_dataset, load_mbest_photo, mbest_photos  # noqa: E402
from perception.pipeline import (  # noqa: E402
    VisualParams,
    centerlines_from_mask,
    run_visual_pipeline,
)
from perception.segment_photo import segment_photo  # noqa: E402

SCENES = ("cs1_clear", "cs2_clear", "cs1_occluded", "cs2_occluded", "twins")


def _put_2d(out: dict[str, np.ndarray], key: str, res) -> None:
    out[f"{key}/message"] = np.array(res.message)
    out[f"{key}/mask"] = res.cable_mask
    if res.instances is None:
        return
    out[f"{key}/skeleton"] = res.instances.skeleton
    out[f"{key}/crossings"] = res.instances.crossings_px
    out[f"{key}/radius"] = np.array(res.instances.radius_px)
    out[f"{key}/groups"] = np.array(repr(res.groups))
    for i, line in enumerate(res.centerlines_px):
        out[f"{key}/cable{i}"] = line
        out[f"{key}/under{i}"] = res.under_px(i)


def photos_2d(out: dict[str, np.ndarray], every: int) -> None:
    root = find_dataset("mbest-dlo")
    if root is None:
        raise SystemExit("mbest-dlo data set not found (set CABLETOUCH_DATASETS)")
    for split in SPLITS:
        for f in mbest_photos(root, split)[::every]:
            photo = load_mbest_photo(f)
            for size in ("native", "480x640"):
                rgb, mask = photo.rgb, photo.union_mask
                if size != "native":
                    rgb = cv2.resize(rgb, (480, 640), interpolation=cv2.INTER_AREA)
                    lab = cv2.resize(photo.labels, (480, 640), interpolation=cv2.INTER_NEAREST)
                    mask = lab > 0
                key = f"2d/{photo.name}/{size}"
                _put_2d(out, f"{key}/default", centerlines_from_mask(rgb, mask, layers=True))
                _put_2d(out, f"{key}/paper", centerlines_from_mask(rgb, mask, mode="paper"))
            seg = segment_photo(photo.rgb)
            out[f"2d/{photo.name}/segment_photo"] = seg
            if seg.any():
                _put_2d(out, f"2d/{photo.name}/photo", centerlines_from_mask(photo.rgb, seg))


def _rendered(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rgb, depth, K, world_T_camera) of the scene rendered at its camera pose."""
    from robot.sim.renderer import Renderer
    from robot.sim.scene import load_scene
    from robot.sim.world import World

    scene = load_scene(name)
    pose = scene.camera.world_T_camera
    pose = pose() if callable(pose) else pose
    f = Renderer(World.from_scene(scene)).render(pose)
    return f.rgb, f.depth_m, f.K, f.world_T_camera


def _acquired(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The frame a full run's ``AcquireImage`` gets: the simulated cell's camera (the
    configuration's seed, its calibration error, the pose the application believes)."""
    from app.cell import build_sim_cell
    from app.config import load_config

    cfg = load_config()
    cell = build_sim_cell(cfg, name, cfg.sim.seed)
    cell.connect()
    try:
        f = cell.camera.capture()
    finally:
        cell.close()
    return f.rgb, f.depth_m, f.K, f.camera_pose


def scenes_3d(out: dict[str, np.ndarray], scenes: list[str], prefix: str = "3d") -> None:
    for name in scenes:
        rgb, depth_m, K, pose = (_acquired if prefix == "3dcell" else _rendered)(name)
        for label, params in (
            ("paper", VisualParams(mode="paper")),
            ("default", VisualParams()),
            ("topology", VisualParams(partition="topology")),
        ):
            res = run_visual_pipeline(rgb, depth_m, K, pose, params)
            key = f"{prefix}/{name}/{label}"
            out[f"{key}/cable_mask_seg"] = res.segmentation.cable_mask
            out[f"{key}/support_mask_seg"] = res.segmentation.support_mask
            out[f"{key}/cable_mask"] = res.cable_mask
            out[f"{key}/plane"] = np.concatenate([res.plane.point, res.plane.normal])
            for i, cr in enumerate(res.cluster_results):
                out[f"{key}/cluster{i}/mask"] = cr.mask
                out[f"{key}/cluster{i}/skeleton"] = cr.skeleton
                out[f"{key}/cluster{i}/radius"] = np.array(cr.radius_m)
                out[f"{key}/cluster{i}/p_skel"] = cr.points_skeleton
                out[f"{key}/cluster{i}/p_down"] = cr.points_down
                out[f"{key}/cluster{i}/p_proj"] = cr.points_proj
                out[f"{key}/cluster{i}/endpoints"] = cr.ordering.endpoints
            for i, c in enumerate(res.cables):
                out[f"{key}/cable{i}/points"] = c.points
                out[f"{key}/cable{i}/samples"] = (
                    c.spline.samples if c.spline is not None else np.zeros((0, 3))
                )
                out[f"{key}/cable{i}/centerline_px"] = c.centerline_px
                out[f"{key}/cable{i}/endpoints"] = c.endpoints


def compare(new: dict[str, np.ndarray], path: Path, parts: set[str]) -> int:
    old = {k: v for k, v in np.load(path, allow_pickle=False).items() if k.split("/")[0] in parts}
    old = {
        k: v
        for k, v in old.items()
        if k.split("/")[0] not in ("3d", "3dcell") or k.split("/")[1] in parts
    }
    bad = 0
    for k in sorted(set(old) | set(new)):
        if k not in new or k not in old:
            print(f"{k}: only in {'the stored file' if k in old else 'this run'}")
            bad += 1
            continue
        a, b = old[k], new[k]
        if a.shape != b.shape or a.dtype != b.dtype:
            print(f"{k}: {a.dtype}{a.shape} stored, {b.dtype}{b.shape} now")
            bad += 1
        elif not np.array_equal(a, b):
            if a.dtype.kind in "fiub":
                diff = np.abs(a.astype(float) - b.astype(float))
                print(f"{k}: {int((diff > 0).sum())} values differ, max {diff.max():.3g}")
            else:
                print(f"{k}: {a!s} stored, {b!s} now")
            bad += 1
    print(f"{len(set(old) | set(new))} arrays compared, {bad} differ")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", type=Path)
    g.add_argument("--compare", type=Path)
    ap.add_argument("--every", type=int, default=8, help="every N-th photo of each split")
    ap.add_argument("--scenes", nargs="*", default=list(SCENES))
    ap.add_argument("--no-photos", action="store_true")
    ap.add_argument(
        "--cell-frames",
        action="store_true",
        help="also the frames a full run acquires (the simulated cell's camera)",
    )
    args = ap.parse_args()
    out: dict[str, np.ndarray] = {}
    if not args.no_photos:
        photos_2d(out, args.every)
    scenes_3d(out, args.scenes)
    if args.cell_frames:
        scenes_3d(out, args.scenes, "3dcell")
    if args.save:
        np.savez_compressed(args.save, **out)
        print(f"{len(out)} arrays stored in {args.save}")
        return 0
    parts = {"3d", *args.scenes} | (set() if args.no_photos else {"2d"})
    parts |= {"3dcell"} if args.cell_frames else set()
    return compare(out, args.compare, parts)


if __name__ == "__main__":
    raise SystemExit(main())
