"""CPU time of a simulated run, this tree against a baseline checkout, side by side.

    git worktree add --detach /tmp/base <commit>
    python bench/compare_sim_cpu.py --baseline /tmp/base --repeats 3

Each measurement is a fresh interpreter (``python -c``, the tree's root first
on ``sys.path``) that imports the runner and calls ``run_reconstruction`` once
in process; trees and scenes are interleaved within each repeat, so a load
that changes during the script hits both alike. CPU time is
``time.process_time()``; the components are the time inside (inclusive, so
IK tracking is also inside line planning):

* ``import``   importing ``app.runner``, ``app.cell`` and ``trees.builder``;
* ``run``      the whole ``run_reconstruction`` call;
* ``lines``    ``TrajectoryPlanner.line`` and ``stop_along`` (line planning);
* ``track``    ``SIA5F.track`` (control-cycle IK along the lines);
* ``tactile``  ``SimTactileSensor._sample`` (pad pose, contact model, volts);
* ``report``   ``app.runner._write_report`` (report.html, figures unless off).

This tree is measured with figures (``cabletouch run``) and without
(``--no-figures``, what sweeps and the bench run). Medians are printed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WORKER = r"""
import json, sys, tempfile, time
from pathlib import Path
root, scene, figures = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
sys.path.insert(0, root)
spent = {}
def timed(owner, name, key):
    inner = getattr(owner, name)
    def wrapper(*a, **k):
        t0 = time.process_time()
        try:
            return inner(*a, **k)
        finally:
            spent[key] = spent.get(key, 0.0) + time.process_time() - t0
    setattr(owner, name, wrapper)
t0 = time.process_time()
import py_trees
import app.runner as runner
import app.cell, trees.builder
spent["import"] = time.process_time() - t0
from robot.kinematics import SIA5F
from robot.sim.tactile import SimTactileSensor
from robot.trajectory import TrajectoryPlanner
timed(SIA5F, "track", "track")
timed(SimTactileSensor, "_sample", "tactile")
timed(TrajectoryPlanner, "line", "lines")
timed(TrajectoryPlanner, "stop_along", "lines")
timed(runner, "_write_report", "report")
tmp = Path(tempfile.mkdtemp())
if scene.startswith("random:"):
    from app.bench import write_random_scene
    scene = str(write_random_scene(int(scene.split(":")[1]), tmp))
extra = {} if figures else {"figures": False}
t0 = time.process_time()
out = runner.run_reconstruction(runner.RunOptions(scene=scene, out_dir=tmp / "run", **extra))
spent["run"] = time.process_time() - t0
spent["touches"] = (out.result or {}).get("touches")
print(json.dumps(spent))
"""

COMPONENTS = ("import", "run", "lines", "track", "tactile", "report")


def measure(root: Path, scene: str, figures: bool) -> dict:
    with tempfile.TemporaryDirectory() as cwd:
        done = subprocess.run(
            [sys.executable, "-c", WORKER, str(root), scene, "1" if figures else "0"],
            capture_output=True,
            text=True,
            cwd=cwd,
            check=True,
        )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True, help="checkout of the baseline")
    ap.add_argument("--scenes", nargs="+", default=["cs1_occluded", "random:1003"])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    arms = (("baseline", args.baseline, True), ("this", ROOT, True), ("this-nofig", ROOT, False))
    rows: dict[tuple[str, str], list[dict]] = {}
    for r in range(args.repeats):
        for scene in args.scenes:
            for name, root, figures in arms:
                m = measure(root, scene, figures)
                rows.setdefault((scene, name), []).append(m)
                print(f"# repeat {r + 1} {scene} {name}: {json.dumps(m)}", flush=True)
    print()
    print("| scene | tree | " + " | ".join(f"{c} s" for c in COMPONENTS) + " | touches |")
    print("|---" * (len(COMPONENTS) + 3) + "|")
    for scene in args.scenes:
        base_run = statistics.median(m["run"] for m in rows[(scene, "baseline")])
        for name, _, _ in arms:
            ms = rows[(scene, name)]
            cells = [f"{statistics.median(m.get(c, 0.0) for m in ms):.2f}" for c in COMPONENTS]
            run = statistics.median(m["run"] for m in ms)
            ratio = "" if name == "baseline" else f" ({base_run / run:.2f}x)"
            cells[1] += ratio
            print(f"| {scene} | {name} | " + " | ".join(cells) + f" | {ms[0]['touches']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
