"""Benchmark of 2-D cable instances on real photos (the mBEST DLO set, S1-S3).

Input per image: the photo and the union of its instance labels (the true cable
mask). Ground truth per cable: the skeleton of its label mask. Predictions
(ordered pixel centrelines) are matched to ground truth by the Hungarian method
on the symmetric mean distance (:mod:`perception.instance_metrics`). Per image:
count right, coverage and precision within ``--tol`` px, and the method's own
time (wall and CPU of this process). One table per split, then all splits.

    python bench/bench_real_images.py [--methods 2d-default pipeline-default]
        [--splits S1 S2 S3] [--limit N] [--overlays DIR] [--csv FILE]

``prec`` is the plain precision (every output sample counts); ``seen prec`` is the
precision on the samples the method says it sees, leaving out those it infers pass
under another cable at a crossing (``visible`` False in ``perceive``'s JSON; decided
from colour, :func:`perception.instances.crossing_layers`). The labels hold only the
cable on top at a crossing, so the lower cable's samples there are off its label
skeleton even where they are right. Both are reported, per split, and after the tables
the share of the off samples that lie on another cable's label pixel.

Methods: ``2d-<mode>`` is :func:`perception.pipeline.centerlines_from_mask` (mask + rgb
→ instances → ordered centrelines in pixels, what ``perceive --rgb --mask`` runs);
``pipeline-<mode>`` is the whole visual pipeline with a fronto-parallel plane and the
default intrinsics (the centreline of each cable's B-spline projected back to the image).
The data set is GPL: it is read here, never copied; overlays go to ``--overlays``
(outside the repository).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.datasets import (  # noqa: E402
    SPLITS,
    LabelledPhoto,
    find_dataset,
    load_mbest_photo,
    mbest_photos,
)
from perception.instance_metrics import densify, score_instances  # noqa: E402
from perception.skeleton import skeletonize  # noqa: E402

Method = Callable[[np.ndarray, np.ndarray], list[np.ndarray]]


def pipeline_method(mode: str) -> Method:
    from app.cli.perceive import default_intrinsics
    from perception.pipeline import VisualParams, run_visual_pipeline
    from perception.plane import Plane

    def run(rgb: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
        h, w = mask.shape
        plane = Plane(np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, -1.0]))
        res = run_visual_pipeline(
            rgb,
            None,
            default_intrinsics(w, h),
            np.eye(4),
            VisualParams(mode=mode),
            cable_mask=mask,
            plane=plane,
        )
        return [c.centerline_px for c in res.cables]

    return run


def twod_method(mode: str) -> Method:
    from perception.pipeline import centerlines_from_mask

    def run(rgb: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
        res = centerlines_from_mask(rgb, mask, mode=mode, layers=True)
        run.under = [res.under_px(i) for i in range(len(res.centerlines_px))]
        return res.centerlines_px

    return run


def make_method(name: str) -> Method:
    kind, _, mode = name.partition("-")
    if kind == "pipeline":
        return pipeline_method(mode)
    if kind == "2d":
        return twod_method(mode)
    raise SystemExit(f"unknown method {name!r} (pipeline-<mode> or 2d-<mode>)")


def off_samples(
    lines: list[np.ndarray],
    truths: list[np.ndarray],
    labels: np.ndarray,
    label_ids: list[int],
    matches: list[tuple[int, int]],
    tol: float,
) -> tuple[int, int]:
    """Samples (1 px apart) farther than ``tol`` from their matched cable, and how many of
    them lie on another cable's label pixel (under it: the labels hold the top cable)."""
    from scipy.spatial import cKDTree

    h, w = labels.shape
    n_off = n_under = 0
    for i, j in matches:
        dense, _ = densify(lines[i], 1.0)
        d = cKDTree(truths[j]).query(dense)[0]
        off = dense[d > tol]
        uv = np.clip(np.rint(off).astype(int), 0, [w - 1, h - 1])
        lab = labels[uv[:, 1], uv[:, 0]]
        n_off += off.shape[0]
        n_under += int(((lab != 0) & (lab != label_ids[j])).sum())
    return n_off, n_under


