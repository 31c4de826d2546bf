"""``cabletouch perceive``: the visual pipeline on image files.

``perceive --rgb FILE [--mask FILE] [--depth FILE --intrinsics FILE]
[--camera-pose FILE] [--mode paper|default] [--out FILE.json]``

* ``--mask``: a white-on-black cable mask; segmentation is skipped.
* ``--depth``: 16-bit PNG in millimetres (0 = no reading, the run-record and
  ``scene render`` format) or a ``.npy`` array in metres.
* ``--intrinsics``: JSON ``{"fx", "fy", "cx", "cy"[, "width", "height"]}`` or
  ``{"K": 3 x 3}``; without it, a pinhole with the D435i colour field of view
  at the image's own size (fx = fy = 910 px per 1280 px of width for wide
  images, 612 per 640 for 4:3 ones, centre at the image centre).
* Without ``--depth`` (the 2-D path, for any photo): mask (``--mask``, or the
  photo's colour segmentation :func:`perception.segment_photo.segment_photo`
  when absent) → cable instances → ordered centrelines in pixels
  (:func:`perception.pipeline.centerlines_from_mask`); no intrinsics are
  needed and ``centerline_m`` is ``null``.

Output JSON (stdout, or ``--out``)::

  {"cables": [{"centerline_px": [[u, v], ...], "centerline_m": [[x, y, z], ...] | null,
               "endpoints_px": [[u, v], [u, v]], "segments": N, "gaps": N
               [, "visible": [bool, ...], "hidden_spans": [[start, stop], ...]]}],
   "timings_ms": {stage: ms}, "message": "" | "no cable found"}

The 2-D path adds, per cable, ``visible`` (one per ``centerline_px`` sample: False
where the cable is inferred to pass under another one at a crossing, decided from
the colours there, :func:`perception.instances.crossing_layers`; a crossing of two
strands of one colour stays undecided and counts as seen) and ``hidden_spans``
(those samples as ``[start, stop)`` index ranges).

Exit status 0 (also when no cable is found: the JSON says so), 1 when the
pipeline fails, 2 for bad input (the file, folder or key is named; missing
foundation-model files included).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from app.errors import UsageError
from app.record.store import write_atomic

D435I_WIDE_F_PER_PX = 910.0 / 1280.0
D435I_43_F_PER_PX = 612.0 / 640.0


class BadInput(UsageError):
    """A file or argument of ``perceive`` is bad; the message names it."""


def default_intrinsics(width: int, height: int) -> np.ndarray:
    """Pinhole K with the D435i colour field of view at an image's own size."""
    f = (D435I_WIDE_F_PER_PX if width / height >= 1.6 else D435I_43_F_PER_PX) * width
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def _exists(option: str, path: str) -> None:
    if not Path(path).is_file():
        raise BadInput(f"{option} {path}: no such file")


