"""End to end in the simulated cell: the project's acceptance tests.

Each case-study scene is reconstructed once per mode (module-scoped
fixtures); the assertions read the run's ``result.json`` and record.
"""

from __future__ import annotations

import json

import pytest

from app.record.store import load_record
from app.runner import RunOptions, run_reconstruction

CASE_STUDIES = ["cs1_clear", "cs1_occluded", "cs2_clear", "cs2_occluded"]
HIDDEN = {"cs1_occluded", "cs2_occluded"}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Runs made on demand and kept for the module: (scene, mode) -> outcome."""
    cache: dict = {}

    def get(scene: str, mode: str):
        if (scene, mode) not in cache:
            out = tmp_path_factory.mktemp(f"{scene}-{mode}")
            cache[scene, mode] = run_reconstruction(
                RunOptions(scene=scene, mode=mode, out_dir=out / "run", figures=False)
            )
        return cache[scene, mode]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("scene", CASE_STUDIES)
def test_default_mode_meets_the_acceptance_figures(runs, scene):
    outcome = runs(scene, "default")
    assert outcome.ok, outcome.reason
    m = outcome.result["metrics"]
    print(scene, {k: v for k, v in m.items() if not isinstance(v, list | dict)})
    assert m["topology_ok"], m
    assert m["cable_count"] == m["true_cable_count"]
    assert m["centerline_mean_m"] <= 0.002
    assert m["completeness"] >= 0.97
    assert m["feelable_completeness"] >= 0.97  # what a camera or a pad could reach
    if scene in HIDDEN:
        assert m["hidden_feelable_completeness"] >= 0.90


@pytest.mark.slow
@pytest.mark.parametrize("scene", CASE_STUDIES)
def test_paper_mode_runs_to_completion(runs, scene):
    outcome = runs(scene, "paper")
    assert outcome.ok, outcome.reason
    r = outcome.result
    assert r["mode"] == "paper" and r["touches"] > 0
    assert r["metrics"]["cable_count"] >= 1
    for cable in r["cables"]:
        assert len(cable["points"]) >= 2 and cable["spline"]["degree"] == 3


@pytest.mark.slow
def test_result_json_schema_and_record(runs):
    outcome = runs("cs1_occluded", "default")
    r = json.loads((outcome.record_dir / "result.json").read_text())
    for key in ("cables", "metrics", "touches", "robot_time_s", "wall_time_s", "mode"):
        assert key in r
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
        assert key in r["metrics"]
    cable = r["cables"][0]
    assert set(cable["spline"]) >= {"knots", "coefficients", "degree"}
    assert 0.0 < cable["touched_fraction"] < 1.0
    assert cable["length_m"] == pytest.approx(0.45, abs=0.08)
    # the robot time is what the cell would take, far more than the wall time of a sim run
    assert r["robot_time_s"] > r["wall_time_s"]
    rec = load_record(outcome.record_dir)
    assert rec.complete and rec.manifest["scene"] == "cs1_occluded"
    assert len(rec.touches) == r["touches"]
    assert {t["decision"] for t in rec.touches} <= {"cable", "plane", "none", "crossing"}
    assert rec.ticks and rec.ticks[0]["kind"] == "tree"
    for name in (
        "frames/rgb.png",
        "frames/depth.png",
        "masks/cables.png",
        "clouds/support.ply",
        "ground_truth.json",
    ):
        assert (outcome.record_dir / name).is_file(), name


@pytest.mark.slow
def test_a_composed_task_runs_the_reconstruction_then_hovers_along_each_cable(tmp_path):
    """inspect_and_trace.xml includes the reconstruction as a SubTree, then traces the cables."""
    seen: dict = {"trajectories": []}

    def hook(cell):
        seen["cell"] = cell
        execute = cell.arm.execute

        def timed_execute(traj):  # remember when each trajectory started
            seen["trajectories"].append((cell.clock.now(), traj))
            return execute(traj)

        cell.arm.execute = timed_execute

    outcome = run_reconstruction(
        RunOptions(
            scene="cs2_clear", tree="inspect_and_trace", out_dir=tmp_path / "run", figures=False
        ),
        cell_hook=hook,
    )
    assert outcome.ok, outcome.reason
    assert len(outcome.result["cables"]) == 2 and outcome.result["metrics"]["topology_ok"]
    rec = load_record(outcome.record_dir)
    changes = [c for t in rec.ticks if t["kind"] == "tick" for c in t["changed"]]
    hover = [c for c in changes if c["name"].endswith("HoverAlong") and c["status"] == "SUCCESS"]
    assert hover and "skipped 0" in hover[-1]["feedback"]
    # the hover pass came after the last touch and kept the pad in the air all along
    cell = seen["cell"]
    last_touch = max(t["t"] for t in rec.touches)
    n, p0 = cell.world.plane_normal, cell.world.plane_point
    after = [traj for t0, traj in seen["trajectories"] if t0 > last_touch + 1e-6]
    assert len(after) >= 10
    heights = [
        float((cell.kinematics.fk(q, "pad")[:3, 3] - p0) @ n)
        for traj in after
        for q in traj.positions[:: max(1, len(traj.positions) // 20)]
    ]
    assert min(heights) > 0.01