def overlay(rgb: np.ndarray, lines: list[np.ndarray]) -> np.ndarray:
    out = (0.6 * rgb).astype(np.uint8)[..., ::-1].copy()
    rng = np.random.default_rng(3)
    for line in lines:
        col = tuple(int(c) for c in rng.integers(80, 256, 3))
        pts = np.rint(np.asarray(line)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, col, 2, cv2.LINE_AA)
        for e in (pts[0, 0], pts[-1, 0]):
            cv2.circle(out, tuple(int(x) for x in e), 5, col, -1)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["2d-default", "2d-paper"])
    ap.add_argument("--splits", nargs="+", default=list(SPLITS))
    ap.add_argument("--limit", type=int, default=0, help="first N photos per split (0: all)")
    ap.add_argument("--tol", type=float, default=3.0, help="distance tolerance (px)")
    ap.add_argument("--overlays", type=Path, help="write overlay PNGs of the first method here")
    ap.add_argument("--csv", type=Path, help="per-image rows to this file")
    ap.add_argument("--show-failures", action="store_true")
    ap.add_argument(
        "--size",
        help="resize photo and labels to WxH first (e.g. 480x640: the "
        "pixel count of 640 x 480 at the photos' portrait aspect)",
    )
    args = ap.parse_args()
    root = find_dataset("mbest-dlo")
    if root is None:
        print("mbest-dlo data set not found (set CABLETOUCH_DATASETS)", file=sys.stderr)
        return 2
    methods = {m: make_method(m) for m in args.methods}
    rows = []  # (split, name, method, count_right, coverage, precision, wall ms, cpu ms)
    for split in args.splits:
        files = mbest_photos(root, split)
        if args.limit:
            files = files[: args.limit]
        for f in files:
            photo = load_mbest_photo(f)
            if args.size:
                w, h = (int(x) for x in args.size.lower().split("x"))
                photo = LabelledPhoto(
                    photo.name,
                    cv2.resize(photo.rgb, (w, h), interpolation=cv2.INTER_AREA),
                    cv2.resize(photo.labels, (w, h), interpolation=cv2.INTER_NEAREST),
                )
            truths = [
                np.column_stack(np.nonzero(skeletonize(m))[::-1]) for m in photo.cable_masks()
            ]
            label_ids = [int(k) for k in np.unique(photo.labels) if k > 0]
            mask = photo.union_mask
            for name, run in methods.items():
                t0, c0 = time.perf_counter(), time.process_time()
                lines = run(photo.rgb, mask)
                wall, cpu = 1e3 * (time.perf_counter() - t0), 1e3 * (time.process_time() - c0)
                s = score_instances(lines, truths, args.tol)
                under = getattr(run, "under", None)
                vis = (
                    score_instances(lines, truths, args.tol, under).precision
                    if under
                    else s.precision
                )
                n_off, n_off_under = off_samples(
                    lines, truths, photo.labels, label_ids, s.matches, args.tol
                )
                rows.append(
                    (
                        split,
                        photo.name,
                        name,
                        s.count_right,
                        s.coverage,
                        s.precision,
                        wall,
                        cpu,
                        vis,
                        s.n_pred,
                        s.n_true,
                        n_off,
                        n_off_under,
                    )
                )
                if args.show_failures and (
                    not s.count_right or s.coverage < 0.98 or s.precision < 0.98
                ):
                    print(
                        f"  {photo.name} {name}: {s.n_pred}/{s.n_true} cables, "
                        f"cov {100 * s.coverage:.1f} prec {100 * s.precision:.1f}"
                    )
                if args.overlays and name == args.methods[0]:
                    args.overlays.mkdir(parents=True, exist_ok=True)
                    cv2.imwrite(
                        str(args.overlays / f"{split}_{f.stem}.png"), overlay(photo.rgb, lines)
                    )
    size = args.size or "native 672x896"
    print(
        f"mBEST DLO photos ({size}), union mask given, tolerance {args.tol:g} px; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    hdr = (
        f"{'split':5s} {'method':18s} {'n':>4s} {'count ok%':>9s} {'cov med%':>8s} "
        f"{'cov mean%':>9s} {'prec med%':>9s} {'prec mean%':>10s} {'ms med':>7s} "
        f"{'cpu med':>7s} {'seen prec med%':>14s}"
    )
    for split in [*args.splits, "all"]:
        print(f"\n{hdr}" if split == args.splits[0] else "", end="")
        for name in args.methods:
            r = [x for x in rows if x[2] == name and (split == "all" or x[0] == split)]
            if not r:
                continue
            a = np.array([x[3:9] for x in r], dtype=float)
            print(
                f"\n{split:5s} {name:18s} {len(r):4d} {100 * a[:, 0].mean():9.1f} "
                f"{100 * np.median(a[:, 1]):8.2f} {100 * a[:, 1].mean():9.2f} "
                f"{100 * np.median(a[:, 2]):9.2f} {100 * a[:, 2].mean():10.2f} "
                f"{np.median(a[:, 3]):7.1f} {np.median(a[:, 4]):7.1f} "
                f"{100 * np.median(a[:, 5]):14.2f}",
                end="",
            )
    print()
    for name in args.methods:
        r = [x for x in rows if x[2] == name]
        n_off, n_under = sum(x[11] for x in r), sum(x[12] for x in r)
        print(
            f"{name}: {n_off} samples off their cable, {100 * n_under / max(n_off, 1):.1f} % of "
            "them on another cable's label (under it: the labels hold only the top cable)"
        )
    if args.csv:
        with args.csv.open("w") as fh:
            fh.write(
                "split,image,method,count_right,coverage,precision,wall_ms,cpu_ms,"
                "precision_visible,n_pred,n_true,n_off,n_off_under_other\n"
            )
            for r in rows:
                fh.write(",".join(str(x) for x in r) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