def read_rgb(path: str) -> np.ndarray:
    import cv2  # with the command: OpenCV is a heavy import

    _exists("--rgb", path)
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise BadInput(f"--rgb {path}: not a readable image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


MAX_MASK_FRACTION = 0.5  # cables are thin: a mask whiter than this is not a cable mask


def read_mask(path: str) -> np.ndarray:
    """A white-on-black cable mask (uint8 grey, > 127 = cable), at most half of it cable."""
    import cv2  # with the command: OpenCV is a heavy import

    _exists("--mask", path)
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise BadInput(f"--mask {path}: not a readable image")
    fraction = float((img > 127).mean())
    if fraction > MAX_MASK_FRACTION:
        raise BadInput(
            f"--mask {path}: {100 * fraction:.0f} % of the pixels are cable (at most "
            f"{100 * MAX_MASK_FRACTION:.0f} %): a cable mask is white cables on black"
        )
    return img


MAX_DEPTH_M = 20.0  # a .npy depth beyond this is not metres (a D435i reads up to ~10 m)


def read_depth(path: str) -> np.ndarray:
    """Depth in metres: a ``.npy`` float array in metres or a 16-bit PNG in millimetres.

    A ``.npy`` must be float (NaN or 0 = no reading), 2-D, and within
    [0, :data:`MAX_DEPTH_M`] m: an integer array (millimetres), a bool or a
    complex one is refused, naming the dtype.
    """
    import cv2  # with the command: OpenCV is a heavy import

    _exists("--depth", path)
    if path.endswith(".npy"):
        try:
            raw = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as err:
            raise BadInput(f"--depth {path}: not a readable .npy array: {err}") from None
        if raw.dtype.kind in "ui":
            raise BadInput(
                f"--depth {path}: dtype {raw.dtype}: a .npy depth is float metres; "
                "integer depth is millimetres: save it as a 16-bit PNG"
            )
        if raw.dtype.kind != "f":
            raise BadInput(f"--depth {path}: dtype {raw.dtype}: a .npy depth must be float metres")
        if raw.ndim != 2:
            raise BadInput(f"--depth {path}: expected a 2-D array, got shape {raw.shape}")
        depth = raw.astype(np.float32)
        finite = depth[np.isfinite(depth)]
        if np.isinf(depth).any() or (finite < 0).any():
            raise BadInput(
                f"--depth {path}: depth must be >= 0 m or NaN (no reading); "
                "found negative or infinite values"
            )
        if finite.size and float(finite.max()) > MAX_DEPTH_M:
            raise BadInput(
                f"--depth {path}: values up to {float(finite.max()):g} are not "
                f"metres (at most {MAX_DEPTH_M:g} m): millimetres? divide by 1000"
            )
        return depth
    img = cv2.imread(path, cv2.IMREAD_ANYDEPTH)
    if img is None:
        raise BadInput(f"--depth {path}: not a readable image")
    if img.ndim != 2 or img.dtype != np.uint16:
        raise BadInput(
            f"--depth {path}: expected a 16-bit single-channel PNG in millimetres, "
            f"got {img.dtype} with shape {img.shape}"
        )
    return img.astype(np.float32) / 1000.0


MAX_FOCAL_PX = 100_000.0


def _read_json(option: str, path: str) -> object:
    _exists(option, path)
    try:
        return json.loads(Path(path).read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise BadInput(f"{option} {path}: not a JSON file: {err}") from None


def _number(option: str, path: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise BadInput(f"{option} {path}: {key} must be a number, got {value!r}")
    if not np.isfinite(value):
        raise BadInput(f"{option} {path}: {key} must be finite, got {value!r}")
    return float(value)


def check_intrinsics(K: np.ndarray, source: str, size: tuple[int, int] | None = None) -> None:
    """Refuse a K that no camera has: non-finite, fx or fy not in (0, 1e5] px, skewed rows.

    ``size`` (width, height) also bounds the principal point to [-w, 2w] x [-h, 2h].
    """
    if K.shape != (3, 3) or not np.isfinite(K).all():
        raise BadInput(f"{source}: K must be a finite 3 x 3 matrix")
    fx, fy = K[0, 0], K[1, 1]
    for key, f in (("fx", fx), ("fy", fy)):
        if not 0.0 < f <= MAX_FOCAL_PX:
            raise BadInput(f"{source}: {key} must be in (0, {MAX_FOCAL_PX:g}] px, got {f:g}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0.0:
        raise BadInput(f"{source}: K's last row must be [0, 0, 1] and K[1][0] zero")
    if size is not None:
        w, h = size
        cx, cy = K[0, 2], K[1, 2]
        if not (-w <= cx <= 2 * w and -h <= cy <= 2 * h):
            raise BadInput(
                f"{source}: principal point ({cx:g}, {cy:g}) px is far outside the {w} x {h} image"
            )


def read_intrinsics(path: str, size: tuple[int, int] | None = None) -> np.ndarray:
    """K from ``{"fx", "fy", "cx", "cy"}`` or ``{"K": 3 x 3}``, checked at the door."""
    option = "--intrinsics"
    data = _read_json(option, path)
    if not isinstance(data, dict):
        raise BadInput(f"{option} {path}: expected a JSON object, got {type(data).__name__}")
    if "K" in data:
        rows = data["K"]
        if (
            not isinstance(rows, list)
            or len(rows) != 3
            or not all(isinstance(r, list) and len(r) == 3 for r in rows)
        ):
            raise BadInput(f"{option} {path}: K must be 3 x 3 numbers")
        K = np.array(
            [
                [_number(option, path, f"K[{i}][{j}]", v) for j, v in enumerate(r)]
                for i, r in enumerate(rows)
            ]
        )
    else:
        missing = [k for k in ("fx", "fy", "cx", "cy") if k not in data]
        if missing:
            raise BadInput(f"{option} {path}: missing key(s) {', '.join(missing)}")
        fx, fy, cx, cy = (_number(option, path, k, data[k]) for k in ("fx", "fy", "cx", "cy"))
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    check_intrinsics(K, f"{option} {path}", size)
    return K


def read_pose(path: str) -> np.ndarray:
    """A rigid 4 x 4 world_T_camera: finite, rotation orthonormal, last row [0, 0, 0, 1]."""
    option = "--camera-pose"
    data = _read_json(option, path)
    if (
        not isinstance(data, list)
        or len(data) != 4
        or not all(isinstance(r, list) and len(r) == 4 for r in data)
    ):
        raise BadInput(f"{option} {path}: expected a 4 x 4 matrix (a list of 4 rows of 4)")
    pose = np.array(
        [
            [_number(option, path, f"[{i}][{j}]", v) for j, v in enumerate(r)]
            for i, r in enumerate(data)
        ]
    )
    R = pose[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise BadInput(f"{option} {path}: the 3 x 3 rotation is not a rotation")
    if not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0]):
        raise BadInput(f"{option} {path}: the last row must be [0, 0, 0, 1]")
    return pose


def result_json(result, metric: bool) -> dict:
    """The ``perceive`` output document of a :class:`~perception.pipeline.PipelineResult`."""
    cables = []
    for c in result.cables:
        samples = c.spline.samples if c.spline is not None else c.points
        cables.append(
            {
                "centerline_px": np.round(c.centerline_px, 2).tolist(),
                "centerline_m": np.round(samples, 5).tolist() if metric else None,
                "endpoints_px": np.round(c.endpoints_px, 2).tolist(),
                "segments": int(c.segments),
                "gaps": int(c.gaps),
            }
        )
    return {
        "cables": cables,
        "timings_ms": {k: round(float(v), 3) for k, v in result.timings_ms.items()},
        "message": result.message,
    }


def perceive_2d(args: argparse.Namespace, rgb: np.ndarray, mask: np.ndarray | None) -> int:
    """The 2-D path: ordered centrelines in pixels, no depth, no intrinsics."""
    from perception.pipeline import NO_CABLE, centerlines_from_mask
    from perception.segment_photo import segment_photo

    if args.backend != "classical":
        print("cabletouch perceive: error: --backend foundation needs --depth", file=sys.stderr)
        return 2
    try:
        if mask is None:
            mask = segment_photo(rgb)
            if not mask.any():
                print(
                    f"cabletouch perceive: error: --rgb {args.rgb}: no cable found against "
                    "the photo's background (give --mask)",
                    file=sys.stderr,
                )
                return 2
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = centerlines_from_mask(rgb, mask, mode=args.mode, layers=True)
        for wmsg in caught:
            print(f"cabletouch perceive: warning: {wmsg.message}", file=sys.stderr)
    except ValueError as err:
        print(f"cabletouch perceive: error: {err}", file=sys.stderr)
        return 2
    if res.message == NO_CABLE and args.mask:
        print(
            f"cabletouch perceive: error: --mask {args.mask}: no cable in the mask (only "
            "specks smaller than a cable)",
            file=sys.stderr,
        )
        return 2
    cables = []
    for i, line in enumerate(res.centerlines_px):
        segs = res.segments_px(i)
        cables.append(
            {
                "centerline_px": np.round(line, 2).tolist(),
                "centerline_m": None,
                "visible": res.visible_px(i).tolist(),
                "hidden_spans": [list(span) for span in res.hidden_spans(i)],
                "endpoints_px": np.round(line[[0, -1]], 2).tolist(),
                "segments": len(segs),
                "gaps": len(segs) - 1,
            }
        )
    doc = {
        "cables": cables,
        "timings_ms": {k: round(float(v), 3) for k, v in res.timings_ms.items()},
        "message": res.message,
    }
    return _emit(args, doc)


def _emit(args: argparse.Namespace, doc: dict) -> int:
    """Print the result document, or write it (strict JSON, renamed into place) to --out."""
    text = json.dumps(doc, allow_nan=False)
    if args.out:
        write_atomic(Path(args.out), text)
        n = len(doc["cables"])
        msg = doc["message"]
        print(
            f"{args.out}: {n} cable(s)"
            + (f" ({msg})" if msg else "")
            + f", {sum(doc['timings_ms'].values()):.0f} ms"
        )
    else:
        print(text)
    return 0


def perceive(args: argparse.Namespace) -> int:
    """Handler of ``cabletouch perceive``."""
    from perception.deprojection import InvalidDepthError
    from perception.pipeline import VisualParams, run_visual_pipeline

    try:
        rgb = read_rgb(args.rgb)
        h, w = rgb.shape[:2]
        mask = read_mask(args.mask) if args.mask else None
        depth = read_depth(args.depth) if args.depth else None
        if depth is not None and depth.shape != (h, w):
            raise BadInput(
                f"--depth {args.depth}: shape {depth.shape} does not match the rgb image's {(h, w)}"
            )
        if mask is not None and mask.shape != (h, w):
            raise BadInput(
                f"--mask {args.mask}: shape {mask.shape} does not match the rgb image's {(h, w)}"
            )
        if mask is not None and not (mask > 0).any():
            raise BadInput(f"--mask {args.mask}: the mask is empty (no cable pixel)")
        K = (
            read_intrinsics(args.intrinsics, (w, h))
            if args.intrinsics
            else default_intrinsics(w, h)
        )
        pose = read_pose(args.camera_pose) if args.camera_pose else np.eye(4)
        if not 0 < args.plane_distance <= MAX_DEPTH_M:
            raise BadInput(
                f"--plane-distance must be in (0, {MAX_DEPTH_M:g}] m, got {args.plane_distance}"
            )
    except BadInput as err:
        print(f"cabletouch perceive: error: {err}", file=sys.stderr)
        return 2
    if depth is None:
        return perceive_2d(args, rgb, mask)
    plane = None
    params = VisualParams(mode=args.mode, partition=args.partition)
    backend = args.backend
    if backend == "foundation":
        from perception.segmenters import make_backend

        backend = make_backend("foundation", model_dir=args.model_dir)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = run_visual_pipeline(
                rgb, depth, K, pose, params, cable_mask=mask, plane=plane, backend=backend
            )
        for wmsg in caught:
            print(f"cabletouch perceive: warning: {wmsg.message}", file=sys.stderr)
    except InvalidDepthError as err:
        print(f"cabletouch perceive: error: --depth {args.depth}: {err}", file=sys.stderr)
        return 2
    except FileNotFoundError as err:  # model files of the foundation backend
        print(f"cabletouch perceive: error: --model-dir: {err}", file=sys.stderr)
        return 2
    except (ValueError, RuntimeError) as err:
        print(f"cabletouch perceive: error: {err}", file=sys.stderr)
        return 1
    return _emit(args, result_json(result, metric=True))


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``perceive`` to the ``cabletouch`` command line."""
    p = subparsers.add_parser("perceive", help="run the visual pipeline on image files")
    p.add_argument("--rgb", required=True, help="colour image (PNG, JPEG)")
    p.add_argument("--mask", help="white-on-black cable mask: skips segmentation")
    p.add_argument("--depth", help="depth: 16-bit PNG in mm, or .npy in metres")
    p.add_argument("--intrinsics", help="JSON with fx, fy, cx, cy (or K)")
    p.add_argument("--camera-pose", help="JSON 4 x 4 world_T_camera (default: identity)")
    p.add_argument("--mode", choices=("paper", "default"), default="default")
    p.add_argument(
        "--partition",
        choices=("colour", "topology"),
        default="colour",
        help="with depth, default mode: cables by colour clusters or by topology "
        "(without depth the 2-D path always separates by topology)",
    )
    p.add_argument("--backend", choices=("classical", "foundation"), default="classical")
    p.add_argument(
        "--model-dir",
        default="models",
        help="folder of the Florence-2 and SAM2 ONNX files (foundation backend)",
    )
    p.add_argument(
        "--plane-distance",
        type=float,
        default=0.5,
        help="metres to the fronto-parallel support plane when there is no depth",
    )
    p.add_argument("--out", help="write the JSON here instead of stdout")
    p.set_defaults(func=perceive)
