"""The run figures: every one drawn from a full record, skipped cleanly from a partial one."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from test_report_synthetic import CAMERA_POSE, K, build_record, centerline, spline_of

from app.record.figures import (
    FIGURES,
    centerline_errors,
    project_to_image,
    render_figures,
    sample_spline,
    touch_point,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path.name} is not a PNG"
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None, f"{path.name} does not decode"
    return img.shape[1], img.shape[0]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    run = build_record(tmp_path_factory.mktemp("fig") / "run")
    return run, render_figures(run)


def test_every_figure_of_a_full_record_is_a_900x600_png(full_run) -> None:
    run, figs = full_run
    assert [f.spec.name for f in figs.produced] == [s.name for s in FIGURES]
    assert len(FIGURES) == 12
    for f in figs.produced:
        assert f.path == run / "figures" / f"{f.spec.name}.png"
        assert _png_size(f.path) == (900, 600)
        assert f.missing == [] and f.error is None


def _pixels_near(path: Path, rgb: tuple[int, int, int], tol: int = 40) -> int:
    img = cv2.imread(str(path))[:, :, ::-1].astype(int)
    return int((np.abs(img - np.asarray(rgb)).max(axis=2) < tol).sum())


def test_touch_figure_marks_cable_and_plane_contacts_in_their_colours(full_run, tmp_path) -> None:
    run, _ = full_run
    green, orange = (44, 160, 44), (255, 127, 14)  # tab:green, tab:orange
    img = run / "figures" / "touches_image.png"
    assert _pixels_near(img, green) > 20
    assert _pixels_near(img, orange) > 20
    bare = build_record(tmp_path / "bare", drop=("touches.jsonl",))
    figs = render_figures(bare)
    by_name = {f.spec.name: f for f in figs.figures}
    assert by_name["touches_image"].missing == ["touches.jsonl"]
    assert _pixels_near(bare / "figures" / "touches_image.png", green) == 0


def test_red_endpoints_are_drawn_on_the_sorts(full_run) -> None:
    run, _ = full_run
    for name in ("first_sort", "second_sort"):
        assert _pixels_near(run / "figures" / f"{name}.png", (255, 0, 0), tol=30) > 30


def test_a_run_that_failed_early_gets_the_figures_its_files_allow(tmp_path: Path) -> None:
    run = build_record(
        tmp_path / "run", drop=("clouds", "endpoints", "ground_truth.json"), with_result=False
    )
    figs = render_figures(run)
    produced = {f.spec.name for f in figs.produced}
    assert produced == {"rgb", "segmentation", "segmented", "touches_image", "touches_3d"}
    skipped = {f.spec.name: f for f in figs.skipped}
    assert "clouds/support.ply" in skipped["skeleton_support"].missing
    assert "ground_truth.json" in skipped["error"].missing
    assert not (run / "figures" / "error.png").exists()
    for f in figs.produced:
        assert _png_size(f.path) == (900, 600)


def test_a_record_with_only_its_manifest_draws_nothing_and_does_not_fail(tmp_path: Path) -> None:
    run = build_record(
        tmp_path / "run",
        drop=("frames", "masks", "clouds", "endpoints", "ground_truth.json", "touches.jsonl"),
        with_result=False,
    )
    figs = render_figures(run)
    assert figs.produced == []
    assert all(f.error is None for f in figs.figures)
    assert "frames/rgb.png" in {m for f in figs.skipped for m in f.missing}


def test_a_corrupt_file_is_named_and_the_other_figures_still_come(tmp_path: Path) -> None:
    run = build_record(tmp_path / "run")
    (run / "frames" / "rgb.png").write_bytes(b"not a png")
    (run / "ground_truth.json").write_text("{torn")
    figs = render_figures(run)
    by_name = {f.spec.name: f for f in figs.figures}
    assert by_name["rgb"].path is None
    assert any(m.startswith("frames/rgb.png (unreadable") for m in by_name["rgb"].missing)
    assert by_name["error"].path is None
    assert by_name["spline"].path is not None and by_name["first_sort"].path is not None


def test_projection_puts_the_optical_axis_on_the_principal_point() -> None:
    below = CAMERA_POSE[:3, 3] + CAMERA_POSE[:3, 2] * 0.5  # 0.5 m along the optical axis
    uv, front = project_to_image(
        np.array([below, CAMERA_POSE[:3, 3] - CAMERA_POSE[:3, 2]]), K, CAMERA_POSE
    )
    np.testing.assert_allclose(uv[0], [160.0, 120.0], atol=1e-9)
    assert front.tolist() == [True, False]
    # 10 mm along world x at 0.5 m depth is 300 * 0.01 / 0.5 = 6 px along image u
    uv2, _ = project_to_image(np.array([below + [0.01, 0.0, 0.0]]), K, CAMERA_POSE)
    np.testing.assert_allclose(uv2[0], [166.0, 120.0], atol=1e-9)


def test_touch_point_is_the_contact_point_else_the_pad_origin() -> None:
    pose = np.eye(4)
    pose[:3, 3] = [0.4, 0.1, 0.2]
    assert touch_point({"point": [1, 2, 3], "pad_pose": pose.tolist()}).tolist() == [1, 2, 3]
    assert touch_point({"point": None, "pad_pose": pose.tolist()}).tolist() == [0.4, 0.1, 0.2]
    assert touch_point({"point": None}) is None


def test_centerline_error_is_the_distance_to_the_nearest_true_sample() -> None:
    cl = centerline()
    shifted = cl + [0.0, 0.0, 0.002]
    np.testing.assert_allclose(centerline_errors(shifted, [cl]), 0.002, atol=1e-12)
    far = np.array([[0.42, 0.0, 0.2]])
    assert centerline_errors(far, [cl, cl + [0, 0, 0.05]])[0] == pytest.approx(
        0.2 - 0.103 - 0.05, abs=1e-9
    )


def test_spline_evaluation_follows_the_fitted_curve() -> None:
    cl = centerline()[::10]
    spline, samples = spline_of(cl, n=400)
    pts = sample_spline(spline, n=400)
    np.testing.assert_allclose(pts, samples, atol=1e-9)
    per_axis = dict(spline, coefficients=np.asarray(spline["coefficients"]).T.tolist())
    np.testing.assert_allclose(sample_spline(per_axis, n=400), samples, atol=1e-9)
    # a smoothing spline through 10 mm samples stays within 1 mm of the true curve
    assert centerline_errors(pts, [centerline(n=2401)]).max() < 1e-3
    # a floor in the record raises what lies under it, as the run's samples were
    top = float(np.median(pts[:, 2]))
    floored = dict(spline, floor={"point": [0, 0, top], "normal": [0, 0, 1], "height_m": 0})
    np.testing.assert_allclose(sample_spline(floored, n=400)[:, 2], np.maximum(pts[:, 2], top))


def test_cable_numbering_follows_the_files_and_a_spliced_second_sort_draws(tmp_path) -> None:
    """As the tree writes it: cluster 0 dropped, cable 1 reconstructed, second sort spliced."""
    import json

    from app.record.figures import RecordData

    run = build_record(tmp_path / "run")
    for sub in ("clouds", "endpoints"):
        for p in (run / sub).glob("cable0_*"):
            p.rename(p.with_name(p.name.replace("cable0_", "cable1_")))
    second = run / "endpoints" / "cable1_second.json"
    chain = json.loads(second.read_text())["segments"][0]
    second.write_text(json.dumps({"mode": "splice", "points": chain, "walks": [[0, 1, 6, 1]]}))
    (run / "masks" / "cluster_1.png").write_bytes((run / "masks" / "cluster_0.png").read_bytes())
    data = RecordData(run)
    assert data.cable_indices() == [1]
    assert list(data.result_cables()) == [1]
    figs = render_figures(run)
    assert len(figs.produced) == len(FIGURES)
    assert all(f.missing == [] for f in figs.figures), [f.missing for f in figs.figures]
    # the spliced chain's two ends are the endpoints drawn in red
    assert _pixels_near(run / "figures" / "second_sort.png", (255, 0, 0), tol=30) > 30
