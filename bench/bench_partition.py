"""Benchmark of the 3-D partition of the default mode: colour clusters against topology.

Vision only (no touch): each scene is rendered once at the camera's home pose and the
default-mode pipeline runs with ``partition="colour"`` (HDBSCAN colour clusters, blended
seams given back, crossing-aware tracing) and ``partition="topology"`` (instances on the
skeleton of all cable pixels) side by side. Per scene and partition: curves found / true,
topology right, completeness, centreline mean; then the medians (topology and count: share
right; vision alone cannot place an end hidden under an occluder, so the count of curves is
shown beside topology, which also asks for both ends within tolerance) and
the pipeline's median time. The full runs (with touch) are ``cabletouch bench``.

    .venv/bin/python bench/bench_partition.py [--scenes tangle twins ...] [--random 10]
        [--seed 1000] [--partitions colour topology]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from perception.metrics import evaluate_reconstruction
from perception.pipeline import VisualParams, run_visual_pipeline

SCENES = ("cs1_clear", "cs1_occluded", "cs2_clear", "cs2_occluded", "tangle", "twins")
PARTITIONS = ("colour", "topology")


def _render(scene):
    from robot.sim.ground_truth import compute_ground_truth
    from robot.sim.renderer import Renderer
    from robot.sim.world import World

    renderer = Renderer(World.from_scene(scene))
    pose = scene.camera.world_T_camera
    pose = pose() if callable(pose) else pose
    return renderer.render(pose), compute_ground_truth(renderer, pose)


def _scenes(names: list[str], n_random: int, seed: int) -> list[tuple[str, object]]:
    from robot.sim.random_scene import generate
    from robot.sim.scene import load_scene

    out = [(name, load_scene(name)) for name in names]
    return out + [(f"random_{s}", generate(s)) for s in range(seed, seed + n_random)]


def _score(frame, truth, partition: str) -> dict:
    t0 = time.perf_counter()
    res = run_visual_pipeline(
        frame.rgb,
        frame.depth_m,
        frame.K,
        frame.world_T_camera,
        VisualParams(mode="default", partition=partition),
    )
    ms = 1e3 * (time.perf_counter() - t0)
    m = evaluate_reconstruction(
        [c.spline.samples for c in res.cables if c.spline is not None],
        [c.centerline for c in truth.cables],
        [c.hidden for c in truth.cables],
        [c.endpoints for c in truth.cables],
    )
    return {
        "curves": len(res.cables),
        "true": len(truth.cables),
        "topology_ok": bool(m["topology_ok"]),
        "count_ok": len(res.cables) == len(truth.cables),
        "completeness": float(m["completeness"]),
        "centreline_mm": 1e3 * float(m["centerline_mean_m"]),
        "ms": ms,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=list(SCENES))
    ap.add_argument("--random", type=int, default=10, help="seeded random scenes (default 10)")
    ap.add_argument("--seed", type=int, default=1000, help="first random seed (default 1000)")
    ap.add_argument("--partitions", nargs="+", choices=PARTITIONS, default=list(PARTITIONS))
    args = ap.parse_args()
    parts = tuple(args.partitions)
    rows: dict[str, list[dict]] = {p: [] for p in parts}
    print("| scene | " + " | ".join(f"{p}: curves/true, topology, compl, cl mm" for p in parts))
    print("|---|" + "---|" * len(parts))
    for name, scene in _scenes(args.scenes, args.random, args.seed):
        frame, truth = _render(scene)
        cells = []
        for p in parts:
            r = _score(frame, truth, p)
            rows[p].append(r)
            ok = "ok" if r["topology_ok"] else "wrong"
            cells.append(
                f"{r['curves']}/{r['true']}, {ok}, {100 * r['completeness']:.1f} %, "
                f"{r['centreline_mm']:.2f}"
            )
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    print(
        "\n| partition | scenes | topology right | count right | completeness (median) | "
        "centreline mean (median) [mm] | time (median) [ms] |"
    )
    print("|---|---|---|---|---|---|---|")
    for p in parts:
        rs = rows[p]
        print(
            f"| {p} | {len(rs)} | {100 * np.mean([r['topology_ok'] for r in rs]):.0f} % | "
            f"{100 * np.mean([r['count_ok'] for r in rs]):.0f} % | "
            f"{100 * np.median([r['completeness'] for r in rs]):.1f} % | "
            f"{np.median([r['centreline_mm'] for r in rs]):.2f} | "
            f"{np.median([r['ms'] for r in rs]):.0f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
