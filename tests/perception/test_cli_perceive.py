"""``cabletouch perceive`` on image files (handler called in-process)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from synth_scenes import curve_px, make_scene

from app.cli import main as cabletouch
from app.cli.perceive import default_intrinsics


def main(argv: list[str]) -> int:
    """``cabletouch perceive ARGV``."""
    return cabletouch(["perceive", *argv])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    sc = make_scene([curve_px("wave")], [(30, 70, 170)], seed=9)
    d = tmp_path_factory.mktemp("perceive")
    cv2.imwrite(str(d / "rgb.png"), sc.rgb[..., ::-1])
    cv2.imwrite(str(d / "depth.png"), np.rint(sc.depth_m * 1000).astype(np.uint16))
    cv2.imwrite(str(d / "mask.png"), sc.cable_mask.astype(np.uint8) * 255)
    K = sc.K
    (d / "intrinsics.json").write_text(
        json.dumps(
            {
                "fx": K[0, 0],
                "fy": K[1, 1],
                "cx": K[0, 2],
                "cy": K[1, 2],
                "width": 1280,
                "height": 720,
            }
        )
    )
    (d / "pose.json").write_text(json.dumps(sc.camera_pose.tolist()))
    cv2.imwrite(str(d / "empty.png"), np.zeros((720, 1280), np.uint8))
    small = cv2.resize(sc.rgb, (640, 360))
    cv2.imwrite(str(d / "small.png"), small[..., ::-1])
    cv2.imwrite(
        str(d / "small_mask.png"), cv2.resize(sc.cable_mask.astype(np.uint8) * 255, (640, 360))
    )
    return d, sc


def test_perceive_with_depth_writes_the_documented_json(files, capsys):
    d, sc = files
    out = d / "out.json"
    rc = main(
        [
            "--rgb",
            str(d / "rgb.png"),
            "--depth",
            str(d / "depth.png"),
            "--intrinsics",
            str(d / "intrinsics.json"),
            "--camera-pose",
            str(d / "pose.json"),
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert len(doc["cables"]) == 1
    cable = doc["cables"][0]
    assert cable["segments"] == 1 and cable["gaps"] == 0
    ends = np.array(cable["endpoints_px"])
    true = sc.centerlines_px[0][[0, -1]]
    assert min(np.abs(ends - true).max(), np.abs(ends[::-1] - true).max()) < 12
    cm = np.array(cable["centerline_m"])
    assert cm.shape[1] == 3
    d_end = min(
        np.linalg.norm(cm[[0, -1]] - sc.centerlines_world[0][[0, -1]], axis=1).max(),
        np.linalg.norm(cm[[-1, 0]] - sc.centerlines_world[0][[0, -1]], axis=1).max(),
    )
    assert d_end < 0.006
    px = np.array(cable["centerline_px"])
    assert np.linalg.norm(px[0] - ends[0]) < 2.0  # ordered end to end
    assert "segmentation" in doc["timings_ms"] and doc["message"] == ""
    assert "1 cable(s)" in capsys.readouterr().out


def test_perceive_plain_photo_with_mask_and_no_depth(files, capsys):
    d, _ = files
    rc = main(
        ["--rgb", str(d / "small.png"), "--mask", str(d / "small_mask.png"), "--mode", "paper"]
    )
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["cables"]) >= 1
    assert doc["cables"][0]["centerline_m"] is None
    K = default_intrinsics(640, 360)
    assert K[0, 0] == pytest.approx(455.0)


def test_perceive_2d_path_returns_centerline_px_without_depth(files, capsys):
    """``--rgb --mask`` and ``--rgb`` alone: ordered pixel centrelines along the true one."""
    d, sc = files
    true = sc.centerlines_px[0]
    for extra in (["--mask", str(d / "mask.png")], []):
        assert main(["--rgb", str(d / "rgb.png"), *extra]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert len(doc["cables"]) == 1, extra
        cable = doc["cables"][0]
        assert cable["centerline_m"] is None
        px = np.array(cable["centerline_px"])
        from perception.metrics import point_to_polyline

        pad = np.zeros((px.shape[0], 1))
        err = point_to_polyline(np.hstack([px, pad]), np.hstack([true, np.zeros((len(true), 1))]))
        assert np.median(err) < 2.0 and err.max() < 8.0, (extra, np.median(err), err.max())
        ends = px[[0, -1]]
        assert (
            min(np.abs(ends - true[[0, -1]]).max(), np.abs(ends[::-1] - true[[0, -1]]).max()) < 12
        )


def test_perceive_mask_with_specks_only_exits_2(files, tmp_path, capsys):
    d, _ = files
    specks = np.zeros((720, 1280), np.uint8)
    specks[100:104, 100:104] = 255
    specks[500:503, 900:903] = 255
    cv2.imwrite(str(tmp_path / "specks.png"), specks)
    assert main(["--rgb", str(d / "rgb.png"), "--mask", str(tmp_path / "specks.png")]) == 2
    err = capsys.readouterr().err
    assert "no cable in the mask" in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--depth", "missing.png"], "--depth missing.png"),
        (["--mask", "{d}/empty.png"], "the mask is empty"),
        (["--mask", "{d}/pose.json"], "not a readable image"),
        (["--mask", "{d}/mask.png", "--intrinsics", "{d}/pose.json"], "--intrinsics"),
        (["--mask", "{d}/small_mask.png"], "does not match"),
    ],
)
def test_perceive_bad_input_exits_2_naming_it(files, capsys, extra, needle):
    d, _ = files
    args = ["--rgb", str(d / "rgb.png")] + [a.format(d=d) for a in extra]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and err.count("\n") == 1


def test_perceive_entirely_invalid_depth_exits_2(files, tmp_path, capsys):
    d, _ = files
    cv2.imwrite(str(tmp_path / "zero.png"), np.zeros((720, 1280), np.uint16))
    assert main(["--rgb", str(d / "rgb.png"), "--depth", str(tmp_path / "zero.png")]) == 2
    assert "entirely invalid" in capsys.readouterr().err


def test_perceive_foundation_backend_with_missing_models_exits_2(files, tmp_path, capsys):
    d, _ = files
    rc = main(
        [
            "--rgb",
            str(d / "rgb.png"),
            "--depth",
            str(d / "depth.png"),
            "--backend",
            "foundation",
            "--model-dir",
            str(tmp_path),
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert str(tmp_path) in err and "vision_encoder.onnx" in err


def test_perceive_2d_says_which_samples_are_seen(tmp_path, capsys):
    """A red cable under a blue one: the JSON flags the red one's samples across the
    crossing as not visible (``visible`` per sample, ``hidden_spans``), the blue one's
    all visible."""
    s = np.linspace(-200.0, 200.0, 300)[:, None]
    centre = np.array([320.0, 240.0])
    red = centre + s * np.array([1.0, 0.0])
    blue = centre + s * np.array([np.cos(np.pi / 3), np.sin(np.pi / 3)])
    rgb = np.full((480, 640, 3), 20, np.uint8)
    mask = np.zeros((480, 640), np.uint8)
    for c, col in ((red, (200, 40, 30)), (blue, (30, 60, 210))):
        pts = np.rint(c).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(rgb, [pts], False, col, 9)
        cv2.polylines(mask, [pts], False, 255, 9)
    cv2.imwrite(str(tmp_path / "rgb.png"), rgb[..., ::-1])
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    rc = main(["--rgb", str(tmp_path / "rgb.png"), "--mask", str(tmp_path / "mask.png")])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["cables"]) == 2
    flat = {}
    for cable in doc["cables"]:
        px = np.array(cable["centerline_px"])
        assert len(cable["visible"]) == len(px)
        is_red = np.abs(px[:, 1] - 240.0).max() < 3.0
        flat["red" if is_red else "blue"] = (px, np.array(cable["visible"]), cable)
    px, visible, cable = flat["red"]
    assert len(cable["hidden_spans"]) == 1
    a, b = cable["hidden_spans"][0]
    assert not visible[a:b].any() and visible[:a].all() and visible[b:].all()
    assert np.abs(px[a:b, 0] - 320.0).max() < 15.0
    assert flat["blue"][1].all() and flat["blue"][2]["hidden_spans"] == []
