"""The SUNTouch driver at another revision against this checkout, side by side.

Usage: python bench/compare_tactile.py --before a6741ed [--rounds 5] [--duration 3]
       [--modes low-latency] [--pacing schedule] [--realtime] [--frame-timeout-ms MS]

Exports ``robot/`` of ``--before`` (``git archive``) to a temporary folder beside this
checkout's ``bench/bench_tactile.py`` (one harness for both sides) and runs it there and
here in turn, ``--rounds`` times each, alternating (before, after, before, ...) so that
a host loaded by other work loads both alike. Each run is a fresh process with its own
emulator child process; the driver and the emulator of a run come from the same
revision. Prints every run's figures, then
per mode the medians side by side (after / before ratios) and the 1-minute load average
over the runs. Exit status 1 when a run fails.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIELDS = (
    "rate_hz",
    "lost_polls",
    "timeouts",
    "garbage",
    "skipped_polls",
    "errors",
    "finger_limited",
    "sequence_gaps",
    "round_trip_ms_running",
    "frame_timeout_ms",
)


def export(rev: str, into: Path) -> Path:
    """``robot/`` of ``rev`` and this checkout's tactile bench under ``into``."""
    archive = into / "before.tar"
    subprocess.run(
        ["git", "-C", str(ROOT), "archive", "-o", str(archive), rev, "robot"], check=True
    )
    with tarfile.open(archive) as tar:
        tar.extractall(into / "tree", filter="data")
    (into / "tree" / "bench").mkdir()
    shutil.copy(ROOT / "bench" / "bench_tactile.py", into / "tree" / "bench")
    return into / "tree"


def bench(tree: Path, args: argparse.Namespace) -> list[dict]:
    """One bench_tactile.py run in ``tree`` (its own packages first on the path)."""
    cmd = [
        sys.executable,
        str(tree / "bench" / "bench_tactile.py"),
        "--duration",
        str(args.duration),
        "--modes",
        args.modes,
        "--pacing",
        args.pacing,
    ] + (["--realtime"] if args.realtime else [])
    if args.frame_timeout_ms is not None:
        cmd += ["--frame-timeout-ms", str(args.frame_timeout_ms)]
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=300)
    rows = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    if not rows:
        raise RuntimeError(f"bench_tactile.py in {tree} gave no figures: {out.stderr[-500:]}")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, help="git revision to compare against")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--modes", default="low-latency")
    ap.add_argument("--pacing", choices=("schedule", "on-answer"), default="schedule")
    ap.add_argument("--realtime", action="store_true")
    ap.add_argument("--frame-timeout-ms", type=float, default=None)
    args = ap.parse_args(argv)
    if args.rounds < 1 or not args.duration > 0:
        print("compare_tactile: --rounds must be >= 1 and --duration > 0", file=sys.stderr)
        return 2
    results: dict[str, list[dict]] = {"before": [], "after": []}
    loads = []
    with tempfile.TemporaryDirectory(prefix="compare-tactile-") as tmp:
        trees = {"before": export(args.before, Path(tmp)), "after": ROOT}
        for k in range(args.rounds):
            for side in ("before", "after"):
                loads.append(os.getloadavg()[0])
                for row in bench(trees[side], args):
                    results[side].append(row)
                    figures = " ".join(f"{f}={row[f]}" for f in FIELDS)
                    print(f"round {k + 1} {side:6s} {row['mode']}: {figures}", flush=True)
    print(
        f"medians over {args.rounds} rounds of {args.duration} s, pacing {args.pacing}, "
        f"before {args.before}, load average (1 min) median {np.median(loads):.2f} "
        f"(min {min(loads):.2f}, max {max(loads):.2f})"
    )
    for mode in dict.fromkeys(r["mode"] for r in results["after"]):
        for f in FIELDS:
            b = [r[f] for r in results["before"] if r["mode"] == mode]
            a = [r[f] for r in results["after"] if r["mode"] == mode]
            mb, ma = float(np.median(b)), float(np.median(a))
            ratio = f"{ma / mb:.3f}" if mb else "-"
            print(f"  {mode:12s} {f:22s} before {mb:9.3f}  after {ma:9.3f}  after/before {ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
