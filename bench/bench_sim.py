"""Benchmark of the simulated cell: render time at 1280 x 720 and contact-model time.

Usage: ``python bench/bench_sim.py [--scene cs2_occluded] [--renders 15] [--contacts 5000]``.
Prints median / p90 render time (target <= 250 ms) and median contact-model
evaluation time (target <= 0.5 ms), the latter for a pad pressed on a cable,
on the bare plane, in the air, and on a crossing of the ``tangle`` scene.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from robot.sim.contact import ContactModel
from robot.sim.renderer import Renderer
from robot.sim.scene import load_scene
from robot.sim.world import World


def _pad_on_cable(world: World, press: float) -> np.ndarray:
    cable = world.cables[0]
    i = len(cable.centerline) // 2
    n = world.plane_normal
    y = cable.centerline[i + 1] - cable.centerline[i - 1]
    y -= (y @ n) * n
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = np.cross(y, n), y, n
    T[:3, 3] = cable.centerline[i] + (cable.radius - press) * n
    return T


def _time(fn, n: int) -> np.ndarray:
    out = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        fn()
        out[k] = time.perf_counter() - t0
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="cs2_occluded")
    ap.add_argument("--renders", type=int, default=15)
    ap.add_argument("--contacts", type=int, default=5000)
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    args = ap.parse_args()
    scene = load_scene(args.scene)
    world = World.from_scene(scene)
    t0 = time.perf_counter()
    renderer = Renderer(world)
    build_s = time.perf_counter() - t0
    T = scene.camera.world_T_camera
    renderer.render(T)  # warm-up
    cpu0 = time.process_time()
    render_s = _time(lambda: renderer.render(T), args.renders)
    render_cpu_s = (time.process_time() - cpu0) / args.renders
    model = ContactModel(world)
    on_cable = _pad_on_cable(world, 0.001)
    on_plane = np.eye(4)
    on_plane[:3, :3] = world.world_T_plane[:3, :3]
    on_plane[:3, 3] = world.from_plane(np.array([[0.17, 0.13, -0.001]]))[0]
    in_air = on_cable.copy()
    in_air[:3, 3] += 0.05 * world.plane_normal
    contact = {
        name: _time(lambda P=P: model.deformation(P), args.contacts)
        for name, P in (("cable", on_cable), ("plane", on_plane), ("air", in_air))
    }
    # the worst case: the pad on a crossing of the three-cable tangle
    tangle = World.from_scene(load_scene("tangle"))
    x = tangle.crossings[0]
    upper = tangle.cables[x.upper]
    on_crossing = np.eye(4)
    on_crossing[:3, 3] = upper.centerline[x.upper_sample] + (upper.radius - 0.001) * np.array(
        [0.0, 0.0, 1.0]
    )
    tangle_model = ContactModel(tangle)
    contact["crossing"] = _time(lambda: tangle_model.deformation(on_crossing), args.contacts)
    result = {
        "scene": args.scene,
        "image": [renderer.width, renderer.height],
        "renderer_build_s": round(build_s, 3),
        "render_median_ms": round(1000 * float(np.median(render_s)), 1),
        "render_p90_ms": round(1000 * float(np.percentile(render_s, 90)), 1),
        "render_min_ms": round(1000 * float(render_s.min()), 1),
        "render_cpu_ms": round(1000 * render_cpu_s, 1),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "contact_median_ms": {k: round(1000 * float(np.median(v)), 4) for k, v in contact.items()},
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"scene {args.scene}, {renderer.width} x {renderer.height}, {os.cpu_count()} CPUs, "
            f"load average {result['load_average_1min']} (other processes slow it down)"
        )
        print(f"renderer build       {result['renderer_build_s'] * 1000:.0f} ms")
        print(
            f"render median        {result['render_median_ms']:.1f} ms "
            f"(min {result['render_min_ms']:.1f}, p90 {result['render_p90_ms']:.1f} ms, "
            f"{args.renders} renders; target <= 250)"
        )
        print(
            f"render CPU time      {result['render_cpu_ms']:.1f} ms a frame, all threads "
            f"(wall time on {os.cpu_count()} idle cores >= this / {os.cpu_count()})"
        )
        for k, v in result["contact_median_ms"].items():
            print(f"contact median {k:6s} {v:.4f} ms ({args.contacts} evaluations; target <= 0.5)")
    ok = result["render_median_ms"] <= 250 and max(result["contact_median_ms"].values()) <= 0.5
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
