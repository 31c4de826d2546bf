"""CPU time of the perception paths, this tree against a baseline commit, in one run.

The baseline commit is checked out in a ``git worktree`` under /tmp (made once).
Two worker processes, one per tree, each importing its own tree's code, get the
same inputs in turn (the order alternating), so both see the same machine load.
Each worker measures CPU time (``time.process_time``: this process, all its
threads) of the whole call and of each pipeline stage (the pipeline's own stage
timer, read in CPU time; a stage run inside another counts once, as its own), and
a digest of the outputs: the two trees must give the same digest on every input
(bit-identical outputs), or the run says where not.

    python bench/compare_speed.py --baseline a6741ed [--photos 30] [--repeat 3]
        [--size 480x640] [--scenes cs1_clear ...] [--no-3d] [--no-2d]

2-D: :func:`perception.pipeline.centerlines_from_mask` (``default``, with layers) on
mBEST photos (every k-th of each split, resized to ``--size``), the benchmark of
``bench_real_images.py --size 480x640``. 3-D: :func:`perception.pipeline.run_visual_pipeline`
(classical segmentation, ``default``) on the simulated case studies at 1280 x 720, as
``bench_perception.py`` runs it. Medians over inputs x repeats.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("cs1_clear", "cs2_clear", "cs1_occluded", "cs2_occluded")


# ---------------------------------------------------------------- worker side
def _digest(arrays: list[np.ndarray]) -> str:
    h = hashlib.sha1()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _worker() -> int:
    import cv2

    from app.datasets import LabelledPhoto, load_mbest_photo
    from perception import pipeline

    cpu: dict[str, float] = {}

    @contextmanager
    def stage(self, name):  # the pipeline's stage timer, in CPU time
        c0 = time.process_time()
        try:
            yield
        finally:
            cpu[name] = cpu.get(name, 0.0) + 1e3 * (time.process_time() - c0)

    # a tree whose timer has a clock (stages nested in others counted once) reads it in
    # CPU time; an older tree's timer is replaced by the same timer in CPU time
    own_clock = hasattr(pipeline._Timer, "clock")
    if own_clock:
        pipeline._Timer.clock = staticmethod(time.process_time)
    else:
        pipeline._Timer.stage = stage
    photos: dict[str, LabelledPhoto] = {}
    frames: dict[str, object] = {}
    for line in sys.stdin:
        job = json.loads(line)
        cpu.clear()
        if job["kind"] == "2d":
            key = f"{job['file']}@{job['size']}"
            if key not in photos:
                p = load_mbest_photo(Path(job["file"]))
                w, h = (int(x) for x in job["size"].split("x"))
                photos[key] = LabelledPhoto(
                    p.name,
                    cv2.resize(p.rgb, (w, h), interpolation=cv2.INTER_AREA),
                    cv2.resize(p.labels, (w, h), interpolation=cv2.INTER_NEAREST),
                )
            ph = photos[key]
            mask = ph.union_mask
            c0 = time.process_time()
            res = pipeline.centerlines_from_mask(ph.rgb, mask, layers=True)
            total = 1e3 * (time.process_time() - c0)
            lines = res.centerlines_px
            out = lines + [res.under_px(i) for i in range(len(lines))]
        else:
            if job["scene"] not in frames:
                from robot.sim.renderer import Renderer
                from robot.sim.scene import load_scene
                from robot.sim.world import World

                scene = load_scene(job["scene"])
                pose = scene.camera.world_T_camera
                pose = pose() if callable(pose) else pose
                frames[job["scene"]] = Renderer(World.from_scene(scene)).render(pose)
            f = frames[job["scene"]]
            c0 = time.process_time()
            res = pipeline.run_visual_pipeline(f.rgb, f.depth_m, f.K, f.world_T_camera)
            total = 1e3 * (time.process_time() - c0)
            out = [res.cable_mask] + [c.points for c in res.cables]
            out += [c.spline.samples for c in res.cables if c.spline is not None]
        stages = dict(res.timings_ms) if own_clock else dict(cpu)
        print(json.dumps({"total": total, "stages": stages, "digest": _digest(out)}), flush=True)
    return 0


# ---------------------------------------------------------------- driver side
def _baseline_tree(commit: str) -> Path:
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short=10", commit],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    tree = Path(f"/tmp/cabletouch-base-{sha}")
    if not tree.exists():
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), sha],
            check=True,
            capture_output=True,
        )
    return tree


def _start(tree: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(tree))
    return subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--worker"],
        cwd=tree,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )


def _ask(proc: subprocess.Popen, job: dict) -> dict:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(json.dumps(job) + "\n")
    proc.stdin.flush()
    reply = proc.stdout.readline()
    if not reply:
        raise SystemExit(f"worker failed on {job}")
    return json.loads(reply)


def _table(title: str, runs: dict[str, list[dict]]) -> None:
    base, new = runs["baseline"], runs["this tree"]
    stages = list(dict.fromkeys(k for r in base + new for k in r["stages"]))
    print(f"\n{title}: CPU ms, median over {len(base)} calls")
    print(f"  {'stage':22s} {'baseline':>9s} {'this tree':>9s} {'ratio':>6s}")
    for k in [*stages, "whole call"]:

        def med(rows: list[dict], key: str = k) -> float:
            vals = [r["total"] if key == "whole call" else r["stages"].get(key, 0.0) for r in rows]
            return float(np.median(vals))

        b, n = med(base), med(new)
        ratio = f"{b / n:5.2f}x" if n > 0 else "   - "
        print(f"  {k:22s} {b:9.2f} {n:9.2f} {ratio:>6s}")
    same = sum(a["digest"] == b["digest"] for a, b in zip(base, new, strict=True))
    print(f"  outputs identical on {same} of {len(base)} calls")


def _jobs(args: argparse.Namespace) -> list[tuple[str, dict]] | None:
    """The inputs: (kind, job) for the workers; None when the photos are missing."""
    sys.path.insert(0, str(ROOT))
    from app.datasets import SPLITS, find_dataset, mbest_photos

    jobs: list[tuple[str, dict]] = []
    if not args.no_2d:
        root = find_dataset("mbest-dlo")
        if root is None:
            return None
        per = max(1, args.photos // len(SPLITS))
        for split in SPLITS:
            files = mbest_photos(root, split)
            for f in files[:: max(1, len(files) // per)][:per]:
                jobs.append(("2d", {"kind": "2d", "file": str(f), "size": args.size}))
    if not args.no_3d:
        jobs += [("3d", {"kind": "3d", "scene": s}) for s in args.scenes]
    return jobs


def main() -> int:
    if "--worker" in sys.argv:
        sys.path.insert(0, os.getcwd())
        return _worker()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="commit to compare with")
    ap.add_argument("--photos", type=int, default=30, help="2-D: about this many photos")
    ap.add_argument("--size", default="480x640", help="2-D: photos resized to WxH")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scenes", nargs="*", default=list(SCENES))
    ap.add_argument("--no-2d", action="store_true")
    ap.add_argument("--no-3d", action="store_true")
    args = ap.parse_args()
    jobs = _jobs(args)
    if jobs is None:
        print("mbest-dlo data set not found (set CABLETOUCH_DATASETS)", file=sys.stderr)
        return 2
    procs = {"baseline": _start(_baseline_tree(args.baseline)), "this tree": _start(ROOT)}
    runs: dict[str, dict[str, list[dict]]] = {}
    try:
        for _kind, job in jobs:  # warm-up (imports, first calls, renders), not counted
            for p in procs.values():
                _ask(p, job)
        for rep in range(args.repeat):
            for kind, job in jobs:
                order = list(procs) if rep % 2 == 0 else list(procs)[::-1]
                for name in order:
                    r = _ask(procs[name], job)
                    runs.setdefault(kind, {"baseline": [], "this tree": []})[name].append(r)
    finally:
        for p in procs.values():
            if p.stdin:
                p.stdin.close()
            p.wait(timeout=60)
    print(
        f"baseline {args.baseline} vs this tree; load average "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores"
    )
    if "2d" in runs:
        _table(f"2-D mask -> ordered centrelines, mBEST photos at {args.size}", runs["2d"])
    if "3d" in runs:
        _table("3-D whole classical pipeline, 1280 x 720 case studies", runs["3d"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
