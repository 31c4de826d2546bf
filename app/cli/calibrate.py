"""``cabletouch calibrate hand-eye|tactile|pad-mount``: calibrate, write a configuration overlay.

* ``calibrate hand-eye [--config FILE] [--scene S] [--poses N] [--seed K] [--board ...]
  [--out OVERLAY.yaml]`` — views of a ChArUco board on the support from N arm poses
  (:mod:`app.hand_eye_calibration`), ``cv2.calibrateHandEye``; prints the residuals of
  every method and writes ``calibration.flange_T_camera``.
* ``calibrate tactile [--config FILE] [--scene S] [--depths ...] [--seed K] [--out ...]``
  — presses on the flat support at known depths (:mod:`app.tactile_calibration`); writes
  ``calibration.tactile`` (per-taxel gain and offset).
* ``calibrate pad-mount [--config FILE] [--scene S] [--peg DIAMETER_M HEIGHT_M] [--seed K]
  [--out ...]`` — presses on the support (height) and on a peg at several yaws (x, y)
  (:mod:`app.pad_mount_calibration`); writes ``calibration.flange_T_pad``. Run it with
  ``--config`` set to the tactile overlay: it relies on the calibrated camera and pad.

The overlay is a configuration file ``extends:`` the one given with ``--config`` (see
:func:`app.config.load_config`): run with ``cabletouch run --config OVERLAY.yaml``. On the
simulated cell (``camera.backend: sim``) the scene defaults to ``calibration_board``; on
the real cell the board is described by ``--board``.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from app.errors import JobFailed, UsageError

if TYPE_CHECKING:  # the configuration (pydantic) loads when a calibration runs
    from app.cell import Cell
    from app.config import CellConfig
    from perception.hand_eye import CharucoTarget


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 3 <= n <= 100:
        raise argparse.ArgumentTypeError(f"must be within [3, 100], got {n}")
    return n


def _open_cell(cfg: CellConfig, scene: str, seed: int) -> Cell:
    from app.cell import build_real_cell, build_sim_cell

    if cfg.camera.backend == "sim":
        from robot.sim.scene import load_scene

        load_scene(scene)  # a bad scene is bad input: refuse it before anything starts
        return build_sim_cell(cfg, scene, seed)
    return build_real_cell(cfg)


def write_overlay(
    out: Path, config_path: str | None, calibration: dict[str, Any], comment: str
) -> None:
    """An overlay extending ``config_path`` with ``calibration`` only; checked by loading it."""
    from app.config import load_config

    if config_path is None:
        base = "default"
    else:
        base = os.path.relpath(Path(config_path).resolve(), out.resolve().parent)
    text = "".join(f"# {line}\n" for line in comment.splitlines())
    text += yaml.safe_dump(
        {"extends": base, "calibration": calibration}, sort_keys=False, default_flow_style=None
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        load_config(tmp)  # what is written must load and validate like any configuration
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)


def check_out(out: str) -> None:
    """Refuse an ``--out`` that cannot take the overlay before calibrating (minutes on a cell)."""
    path = Path(out)
    if path.is_dir():
        raise UsageError(f"--out {out} is a folder: give the overlay's file name")
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise UsageError(f"--out {out}: {parent} is not a writable folder")


def _seed(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= n < 2**32:
        raise argparse.ArgumentTypeError(f"must be within [0, 2**32), got {n}")
    return n


def _target(args: argparse.Namespace, cell: Cell) -> CharucoTarget:
    from perception.hand_eye import CharucoTarget, HandEyeError

    if args.board is not None:
        sx, sy, sq, mk, dic = args.board
        try:
            target = CharucoTarget(int(sx), int(sy), float(sq), float(mk), dic)
            target.board()
        except (ValueError, HandEyeError) as err:
            raise UsageError(f"--board: {err}") from None
        return target
    spec = cell.world.scene.board if cell.world is not None else None
    if spec is None:
        raise UsageError(
            "no calibration board: the scene has no 'board' key and no --board was given"
        )
    return CharucoTarget(
        spec.squares_x, spec.squares_y, spec.square_m, spec.marker_m, spec.dictionary
    )


def _hand_eye(args: argparse.Namespace) -> int:
    from app.config import load_config
    from app.hand_eye_calibration import CalibrationFailed, calibrate_hand_eye, pose_entry
    from perception.hand_eye import HandEyeError

    check_out(args.out)
    cfg = load_config(args.config)
    cell = _open_cell(cfg, args.scene, args.seed)
    try:
        cell.connect()
        target = _target(args, cell)
        run = calibrate_hand_eye(cell, target, args.poses, args.seed)
    except (CalibrationFailed, HandEyeError) as err:
        raise JobFailed(f"hand-eye calibration: {err}") from None
    finally:
        cell.close()
    res = run.result
    print(
        f"hand-eye: {len(run.views)} views ({len(run.skipped)} candidate poses skipped), "
        f"{sum(len(v.corner_ids) for v in run.views)} corners"
    )
    print(f"{'method':<12} {'t RMS mm':>9} {'t max mm':>9} {'R RMS deg':>10} {'R max deg':>10}")
    for name, r in res.residuals.items():
        print(
            f"{name:<12} {r['translation_rms_m'] * 1e3:9.3f} {r['translation_max_m'] * 1e3:9.3f}"
            f" {math.degrees(r['rotation_rms_rad']):10.4f}"
            f" {math.degrees(r['rotation_max_rad']):10.4f}"
        )
    print(f"chosen: {res.method}; corner reprojection {res.reprojection_px:.3f} px RMS")
    entry = pose_entry(res.flange_T_camera)
    told = cfg.calibration.flange_T_camera.matrix()
    d = np.linalg.inv(told) @ res.flange_T_camera
    angle = math.degrees(float(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1))))
    print(
        f"flange_T_camera: xyz {entry['xyz']} m, rpy {entry['rpy_deg']} deg "
        f"({np.linalg.norm(d[:3, 3]) * 1e3:.3f} mm, {angle:.3f} deg from the configured one)"
    )
    if cell.simulated:
        from robot.sim.calibration_error import transform_error

        dt, dr = transform_error(cell.arm.tool_frames_true["camera"], res.flange_T_camera)
        print(f"simulator's truth: {dt * 1e3:.3f} mm, {math.degrees(dr):.4f} deg off")
    final = res.residuals[next(reversed(res.residuals))]
    comment = (
        f"cabletouch calibrate hand-eye: {len(run.views)} views, {res.method}, "
        f"board residual {final['translation_rms_m'] * 1e3:.3f} mm RMS"
    )
    write_overlay(Path(args.out), args.config, {"flange_T_camera": entry}, comment)
    print(f"wrote {args.out}")
    return 0


def _depths(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) * 1e-3 for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not comma-separated millimetres: {text!r}") from None
    if len(values) < 5 or not all(math.isfinite(v) and -2e-3 <= v <= 2.5e-3 for v in values):
        raise argparse.ArgumentTypeError("give at least 5 depths, each within [-2, 2.5] mm")
    return values


def _tactile(args: argparse.Namespace) -> int:
    from app.config import load_config
    from app.hand_eye_calibration import CalibrationFailed
    from app.tactile_calibration import DEPTHS_M, calibrate_tactile

    check_out(args.out)
    cfg = load_config(args.config)
    depths = args.depths or DEPTHS_M
    deepest = max(depths)
    if deepest > cfg.safety.max_pad_deformation_m:
        raise UsageError(
            f"--depths: {deepest * 1e3:.2f} mm presses the pad deeper than "
            f"safety.max_pad_deformation_m ({cfg.safety.max_pad_deformation_m})"
        )
    cell = _open_cell(cfg, args.scene, args.seed)
    try:
        cell.connect()
        res = calibrate_tactile(cell, frames_per_depth=args.frames, depths_m=depths)
    except CalibrationFailed as err:
        raise JobFailed(f"tactile calibration: {err}") from None
    finally:
        cell.close()
    print(
        f"tactile: {len(res.depths_m)} presses, contact {res.contact_depth_m * 1e3:.3f} mm "
        f"past the first touch, line residual {res.rms_residual_m * 1e6:.2f} um RMS"
    )
    told = np.broadcast_to(
        np.asarray(cfg.calibration.tactile.gain_m_per_V, dtype=float), (res.gain_m_per_V.size,)
    ).reshape(res.gain_m_per_V.shape)
    change = (res.gain_m_per_V / told - 1.0) * 100
    print(f"gain m/V: {np.round(res.gain_m_per_V.ravel(), 7).tolist()}")
    print(f"gain change from the configured: {np.round(change.ravel(), 2).tolist()} %")
    print(f"offset mm: {np.round(res.offset_m.ravel() * 1e3, 4).tolist()}")
    if cell.simulated and hasattr(cell.tactile, "contact_model"):
        truth = cell.tactile.contact_model.voltage.true.scale_m_per_v
        gain_error = np.abs(res.gain_m_per_V / truth - 1.0) * 100
        print(
            f"simulator's truth: gains within {gain_error.max():.3f} % (configured: "
            f"{np.abs(told / truth - 1.0).max() * 100:.3f} %)"
        )
    entry = {
        "gain_m_per_V": [round(float(g), 9) for g in res.gain_m_per_V.ravel()],
        "offset_m": [round(float(o), 9) for o in res.offset_m.ravel()],
    }
    write_overlay(
        Path(args.out),
        args.config,
        {"tactile": entry},
        f"cabletouch calibrate tactile: {len(res.depths_m)} presses, "
        f"residual {res.rms_residual_m * 1e6:.2f} um RMS",
    )
    print(f"wrote {args.out}")
    return 0


def _peg(args: argparse.Namespace, cell: Cell):
    from app.pad_mount_calibration import PegSize

    if args.peg is not None:
        d, h = args.peg
        if not (0.002 <= d <= 0.02 and 0.003 <= h <= 0.03):
            raise UsageError(
                f"--peg: diameter {d} m must be within [0.002, 0.02] and height {h} m "
                "within [0.003, 0.03]"
            )
        return PegSize((d, d), h)
    spec = cell.world.scene.peg if cell.world is not None else None
    if spec is None:
        raise UsageError("no peg: the scene has no 'peg' key and no --peg was given")
    return PegSize((2 * spec.radius, 2 * spec.radius), spec.height)


def _finite_length(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return v


def _pad_mount(args: argparse.Namespace) -> int:
    from app.config import load_config
    from app.hand_eye_calibration import CalibrationFailed, pose_entry
    from app.pad_mount_calibration import calibrate_pad_mount

    cfg = load_config(args.config)
    cell = _open_cell(cfg, args.scene, args.seed)
    try:
        cell.connect()
        peg = _peg(args, cell)
        run = calibrate_pad_mount(cell, peg, cfg.tactile.pitch_m)
    except CalibrationFailed as err:
        raise JobFailed(f"pad-mount calibration: {err}") from None
    finally:
        cell.close()
    e = run.offset_pad * 1e3
    print(
        f"pad mount: the face met the support where the configured mount puts it "
        f"{run.plane_contact_height_m * 1e3:+.3f} mm over it; {len(run.presses)} presses on the "
        f"peg, felt point residual {run.fit.rms_m * 1e3:.3f} mm RMS"
    )
    seen = np.linalg.norm(run.fit.point_world[:2] - run.peg_seen_world[:2]) * 1e3
    print(f"peg: felt {seen:.2f} mm (in the plane) from where the camera saw it")
    print(f"offset in the pad frame: x {e[0]:.3f} y {e[1]:.3f} z {e[2]:.3f} mm")
    entry = pose_entry(run.flange_T_pad)
    print(f"flange_T_pad: xyz {entry['xyz']} m, rpy {entry['rpy_deg']} deg")
    if cell.simulated and hasattr(cell.arm, "tool_frames_true"):  # not through MotoROS
        true = cell.arm.tool_frames_true["pad"]
        told = cell.kinematics.tool_frames["pad"]
        err = told[:3, :3].T @ (run.flange_T_pad[:3, 3] - true[:3, 3]) * 1e3
        before = np.linalg.norm(true[:3, 3] - told[:3, 3]) * 1e3
        print(
            f"simulator's truth: x {err[0]:.3f} y {err[1]:.3f} z {err[2]:.3f} mm off "
            f"({np.linalg.norm(err):.3f} mm; configured {before:.3f} mm)"
        )
    comment = (
        f"cabletouch calibrate pad-mount: {len(run.presses)} presses on the peg, "
        f"residual {run.fit.rms_m * 1e3:.3f} mm RMS"
    )
    write_overlay(Path(args.out), args.config, {"flange_T_pad": entry}, comment)
    print(f"wrote {args.out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="calibrate the cell and write a configuration overlay")
    csub = p.add_subparsers(dest="calibrate_cmd", required=True)
    he = csub.add_parser("hand-eye", help="flange -> camera from views of a ChArUco board")
    he.add_argument("--config", default=None, help="cell YAML (default: cell.sim.yaml)")
    he.add_argument(
        "--scene",
        default="calibration_board",
        help="simulated scene with a 'board' (default: calibration_board)",
    )
    he.add_argument("--poses", type=_positive_int, default=12, help="arm poses (default 12)")
    he.add_argument("--seed", type=_seed, default=0, help="seed of the poses and the simulator")
    he.add_argument(
        "--board",
        nargs=5,
        default=None,
        metavar=("SQUARES_X", "SQUARES_Y", "SQUARE_M", "MARKER_M", "DICTIONARY"),
        help="the board on the support (default: the scene's)",
    )
    he.add_argument(
        "--out",
        default="calibration.hand_eye.yaml",
        help="overlay to write (default: calibration.hand_eye.yaml)",
    )
    he.set_defaults(func=_hand_eye)
    ta = csub.add_parser("tactile", help="per-taxel gain and offset from presses on the support")
    ta.add_argument("--config", default=None, help="cell YAML (default: cell.sim.yaml)")
    ta.add_argument(
        "--scene", default="calibration_board", help="simulated scene (default: calibration_board)"
    )
    ta.add_argument("--seed", type=_seed, default=0, help="seed of the simulator")
    ta.add_argument(
        "--depths",
        type=_depths,
        default=None,
        help="press depths past the first touch, mm, comma-separated "
        "(default -0.6 to 2.0 in 0.2 steps)",
    )
    ta.add_argument(
        "--frames", type=_positive_int, default=50, help="frames averaged per depth (default 50)"
    )
    ta.add_argument(
        "--out",
        default="calibration.tactile.yaml",
        help="overlay to write (default: calibration.tactile.yaml)",
    )
    ta.set_defaults(func=_tactile)
    pm = csub.add_parser(
        "pad-mount", help="flange -> pad from presses on the support and on a peg at four yaws"
    )
    pm.add_argument(
        "--config",
        default=None,
        help="cell YAML, calibrated camera and pad (the tactile overlay; default: cell.sim.yaml)",
    )
    pm.add_argument(
        "--scene",
        default="calibration_board",
        help="simulated scene with a 'peg' (default: calibration_board)",
    )
    pm.add_argument("--seed", type=_seed, default=0, help="seed of the simulator")
    pm.add_argument(
        "--peg",
        nargs=2,
        type=_finite_length,
        default=None,
        metavar=("DIAMETER_M", "HEIGHT_M"),
        help="the ball-ended pin on the support: its diameter and its tip's height "
        "(default: the scene's)",
    )
    pm.add_argument(
        "--out",
        default="calibration.pad_mount.yaml",
        help="overlay to write (default: calibration.pad_mount.yaml)",
    )
    pm.set_defaults(func=_pad_mount)
