"""``cabletouch calibrate pad-mount``: flange -> pad from presses on the support and a peg."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from app.cell import build_sim_cell
from app.cli import main
from app.config import load_config
from app.hand_eye_calibration import pose_entry
from app.pad_mount_calibration import next_offset

TOLERANCE_M = 0.3e-3  # the truth recovered within this (3-D), every seed


def _calibrated_camera(tmp_path: Path, seed: int) -> Path:
    """An overlay telling the simulator's true flange -> camera (what ``calibrate hand-eye``
    gives to 0.05 mm): the pad-mount procedure alone is under test."""
    cell = build_sim_cell(load_config(), "calibration_board", seed)
    true = pose_entry(cell.arm.tool_frames_true["camera"])
    path = tmp_path / f"camera{seed}.yaml"
    path.write_text(
        yaml.safe_dump({"extends": "default", "calibration": {"flange_T_camera": true}})
    )
    return path


def _mount_error(out: Path, seed: int) -> tuple[np.ndarray, float]:
    """(x, y, z) error of the written mount in the pad frame, and the configured one's norm."""
    cfg = load_config(out)
    cell = build_sim_cell(cfg, "calibration_board", seed)
    true = cell.arm.tool_frames_true["pad"]
    told = load_config().calibration.flange_T_pad.matrix()
    got = cfg.calibration.flange_T_pad.matrix()
    assert np.allclose(got[:3, :3], told[:3, :3])  # the rotation is kept as told
    err = told[:3, :3].T @ (got[:3, 3] - true[:3, 3])
    return err, float(np.linalg.norm(true[:3, 3] - told[:3, 3]))


def _calibrate(tmp_path: Path, seed: int, capsys) -> tuple[np.ndarray, float, str]:
    out = tmp_path / f"pm{seed}.yaml"
    config = _calibrated_camera(tmp_path, seed)
    args = ["calibrate", "pad-mount", "--config", str(config), "--seed", str(seed)]
    assert main([*args, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    err, before = _mount_error(out, seed)
    # the overlay holds the mount only; the camera is the extended file's
    assert (
        load_config(out).calibration.flange_T_camera
        == load_config(config).calibration.flange_T_camera
    )
    return err, before, text


def test_the_pad_mount_is_recovered_within_0_3_mm(tmp_path: Path, capsys) -> None:
    err, before, text = _calibrate(tmp_path, 1, capsys)
    assert before == pytest.approx(1e-3)  # the simulator's mount is 1 mm off the configured one
    assert np.linalg.norm(err) < TOLERANCE_M, err
    assert "simulator's truth" in text and "felt point residual" in text


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3, 4])
def test_the_pad_mount_is_recovered_on_more_seeds(tmp_path: Path, capsys, seed: int) -> None:
    err, _, _ = _calibrate(tmp_path, seed, capsys)
    assert np.linalg.norm(err) < TOLERANCE_M, err


def test_a_scene_without_a_peg_is_refused(tmp_path: Path, capsys) -> None:
    out = tmp_path / "pm.yaml"
    assert main(["calibrate", "pad-mount", "--scene", "cs1_clear", "--out", str(out)]) == 2
    assert "no peg" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("peg", [["0.5", "0.012"], ["0.006", "nan"], ["0.006", "0.001"]])
def test_a_bad_peg_is_refused_in_one_line(tmp_path: Path, capsys, peg: list[str]) -> None:
    out = tmp_path / "pm.yaml"
    try:
        status = main(["calibrate", "pad-mount", "--peg", *peg, "--out", str(out)])
    except SystemExit as stop:  # argparse's own refusal of a non-number
        status = stop.code
    assert status == 2
    err = capsys.readouterr().err
    assert "--peg" in err and "Traceback" not in err
    assert not out.exists()


def test_the_secant_step_finds_the_zero_of_a_non_unit_slope() -> None:
    e = np.array([0.4e-3, -0.7e-3])
    m = np.array([1.3, 0.8])  # what a centroid reads per metre of offset, per pad axis
    aims = [np.zeros(2)]
    reads = [m * (e - aims[0])]
    aims.append(next_offset(aims, reads))  # first step: taken at face value
    assert np.allclose(aims[1], reads[0])
    reads.append(m * (e - aims[1]))
    assert np.allclose(next_offset(aims, reads), e)
    # rounds aimed alike, or a slope out of range: the correction at face value
    assert np.allclose(next_offset([aims[1], aims[1]], [reads[1], reads[1]]), aims[1] + reads[1])
