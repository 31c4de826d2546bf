"""Reconstruction accuracy with the calibrated configuration against the told one (issue 12).

Usage: python bench/bench_calibrated_runs.py [--seeds 0,1,2] [--scenes cs1_clear,cs2_clear]
       [--out DIR] [--no-probe]

Per seed (the simulator's true mounts are drawn from it: 1 mm / 0.3 deg off the told ones,
camera and pad), through the CLI as a person would run it:

1. ``calibrate hand-eye`` -> ``calibrate tactile --config hand_eye.yaml`` ->
   ``calibrate pad-mount --config tactile.yaml`` (each overlay extends the previous);
2. ``run --scene S`` with (a) the told configuration (today's default: the registration
   probe ``touch_registration`` corrects the camera) and (b) the calibrated one (probe on
   too, it is part of the default mode); with ``--no-probe`` also both without the probe.

Prints one JSON line per run (centreline mean error, touches), then per scene the median
over seeds of each configuration and of (b) - (a); exit 1 when a scene's median (b)
exceeds (a) (the target: at least as accurate).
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


def _cli(*args: str) -> None:
    cmd = [sys.executable, "-m", "app.cli", *args]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)}: exit {done.returncode}: {done.stderr[-400:]}")


def _run(scene: str, seed: int, config: Path | None, out: Path) -> dict:
    args = ["run", "--scene", scene, "--seed", str(seed), "--out", str(out)]
    if config is not None:
        args += ["--config", str(config)]
    _cli(*args)
    result = json.loads((out / "result.json").read_text())
    return {
        "centreline_mm": round(result["metrics"]["centerline_mean_m"] * 1e3, 3),
        "touches": result["touches"],
    }


def _calibrate(seed: int, folder: Path) -> Path:
    he, ta, pm = folder / "hand_eye.yaml", folder / "tactile.yaml", folder / "pad_mount.yaml"
    _cli("calibrate", "hand-eye", "--seed", str(seed), "--out", str(he))
    _cli("calibrate", "tactile", "--config", str(he), "--seed", str(seed), "--out", str(ta))
    _cli("calibrate", "pad-mount", "--config", str(ta), "--seed", str(seed), "--out", str(pm))
    return pm


def _no_probe(base: Path | None, path: Path) -> Path:
    extends = "default" if base is None else base.name
    path.write_text(f"extends: {extends}\nexploration:\n  disabled_ideas: [touch_registration]\n")
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--scenes", default="cs1_clear,cs2_clear")
    ap.add_argument("--out", default=None, help="keep the overlays and records here")
    ap.add_argument("--no-probe", action="store_true", help="also both without the probe")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    scenes = args.scenes.split(",")
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_calibrated_"))
    rows: list[dict] = []
    for seed in seeds:
        folder = root / f"seed{seed}"
        folder.mkdir(parents=True, exist_ok=True)
        calibrated = _calibrate(seed, folder)
        configs: dict[str, Path | None] = {"told": None, "calibrated": calibrated}
        if args.no_probe:
            configs["told_no_probe"] = _no_probe(None, folder / "told_no_probe.yaml")
            configs["calibrated_no_probe"] = _no_probe(
                calibrated, folder / "calibrated_no_probe.yaml"
            )
        for scene in scenes:
            for name, config in configs.items():
                row = {"seed": seed, "scene": scene, "config": name}
                row.update(_run(scene, seed, config, folder / f"run_{scene}_{name}"))
                rows.append(row)
                print(json.dumps({"bench": "calibrated_runs", **row}), flush=True)
    ok = True
    for scene in scenes:
        summary: dict = {"bench": "calibrated_runs", "scene": scene, "seeds": seeds}
        by = {
            name: {
                r["seed"]: r["centreline_mm"]
                for r in rows
                if r["scene"] == scene and r["config"] == name
            }
            for name in {r["config"] for r in rows}
        }
        for name, values in sorted(by.items()):
            summary[f"median_{name}_mm"] = round(statistics.median(values.values()), 3)
        diffs = [by["calibrated"][s] - by["told"][s] for s in seeds]
        summary["median_calibrated_minus_told_mm"] = round(statistics.median(diffs), 3)
        summary["target_met"] = summary["median_calibrated_mm"] <= summary["median_told_mm"]
        ok &= summary["target_met"]
        print(json.dumps(summary), flush=True)
    print(f"records and overlays: {root}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
