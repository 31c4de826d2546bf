"""Store or compare the outputs of a fixed set of simulated runs (speed work must not move them).

    python bench/check_sim_identical.py --store /tmp/sim-baseline     # on the untouched tree
    python bench/check_sim_identical.py --compare /tmp/sim-baseline   # after each change

Each case is one in-process ``run_reconstruction``: cs1_occluded and cs2_clear in
default mode, cs1_occluded in paper mode and two random scenes
(``app.bench.write_random_scene``). ``touches.jsonl`` must be byte-identical and
``result.json`` equal except for its wall time; any difference is printed and
the exit status is 1. The CPU time (``time.process_time``) of each run is printed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: (name, scene, mode); a scene "random:N" is app.bench.write_random_scene(N)
CASES = (
    ("cs1_default", "cs1_occluded", "default"),
    ("cs2_default", "cs2_clear", "default"),
    ("cs1_paper", "cs1_occluded", "paper"),
    ("random1003", "random:1003", "default"),
    ("random1007", "random:1007", "default"),
)

#: result.json fields that are measured, not computed
VOLATILE = ("wall_time_s",)
NEWLINE = b"\n"


def _scene(scene: str, tmp: Path) -> str:
    if scene.startswith("random:"):
        from app.bench import write_random_scene

        return str(write_random_scene(int(scene.split(":")[1]), tmp))
    return scene


def run_case(scene: str, mode: str, out: Path, figures: bool = True) -> float:
    """Run one case into ``out``; return its CPU seconds."""
    import py_trees

    from app.runner import RunOptions, run_reconstruction

    py_trees.blackboard.Blackboard.clear()
    fields = {"figures": figures} if not figures else {}
    t0 = time.process_time()
    run_reconstruction(RunOptions(scene=scene, mode=mode, out_dir=out, **fields))
    return time.process_time() - t0


def _strip(result: dict) -> dict:
    return {k: v for k, v in result.items() if k not in VOLATILE}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--store", type=Path, help="write the outputs here")
    g.add_argument("--compare", type=Path, help="compare against outputs stored here")
    ap.add_argument("--only", nargs="*", default=None, help="case names to run")
    args = ap.parse_args(argv)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for name, scene, mode in CASES:
            if args.only and name not in args.only:
                continue
            out = tmp / name
            cpu = run_case(_scene(scene, tmp), mode, out)
            touches = (out / "touches.jsonl").read_bytes()
            result = json.loads((out / "result.json").read_text())
            if args.store:
                dest = args.store / name
                dest.mkdir(parents=True, exist_ok=True)
                (dest / "touches.jsonl").write_bytes(touches)
                (dest / "result.json").write_text(json.dumps(result, indent=1, sort_keys=True))
                print(f"{name}: stored, cpu {cpu:.2f} s, {touches.count(NEWLINE)} touches")
                continue
            ref = args.compare / name
            same_t = touches == (ref / "touches.jsonl").read_bytes()
            ref_result = json.loads((ref / "result.json").read_text())
            same_r = _strip(result) == _strip(ref_result)
            print(
                f"{name}: touches {'identical' if same_t else 'DIFFER'}, "
                f"result {'equal' if same_r else 'DIFFERS'}, cpu {cpu:.2f} s"
            )
            if not same_r:
                for k in sorted(set(result) | set(ref_result)):
                    if k not in VOLATILE and result.get(k) != ref_result.get(k):
                        print(f"  result[{k!r}]: {str(ref_result.get(k))[:200]}")
                        print(f"         now: {str(result.get(k))[:200]}")
            if not (same_t and same_r):
                bad += 1
                keep = Path(tempfile.mkdtemp(prefix=f"sim-diff-{name}-"))
                shutil.copytree(out, keep, dirs_exist_ok=True)
                print(f"  record kept at {keep}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
