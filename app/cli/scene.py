"""``cabletouch scene``: list the built-in scenes, render one, draw a random one.

``scene render NAME|FILE --out DIR`` writes, from the scene's camera home pose:
``rgb.png``; ``depth.png`` (uint16 millimetres, 0 = no reading);
``classes.png`` (uint8: 0 background, 1 plane, 2 cable, 3 occluder);
``instances.png`` (uint8: cable index + 1, 0 elsewhere); ``intrinsics.json``
(fx, fy, cx, cy, width, height); ``camera_pose.json`` (world_T_camera, 4 x 4)
and ``ground_truth.json`` (per cable: centerline, radius, endpoints, hidden,
hidden_by). ``--preview`` adds colourised ``depth_preview.png`` and
``classes_preview.png`` for people.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from app.errors import UsageError

if TYPE_CHECKING:  # the renderer (open3d) is imported by the commands that render
    from robot.sim.renderer import Render, Renderer

CLASS_COLOURS = np.array([[60, 60, 60], [196, 178, 150], [230, 40, 40], [60, 120, 220]], np.uint8)


def _fail(message: str, status: int) -> int:
    print(f"cabletouch scene: {message}", file=sys.stderr)
    return status


def _list(args: argparse.Namespace) -> int:
    from robot.sim.scene import list_scenes, load_scene

    for name in list_scenes():
        print(f"{name:14s} {load_scene(name).description}")
    return 0


def depth_preview(depth_m: np.ndarray) -> np.ndarray:
    """A colour-mapped BGR image of a depth map (no reading in black)."""
    valid = depth_m > 0
    if not valid.any():
        return np.zeros((*depth_m.shape, 3), np.uint8)
    import cv2

    lo, hi = np.percentile(depth_m[valid], [1, 99])
    scaled = np.clip((depth_m - lo) / max(hi - lo, 1e-6), 0, 1)
    img = cv2.applyColorMap((255 * (1 - scaled)).astype(np.uint8), cv2.COLORMAP_TURBO)
    img[~valid] = 0
    return img


def classes_preview(classes: np.ndarray) -> np.ndarray:
    """A BGR image of the class map (background grey, plane beige, cable red, occluder blue)."""
    return CLASS_COLOURS[classes][..., ::-1]


def _small(bgr: np.ndarray, width: int | None, nearest: bool) -> np.ndarray:
    if not width or width >= bgr.shape[1]:
        return bgr
    import cv2

    size = (width, round(bgr.shape[0] * width / bgr.shape[1]))
    return cv2.resize(bgr, size, interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_AREA)


def _save_preview(path: Path, bgr: np.ndarray) -> None:
    """A small palette PNG (128 colours) for documentation."""
    from PIL import Image

    img = Image.fromarray(np.ascontiguousarray(bgr[..., ::-1]))
    img.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def write_render(
    out: Render, renderer: Renderer, out_dir: Path, preview: bool, preview_width: int | None = None
) -> None:
    """Write a render and its ground truth in the ``scene render`` layout, all or nothing.

    Every file is first written into a temporary folder beside ``out_dir``;
    only when all of them (ground truth included) are written are they renamed
    into ``out_dir``, so a failure leaves nothing that looks like a render.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--out {out_dir}: is a file, not a folder")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        _write_render_files(out, renderer, staging, preview, preview_width)
        out_dir.mkdir(exist_ok=True)
        for f in sorted(staging.iterdir()):
            os.replace(f, out_dir / f.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _write_render_files(
    out: Render, renderer: Renderer, out_dir: Path, preview: bool, preview_width: int | None
) -> None:
    import cv2

    from app.record.store import strict
    from robot.sim.ground_truth import compute_ground_truth

    depth_mm = np.clip(np.rint(np.nan_to_num(out.depth_m) * 1000.0), 0, 65535).astype(np.uint16)
    for name, img in (
        ("rgb.png", out.rgb[..., ::-1]),
        ("depth.png", depth_mm),
        ("classes.png", out.classes.astype(np.uint8)),
        ("instances.png", np.minimum(out.instances, 255).astype(np.uint8)),
    ):
        if not cv2.imwrite(str(out_dir / name), img):
            raise OSError(f"could not write {name}")
    K = out.K
    intrinsics = {
        "fx": K[0, 0],
        "fy": K[1, 1],
        "cx": K[0, 2],
        "cy": K[1, 2],
        "width": renderer.width,
        "height": renderer.height,
    }
    (out_dir / "intrinsics.json").write_text(
        json.dumps(strict(intrinsics), indent=1, allow_nan=False)
    )
    (out_dir / "camera_pose.json").write_text(
        json.dumps(out.world_T_camera.tolist(), allow_nan=False)
    )
    compute_ground_truth(renderer, out.world_T_camera).write_json(out_dir / "ground_truth.json")
    if preview:
        w = preview_width
        _save_preview(out_dir / "rgb_preview.png", _small(out.rgb[..., ::-1], w, False))
        _save_preview(out_dir / "depth_preview.png", _small(depth_preview(out.depth_m), w, True))
        _save_preview(
            out_dir / "classes_preview.png", _small(classes_preview(out.classes), w, True)
        )


def _render(args: argparse.Namespace) -> int:
    from robot.sim.renderer import Renderer
    from robot.sim.scene import SceneError, load_scene
    from robot.sim.world import World

    try:
        scene = load_scene(args.scene)
        world = World.from_scene(scene)
    except SceneError as err:
        return _fail(str(err), 2)
    renderer = Renderer(world, seed=args.seed)
    out = renderer.render(scene.camera.world_T_camera)
    try:
        write_render(out, renderer, Path(args.out), args.preview, args.preview_width)
    except OSError as err:
        return _fail(f"cannot write to --out {args.out}: {err.strerror}", 1)
    print(f"{scene.name}: wrote {args.out}")
    return 0


def _random(args: argparse.Namespace) -> int:
    if args.seed < 0:
        return _fail(f"--seed must be >= 0, got {args.seed}", 2)
    from app.record.store import write_atomic
    from robot.sim.random_scene import generate as random_scene
    from robot.sim.scene import scene_to_yaml

    scene = random_scene(args.seed)
    try:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(Path(args.out), scene_to_yaml(scene))
    except OSError as err:
        return _fail(f"cannot write --out {args.out}: {err.strerror}", 1)
    print(
        f"{scene.name}: {len(scene.cables)} cables, {len(scene.occluders)} occluders -> {args.out}"
    )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``scene list | render | random``."""
    p = subparsers.add_parser("scene", help="simulated scenes: list, render, random")
    sub = p.add_subparsers(dest="scene_cmd", required=True)
    ls = sub.add_parser("list", help="the built-in scenes")
    ls.set_defaults(func=_list)
    rd = sub.add_parser("render", help="render a scene from its camera home pose")
    rd.add_argument("scene", help="built-in scene name or scene YAML file")
    rd.add_argument("--out", required=True, help="output folder")
    rd.add_argument("--seed", type=int, default=None, help="noise seed (default: the scene's)")
    rd.add_argument("--preview", action="store_true", help="also write colourised previews")
    rd.add_argument("--preview-width", type=int, default=None, help="downscale previews (px)")
    rd.set_defaults(func=_render)
    rn = sub.add_parser("random", help="write a seeded random scene file")
    rn.add_argument("--seed", type=int, required=True)
    rn.add_argument("--out", required=True, help="scene YAML to write")
    rn.set_defaults(func=_random)
