"""CPU time inside the perception paths, per named function (inclusive), for profiling.

Wraps each named function (``module:function`` or ``module:Class.method``) with a
``time.process_time`` accumulator (also where other perception modules imported it by
name), runs the 2-D path on mBEST photos at 480 x 640 or the 3-D pipeline on the
case studies, and prints the mean CPU ms per call of each. Run it from a tree's root
(``PYTHONPATH=.``) to profile that tree's code; compare two trees under the same load
by running them one after the other, twice.

    PYTHONPATH=. python bench/profile_stages.py 2d perception.skeleton:skeletonize \\
        perception.skeleton_graph:trace_skeleton perception.masks:process_cable_mask
"""

from __future__ import annotations

import argparse
import functools
import importlib
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ACC: dict[str, float] = {}
PERCEPTION = (
    "instances",
    "pipeline",
    "skeleton_graph",
    "skeleton",
    "masks",
    "segment_classical",
    "deprojection",
    "plane",
    "clustering",
)


def _wrap(owner: object, name: str, label: str) -> Callable:
    f = getattr(owner, name)

    @functools.wraps(f)
    def timed(*a, **k):
        c0 = time.process_time()
        try:
            return f(*a, **k)
        finally:
            ACC[label] = ACC.get(label, 0.0) + time.process_time() - c0

    is_static = isinstance(getattr(owner, "__dict__", {}).get(name), staticmethod)
    setattr(owner, name, staticmethod(timed) if is_static else timed)
    return timed


def instrument(specs: list[str]) -> None:
    mods = [importlib.import_module(f"perception.{m}") for m in PERCEPTION]
    for spec in specs:
        mod, _, fn = spec.rpartition(":")
        obj = importlib.import_module(mod)
        parts = fn.split(".")
        for p in parts[:-1]:
            obj = getattr(obj, p)
        original = getattr(obj, parts[-1])
        timed = _wrap(obj, parts[-1], parts[-1])
        if len(parts) == 1:  # rebind `from module import fn` copies
            for m in mods:
                if m.__name__ != mod and getattr(m, fn, None) is original:
                    setattr(m, fn, timed)


def workload(kind: str) -> tuple[list, Callable]:
    import cv2

    if kind == "2d":
        from app.datasets import SPLITS, find_dataset, load_mbest_photo, mbest_photos
        from perception.pipeline import centerlines_from_mask

        root = find_dataset("mbest-dlo")
        if root is None:
            raise SystemExit("mbest-dlo data set not found (set CABLETOUCH_DATASETS)")
        data = []
        for s in SPLITS:
            for f in mbest_photos(root, s)[::10]:
                p = load_mbest_photo(f)
                rgb = cv2.resize(p.rgb, (480, 640), interpolation=cv2.INTER_AREA)
                lab = cv2.resize(p.labels, (480, 640), interpolation=cv2.INTER_NEAREST)
                data.append((rgb, lab > 0))
        return data, lambda d: centerlines_from_mask(d[0], d[1], layers=True)
    from bench.bench_perception import SCENES, load_frames
    from perception.pipeline import run_visual_pipeline

    data = [f for f, _ in load_frames(list(SCENES)).values()]
    return data, lambda f: run_visual_pipeline(f.rgb, f.depth_m, f.K, f.world_T_camera)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=["2d", "3d"])
    ap.add_argument("functions", nargs="*")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sys.path.insert(0, str(Path.cwd()))
    instrument(args.functions)
    data, one = workload(args.kind)
    for d in data:  # warm-up
        one(d)
    ACC.clear()
    total = []
    for _ in range(args.repeat):
        for d in data:
            c0 = time.process_time()
            one(d)
            total.append(time.process_time() - c0)
    n = len(total)
    print(f"{n} calls: median {1e3 * np.median(total):.2f} ms CPU per call")
    for k, v in sorted(ACC.items(), key=lambda kv: -kv[1]):
        print(f"  {k:32s} {1e3 * v / n:7.2f} ms per call (mean)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
