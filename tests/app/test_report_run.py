"""End to end: one real run (the bench worker over the runner) leaves a full report.

One simulated run of ``cs1_clear`` in paper mode (the cheapest case study):
the bench row has every field, and ``report.html`` (written by the runner at
the end of the run) has every figure as a 900 x 600 PNG and a summary equal
to ``result.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest
from test_report import _parse

from app.bench import FIELDS, run_job
from app.record.figures import FIGURES

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def row(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("e2e") / "cs1_clear-paper"
    return run_job(
        {
            "id": "cs1_clear/paper",
            "scene": "cs1_clear",
            "label": "cs1_clear",
            "kind": "case",
            "mode": "paper",
            "seed": None,
            "config": None,
            "out_dir": str(out),
            "figures": True,  # what `cabletouch run` draws; a bench job by default does not
        }
    )


def test_a_bench_job_runs_without_figures_unless_it_asks(monkeypatch, tmp_path: Path) -> None:
    import app.runner

    seen = []

    def fake_run(opts):
        seen.append(opts.figures)
        raise RuntimeError("stop here")

    monkeypatch.setattr(app.runner, "run_reconstruction", fake_run)
    job = {"id": "x", "scene": "cs1_clear", "mode": "paper", "out_dir": str(tmp_path / "r")}
    assert run_job(job)["reason"] == "RuntimeError: stop here"
    run_job({**job, "figures": True})
    assert seen == [False, True]


def test_the_bench_worker_row_has_every_field(row: dict) -> None:
    assert row["status"] == "completed", row["reason"]
    for f in FIELDS:
        if f.startswith("hidden_"):
            continue  # defined only where the scene hides something of that kind
        assert row[f] is not None, f
    assert row["hidden_solid_completeness"] is None  # cs1_clear has no solid occluder
    assert row["touches"] > 0 and row["robot_time_s"] > 0
    json.dumps(row, allow_nan=False)


def test_the_run_writes_report_html_with_every_figure(row: dict) -> None:
    run = Path(row["record"])
    page = _parse(run / "report.html")
    assert page.images == [f"figures/{s.name}.png" for s in FIGURES]
    assert page.skipped == []
    for src in page.images:
        img = cv2.imread(str(run / src))
        assert img is not None and img.shape == (600, 900, 3), src


def test_the_report_summary_equals_result_json(row: dict) -> None:
    run = Path(row["record"])
    page = _parse(run / "report.html")
    result = json.loads((run / "result.json").read_text())
    assert result["metrics"], "a simulated run is evaluated against its ground truth"
    for key in (
        "icp_rmse_m",
        "centerline_mean_m",
        "hausdorff_m",
        "completeness",
        "hidden_completeness",
        "feelable_completeness",
        "hidden_feelable_completeness",
        "hidden_solid_completeness",
        "topology_ok",
        "cable_count",
    ):
        assert page.cells[key][0] == result["metrics"][key], key
    for key in ("touches", "robot_time_s", "wall_time_s", "mode", "scene", "status"):
        assert page.cells[key][0] == result[key], key
    assert row["icp_rmse_m"] == result["metrics"]["icp_rmse_m"]
