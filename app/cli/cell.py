"""``cabletouch cell check``: the preflight of a cell, one device after the other."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cell", help="check the devices of a cell")
    csub = p.add_subparsers(dest="cell_cmd", required=True)
    check = csub.add_parser(
        "check", help="measure camera, pad, controller and home pose; exit 1 naming failures"
    )
    check.add_argument(
        "--config",
        type=Path,
        default=None,
        help="cell configuration YAML (default: config/cell.sim.yaml)",
    )
    check.add_argument(
        "--scene", default="cs1_occluded", help="scene of a simulated cell (default: cs1_occluded)"
    )
    check.add_argument("--seed", type=int, default=None, help="seed of a simulated cell")
    check.add_argument("--json", action="store_true", help="print the results as JSON")
    check.set_defaults(func=_check)


def _print(res, as_json: bool) -> None:
    if as_json:
        return
    verdict = "ok" if res.ok else "FAILED"
    print(f"{res.device:<11} {verdict}", flush=True)
    for key, value in res.measured.items():
        print(f"    {key}: {value}")
    if res.note:
        print(f"    note: {res.note}")
    for problem in res.problems:
        print(f"    problem: {problem}")


def _check(args: argparse.Namespace) -> int:
    from app.cell import build_real_cell, build_sim_cell
    from app.cell_check import CheckResult, run_checks
    from app.config import load_config

    cfg = load_config(args.config)
    if cfg.camera.backend == "sim":
        from robot.sim.scene import load_scene

        load_scene(args.scene)  # a bad scene is bad input (exit 2)
        seed = cfg.sim.seed if args.seed is None else args.seed
        cell = build_sim_cell(cfg, args.scene, seed)
    else:
        cell = build_real_cell(cfg)
    results: list[CheckResult] = []
    try:
        for name, dev in (("controller", cell.arm), ("camera", cell.camera), ("pad", cell.tactile)):
            try:
                dev.connect()
            except Exception as err:
                res = CheckResult(name, problems=[f"cannot connect: {type(err).__name__}: {err}"])
                results.append(res)
                _print(res, args.json)
        if not results:
            results = run_checks(cell, cfg, on_result=lambda r: _print(r, args.json))
    finally:
        cell.close()
    failed = [r.device for r in results if not r.ok]
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "device": r.device,
                        "ok": r.ok,
                        "measured": r.measured,
                        "problems": r.problems,
                        "note": r.note,
                    }
                    for r in results
                ],
                indent=1,
            )
        )
    if failed:
        print(f"cabletouch: cell check failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    print("cell check: all devices pass")
    return 0
