"""Benchmark of 2-D cable instances on real photos (the mBEST DLO set, S1-S3).

Input per image: the photo and the union of its instance labels (the true cable
mask). Ground truth per cable: the skeleton of its label mask. Predictions
(ordered pixel centrelines) are matched to ground truth by the Hungarian method
on the symmetric mean distance (:mod:`perception.instance_metrics`). Per image:
count right, coverage and precision within ``--tol`` px, and the method's own
time (wall and CPU of this process). One table per split, then all splits.

    python bench/bench_real_images.py [--methods 2d-default pipeline-default]
        [--splits S1 S2 S3] [--limit N] [--overlays DIR] [--csv FILE]

``prec`` is the plain precision (every output sample counts, the issue's metric);
``seen prec`` is the precision on the samples the method says it sees, leaving out those
it infers pass under another cable at a crossing (``visible`` False in ``perceive``'s JSON;
decided from colour, :func:`perception.instances.crossing_layers`). The labels hold only
the cable on top at a crossing, so the lower cable's samples there are off its label
skeleton even where they are right. A second table checks those hidden samples against
what the labels do say (:mod:`perception.underpass_metrics`): the share on another
cable's label, the share in spans whose two sides lie on the matched cable's own label
(the span joins the right pieces), and ``prec checked``, the plain precision with each
hidden sample scored by those checks instead of its distance to the cut skeleton. A third
splits the samples off their cable by where they lie (another cable's label, beside a
cut, a tip, the cable's own label, the background).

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
from perception.instance_metrics import score_instances  # noqa: E402
from perception.skeleton import radius_px, skeletonize  # noqa: E402
from perception.underpass_metrics import MISS_KINDS, OFF_KINDS, score_underpasses  # noqa: E402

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


def _pct(num: float, den: float) -> float:
    return 100.0 * num / den if den else float("nan")


def print_tables(rows: list[dict], splits: list[str], methods: list[str]) -> None:
    """Per split and all: the counts and medians of the issue's metric, then the hidden
    samples' checks against the labels and where the samples off their cable lie."""
    hdr = (
        f"{'split':5s} {'method':18s} {'n':>4s} {'count ok%':>9s} {'cov med%':>8s} "
        f"{'cov mean%':>9s} {'prec med%':>9s} {'prec mean%':>10s} {'ms med':>7s} "
        f"{'cpu med':>7s} {'seen prec med%':>14s}"
    )
    hdr2 = (
        f"{'split':5s} {'method':18s} {'prec med%':>9s} {'seen prec med%':>14s} "
        f"{'hidden%':>7s} {'hid on other%':>13s} {'hid joins%':>10s} {'spans joined':>12s} "
        f"{'prec checked med%':>17s}"
    )
    groups = [*splits, "all"]

    def pick(name: str, split: str) -> list[dict]:
        return [x for x in rows if x["method"] == name and (split == "all" or x["split"] == split)]

    print(f"\n{hdr}")
    for split in groups:
        for name in methods:
            r = pick(name, split)
            if not r:
                continue
            med = {
                k: float(np.median([x[k] for x in r]))
                for k in r[0]
                if k not in ("split", "image", "method")
            }
            mean = {
                k: float(np.mean([x[k] for x in r]))
                for k in ("count_right", "coverage", "precision")
            }
            print(
                f"{split:5s} {name:18s} {len(r):4d} {100 * mean['count_right']:9.1f} "
                f"{100 * med['coverage']:8.2f} {100 * mean['coverage']:9.2f} "
                f"{100 * med['precision']:9.2f} {100 * mean['precision']:10.2f} "
                f"{med['wall_ms']:7.1f} {med['cpu_ms']:7.1f} "
                f"{100 * med['precision_visible']:14.2f}"
            )
    print(
        "\nHidden samples (inferred under another cable), pooled over the photos: share of all "
        "matched samples;\nof them on another cable's label; in a span whose two sides lie on "
        "the matched cable's label;\nspans joined / spans; 'prec checked': the plain precision "
        "with each hidden sample scored by\nthose checks (on its skeleton or on another label, "
        "and joining the right pieces) instead of its\ndistance to the cut label skeleton "
        "(median of photos; the issue's metric is 'prec').\n"
    )
    print(hdr2)
    for split in groups:
        for name in methods:
            r = pick(name, split)
            if not r:
                continue
            tot = {
                k: sum(x[k] for x in r)
                for k in (
                    "n_hidden",
                    "n_hidden_on_other",
                    "n_hidden_joined",
                    "n_spans",
                    "n_spans_joined",
                )
            }
            print(
                f"{split:5s} {name:18s} {100 * np.median([x['precision'] for x in r]):9.2f} "
                f"{100 * np.median([x['precision_visible'] for x in r]):14.2f} "
                f"{_pct(tot['n_hidden'], sum(x['n_matched'] for x in r)):7.2f} "
                f"{_pct(tot['n_hidden_on_other'], tot['n_hidden']):13.1f} "
                f"{_pct(tot['n_hidden_joined'], tot['n_hidden']):10.1f} "
                f"{tot['n_spans_joined']:5d}/{tot['n_spans']:<6d} "
                f"{100 * np.median([x['precision_checked'] for x in r]):17.2f}"
            )
    print("\nSamples off their matched skeleton (> tol), by where they lie (all | visible only):")
    print(f"{'split':5s} {'method':18s} {'off':>6s} " + " ".join(f"{k:>17s}" for k in OFF_KINDS))
    for split in groups:
        for name in methods:
            r = pick(name, split)
            if not r:
                continue
            n_all = sum(x["n_off"] for x in r)
            cells = []
            for k in OFF_KINDS:
                a = sum(x[f"off_all_{k}"] for x in r)
                v = sum(x[f"off_seen_{k}"] for x in r)
                cells.append(f"{a:6d} {_pct(a, n_all):4.1f}% |{v:5d}")
            print(f"{split:5s} {name:18s} {n_all:6d} " + " ".join(f"{c:>17s}" for c in cells))

    print(
        "\nSkeleton pixels coverage misses (> tol from the matched prediction), by where they lie:"
    )
    print(
        f"{'split':5s} {'method':18s} {'missed':>6s} " + " ".join(f"{k:>19s}" for k in MISS_KINDS)
    )
    for split in groups:
        for name in methods:
            r = pick(name, split)
            if not r:
                continue
            n = {k: sum(x[f"missed_{k}"] for x in r) for k in MISS_KINDS}
            tot = sum(n.values())
            cells = " ".join(f"{f'{n[k]:6d} {_pct(n[k], tot):5.1f}%':>19s}" for k in MISS_KINDS)
            print(f"{split:5s} {name:18s} {tot:6d} {cells}")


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
            masks = photo.cable_masks()
            skels = [skeletonize(m) for m in masks]
            truths = [np.column_stack(np.nonzero(sk)[::-1]) for sk in skels]
            label_ids = [int(k) for k in np.unique(photo.labels) if k > 0]
            radius = float(np.median([radius_px(m, sk) for m, sk in zip(masks, skels)]))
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
                hidden = under if under else [np.zeros(len(x), bool) for x in lines]
                u = score_underpasses(
                    lines, hidden, truths, photo.labels, label_ids, s.matches, radius, args.tol
                )
                rows.append(
                    dict(
                        split=split,
                        image=photo.name,
                        method=name,
                        count_right=s.count_right,
                        coverage=s.coverage,
                        precision=s.precision,
                        wall_ms=wall,
                        cpu_ms=cpu,
                        precision_visible=vis,
                        n_pred=s.n_pred,
                        n_true=s.n_true,
                        n_off=sum(u.off_all.values()),
                        n_off_under_other=u.off_all["other_label"],
                        precision_checked=u.precision_checked,
                        n_matched=u.n_hidden + u.n_seen,
                        n_hidden=u.n_hidden,
                        n_hidden_on_other=u.n_hidden_on_other,
                        n_hidden_joined=u.n_hidden_joined,
                        n_hidden_agree=u.n_hidden_agree,
                        n_spans=u.n_spans,
                        n_spans_joined=u.n_spans_joined,
                        **{f"off_seen_{k}": v for k, v in u.off_seen.items()},
                        **{f"off_all_{k}": v for k, v in u.off_all.items()},
                        **{f"missed_{k}": v for k, v in u.missed.items()},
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
    print_tables(rows, args.splits, args.methods)
    if args.csv and rows:
        with args.csv.open("w") as fh:
            fh.write(",".join(rows[0]) + "\n")
            for r in rows:
                fh.write(",".join(str(x) for x in r.values()) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
