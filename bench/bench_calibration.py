"""Accuracy of the calibration procedures on the simulated cell, against its true calibration.

Usage: python bench/bench_calibration.py [--seeds 10] [--poses 12]
       [--only hand-eye,tactile,pad-mount]

hand-eye: for each seed the simulated cell (scene ``calibration_board``, the shipped
configuration: told mount 1 mm / 0.3 deg off the truth) runs
:func:`app.hand_eye_calibration.calibrate_hand_eye`; the error of each closed form
(TSAI, PARK, DANIILIDIS, from the same views) and of the refined answer against
the simulator's true flange -> camera. Prints one JSON line per seed, then the medians.
Target (issue 12): median over 10 seeds within 0.3 mm and 0.1 deg; exit 1 when missed.

tactile: per seed, :func:`app.tactile_calibration.calibrate_tactile` on the support; the
largest and median relative error of the per-taxel gains against the contact model's
true ones. Target: every gain within 2 %.

pad-mount: per seed, :func:`app.pad_mount_calibration.calibrate_pad_mount` twice: with
the camera told as the simulator's truth (the procedure alone; ``calibrate hand-eye`` gets
within 0.05 mm of it) and with the shipped, uncalibrated camera (x, y come from the
touches, only the height from the camera's plane). The error of the mount's translation
against the true one, in the pad frame. Target: within 0.3 mm (median and worst).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's packages, not an installed copy


def _hand_eye(seed: int, poses: int) -> dict:
    from app.cell import build_sim_cell
    from app.config import load_config
    from app.hand_eye_calibration import calibrate_hand_eye
    from perception.hand_eye import CharucoTarget, solve_hand_eye
    from robot.sim.calibration_error import transform_error

    cfg = load_config()
    cell = build_sim_cell(cfg, "calibration_board", seed)
    cell.connect()
    b = cell.world.scene.board
    target = CharucoTarget(b.squares_x, b.squares_y, b.square_m, b.marker_m, b.dictionary)
    t0 = time.perf_counter()
    run = calibrate_hand_eye(cell, target, poses, seed)
    wall = time.perf_counter() - t0
    cell.close()
    truth = cell.arm.tool_frames_true["camera"]
    K = cell.camera.K
    row: dict = {"seed": seed, "views": len(run.views), "wall_s": round(wall, 2)}
    told = transform_error(truth, cfg.calibration.flange_T_camera.matrix())
    row["told"] = [round(told[0] * 1e3, 4), round(math.degrees(told[1]), 4)]
    for m in ("TSAI", "PARK", "DANIILIDIS"):
        X = solve_hand_eye(run.base_T_flange, run.views, K, (m,), refine=False).flange_T_camera
        e = transform_error(truth, X)
        row[m] = [round(e[0] * 1e3, 4), round(math.degrees(e[1]), 4)]
    e = transform_error(truth, run.result.flange_T_camera)
    row["refined"] = [round(e[0] * 1e3, 4), round(math.degrees(e[1]), 4)]
    return row


def _tactile(seed: int) -> dict:
    from app.tactile_calibration import bench_row

    return bench_row(seed)


def _pad_mount(seed: int) -> dict:
    from app.cell import build_sim_cell
    from app.config import load_config, validate_config
    from app.hand_eye_calibration import pose_entry
    from app.pad_mount_calibration import PegSize, calibrate_pad_mount

    told_cfg = load_config()
    probe = build_sim_cell(told_cfg, "calibration_board", seed)
    data = told_cfg.model_dump()
    data["sim"]["nominal_calibration"] = told_cfg.calibration.model_dump()  # the same truth
    data["calibration"]["flange_T_camera"] = pose_entry(probe.arm.tool_frames_true["camera"])
    row: dict = {"seed": seed}
    for name, cfg in (("true_camera", validate_config(data)), ("told_camera", told_cfg)):
        cell = build_sim_cell(cfg, "calibration_board", seed)
        cell.connect()
        peg = cell.world.scene.peg
        t0 = time.perf_counter()
        try:
            run = calibrate_pad_mount(
                cell, PegSize((2 * peg.radius, 2 * peg.radius), peg.height), cfg.tactile.pitch_m
            )
        finally:
            cell.close()
        true = cell.arm.tool_frames_true["pad"]
        told = cell.kinematics.tool_frames["pad"]
        err = told[:3, :3].T @ (run.flange_T_pad[:3, 3] - true[:3, 3]) * 1e3
        row[name] = {
            "xyz_mm": [round(float(v), 4) for v in err],
            "norm_mm": round(float(np.linalg.norm(err)), 4),
            "in_plane_mm": round(float(np.linalg.norm(err[:2])), 4),
            "residual_mm": round(run.fit.rms_m * 1e3, 4),
            "wall_s": round(time.perf_counter() - t0, 2),
        }
        row["told_mm"] = round(float(np.linalg.norm(true[:3, 3] - told[:3, 3]) * 1e3), 4)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--poses", type=int, default=12)
    ap.add_argument("--only", default="hand-eye,tactile,pad-mount")
    args = ap.parse_args()
    only = set(args.only.split(","))
    ok = True
    if "hand-eye" in only:
        rows = []
        for seed in range(args.seeds):
            rows.append(_hand_eye(seed, args.poses))
            print(json.dumps({"bench": "hand-eye", **rows[-1]}), flush=True)
        summary: dict = {"bench": "hand-eye", "seeds": args.seeds, "poses": args.poses}
        for key in ("told", "TSAI", "PARK", "DANIILIDIS", "refined"):
            summary[f"median_{key}_mm"] = round(statistics.median(r[key][0] for r in rows), 4)
            summary[f"median_{key}_deg"] = round(statistics.median(r[key][1] for r in rows), 4)
        summary["median_wall_s"] = round(statistics.median(r["wall_s"] for r in rows), 2)
        summary["target_met"] = (
            summary["median_refined_mm"] < 0.3 and summary["median_refined_deg"] < 0.1
        )
        ok &= summary["target_met"]
        print(json.dumps(summary), flush=True)
    if "tactile" in only:
        rows = [_tactile(seed) for seed in range(args.seeds)]
        for r in rows:
            print(json.dumps({"bench": "tactile", **r}), flush=True)
        summary = {
            "bench": "tactile",
            "seeds": args.seeds,
            "median_max_gain_error_pct": round(
                statistics.median(r["max_gain_error_pct"] for r in rows), 3
            ),
            "worst_max_gain_error_pct": round(max(r["max_gain_error_pct"] for r in rows), 3),
            "median_told_max_gain_error_pct": round(
                statistics.median(r["told_max_gain_error_pct"] for r in rows), 3
            ),
        }
        summary["target_met"] = summary["worst_max_gain_error_pct"] < 2.0
        ok &= summary["target_met"]
        print(json.dumps(summary), flush=True)
    if "pad-mount" in only:
        rows = []
        for seed in range(args.seeds):
            rows.append(_pad_mount(seed))
            print(json.dumps({"bench": "pad-mount", **rows[-1]}), flush=True)
        summary = {"bench": "pad-mount", "seeds": args.seeds}
        for name in ("true_camera", "told_camera"):
            for key in ("norm_mm", "in_plane_mm"):
                vals = [r[name][key] for r in rows]
                summary[f"median_{name}_{key}"] = round(statistics.median(vals), 4)
                summary[f"worst_{name}_{key}"] = round(max(vals), 4)
        summary["median_wall_s"] = round(
            statistics.median(r["true_camera"]["wall_s"] for r in rows), 2
        )
        summary["target_met"] = summary["worst_true_camera_norm_mm"] < 0.3
        ok &= summary["target_met"]
        print(json.dumps(summary), flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main())
