"""The bench sweep: planning, the process pool, aggregation and the two files it writes.

The real worker runs the whole cell; here a fake worker (module level, so the
spawned processes can import it) turns each job into a known result through
the same ``row_from_result`` the real worker uses.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import pytest

from app import bench
from app.bench import (
    CASE_STUDIES,
    FIELDS,
    PAPER_ICP_RMSE_M,
    BenchError,
    bench_document,
    plan_jobs,
    render_bench_md,
    row_from_result,
    run_sweep,
    summarize,
)
from app.cli import bench as cli_bench

SCENES = ["cs1_clear", "cs1_occluded", "cs2_clear", "cs2_occluded", "long_gap", "tangle"]


def _scenes() -> list[str]:
    return list(SCENES)


def _fake_random(seed: int, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / f"random_{seed}.yaml"
    p.write_text(f"name: random_{seed}\n")
    return p


def fake_result(job: dict) -> dict:
    """default mode: half the paper's error, 2/3 of its touches, 0.9 vs 0.8 completeness."""
    k = (
        (CASE_STUDIES + ("long_gap", "tangle")).index(job["label"]) + 1
        if not job["label"].startswith("random")
        else 10
    )
    paper = job["mode"] == "paper"
    err = 0.001 * k * (2.0 if paper else 1.0)
    return {
        "status": "completed",
        "reason": "",
        "scene": job["label"],
        "mode": job["mode"],
        "cables": [{"metrics": {"icp_rmse_m": err}}, {"metrics": {"icp_rmse_m": err / 2}}]
        if job["label"].startswith("cs2")
        else [{}],
        "metrics": {
            "icp_rmse_m": err,
            "centerline_mean_m": err / 2,
            "hausdorff_m": 3 * err,
            "completeness": 0.8 if paper else 0.9,
            "hidden_completeness": 0.5,
            "feelable_completeness": 0.85 if paper else 0.95,
            "hidden_feelable_completeness": 0.6,
            "hidden_solid_completeness": 0.2,
            "topology_ok": not paper,
            "topology_feelable_ok": True,
            "cable_count": 1,
        },
        "touches": 30 if paper else 20,
        "robot_time_s": 100.0 * k,
        "wall_time_s": 2.0,
    }


def fake_worker(job: dict) -> dict:
    row = row_from_result(job, fake_result(job))
    row["pid"] = os.getpid()
    return row


def failing_worker(job: dict) -> dict:
    if job["label"] == "cs1_occluded" and job["mode"] == "paper":
        raise RuntimeError("simulated crash of one scene")
    return fake_worker(job)


def dying_worker(job: dict) -> dict:
    if job["label"] == "cs2_clear" and job["mode"] == "default":
        os._exit(3)  # the process dies as a segfault or the OOM killer would end it
    return fake_worker(job)


def test_quick_plan_is_the_four_case_studies_in_both_modes(tmp_path: Path) -> None:
    jobs = plan_jobs(tmp_path, quick=True, scenes=_scenes)
    assert [j["id"] for j in jobs] == [
        f"{s}/{m}" for s in CASE_STUDIES for m in ("paper", "default")
    ]
    assert {j["kind"] for j in jobs} == {"case"}
    assert jobs[0]["out_dir"] == str(tmp_path / "runs" / "cs1_clear-paper")
    json.dumps(jobs)  # plain data, ready for any scheduler


def test_full_plan_adds_stress_and_seeded_random_scenes(tmp_path: Path) -> None:
    jobs = plan_jobs(tmp_path, random_n=3, seed_base=50, scenes=_scenes, make_random=_fake_random)
    labels = list(dict.fromkeys(j["label"] for j in jobs))
    assert labels == [*CASE_STUDIES, "long_gap", "tangle", "random_50", "random_51", "random_52"]
    assert len(jobs) == 2 * len(labels)
    rnd = [j for j in jobs if j["kind"] == "random"]
    assert rnd[0]["scene"] == str(tmp_path / "scenes" / "random_50.yaml")
    assert Path(rnd[0]["scene"]).is_file()


def test_plan_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(BenchError, match="--random"):
        plan_jobs(tmp_path, random_n=-1, scenes=_scenes)
    with pytest.raises(BenchError, match="cs2_occluded"):
        plan_jobs(tmp_path, quick=True, scenes=lambda: ["cs1_clear", "cs1_occluded", "cs2_clear"])
    with pytest.raises(BenchError, match="'fast'"):
        plan_jobs(tmp_path, quick=True, modes=("fast",), scenes=_scenes)


def test_random_scenes_are_written_as_loadable_yaml(tmp_path: Path) -> None:
    from robot.sim.scene import load_scene

    p = bench.write_random_scene(3, tmp_path)
    assert load_scene(p) == load_scene(bench.write_random_scene(3, tmp_path / "again"))


def test_sweep_uses_two_processes_and_keeps_job_order(tmp_path: Path) -> None:
    jobs = plan_jobs(tmp_path, quick=True, scenes=_scenes)
    rows = run_sweep(jobs, worker=fake_worker, max_workers=2, show_progress=False)
    assert [r["id"] for r in rows] == [j["id"] for j in jobs]
    assert all(r["pid"] != os.getpid() for r in rows)
    assert len({r["pid"] for r in rows}) <= 2
    for r in rows:
        assert set(FIELDS) <= set(r) and all(r[f] is not None for f in FIELDS)


def test_a_crashing_scene_is_an_error_row_and_the_sweep_goes_on(tmp_path: Path) -> None:
    jobs = plan_jobs(tmp_path, quick=True, scenes=_scenes)
    rows = run_sweep(jobs, worker=failing_worker, max_workers=2, show_progress=False)
    bad = [r for r in rows if r["status"] == "error"]
    assert [r["id"] for r in bad] == ["cs1_occluded/paper"]
    assert "simulated crash of one scene" in bad[0]["reason"]
    assert sum(r["status"] == "completed" for r in rows) == 7


def test_a_killed_worker_process_costs_only_its_own_scene(tmp_path: Path) -> None:
    jobs = plan_jobs(tmp_path, quick=True, scenes=_scenes)
    rows = run_sweep(jobs, worker=dying_worker, max_workers=2, show_progress=False)
    assert [r["id"] for r in rows] == [j["id"] for j in jobs]
    bad = [r for r in rows if r["status"] != "completed"]
    assert [(r["id"], r["status"]) for r in bad] == [("cs2_clear/default", "error")]
    assert "worker process died" in bad[0]["reason"]


def _rows(tmp_path: Path) -> list[dict]:
    jobs = plan_jobs(tmp_path, random_n=1, scenes=_scenes, make_random=_fake_random)
    return [row_from_result(j, fake_result(j)) for j in jobs]


def test_summary_medians_and_default_over_paper_ratios(tmp_path: Path) -> None:
    s = summarize(_rows(tmp_path))
    # k = 1..6 and 10 -> median k = 4
    assert s["modes"]["paper"]["medians"]["icp_rmse_m"] == pytest.approx(0.008)
    assert s["modes"]["default"]["medians"]["icp_rmse_m"] == pytest.approx(0.004)
    r = s["default_over_paper"]
    assert r["icp_rmse_m"]["ratio"] == pytest.approx(0.5) and r["icp_rmse_m"]["pairs"] == 7
    assert r["touches"]["ratio"] == pytest.approx(20 / 30)
    assert r["completeness"]["ratio"] == pytest.approx(0.9 / 0.8)
    assert r["robot_time_s"]["ratio"] == pytest.approx(1.0)
    assert s["modes"]["default"]["topology_ok_fraction"] == 1.0
    assert s["modes"]["paper"]["topology_ok_fraction"] == 0.0
    assert s["modes"]["paper"]["completed"] == s["modes"]["paper"]["runs"] == 7
    assert r["topology_ok"]["default_fraction_ok"] == 1.0
    assert r["topology_ok"]["difference"] == 1.0 and r["topology_ok"]["ratio"] is None


def test_paper_runs_are_submitted_first() -> None:
    jobs = [{"mode": m} for m in ("paper", "default", "paper", "default")]
    assert bench.submission_order(jobs) == [0, 2, 1, 3]


def test_ratio_only_pairs_scenes_both_modes_measured(tmp_path: Path) -> None:
    rows = _rows(tmp_path)
    for r in rows:
        if r["label"] == "tangle" and r["mode"] == "default":
            r["icp_rmse_m"] = None  # failed run: no metric
    r = summarize(rows)["default_over_paper"]["icp_rmse_m"]
    assert r["pairs"] == 6
    # k = 1..5, 10: medians 3.5 mm (default) and 7 mm (paper)
    assert r["default_median"] == pytest.approx(0.0035)
    assert r["paper_median"] == pytest.approx(0.007)


def test_bench_md_has_the_case_studies_next_to_the_paper(tmp_path: Path) -> None:
    doc = bench_document(
        _rows(tmp_path),
        "cabletouch bench",
        12.0,
        machine={
            "platform": "Linux-x",
            "processor": "x86_64",
            "cpu_count": 2,
            "python": "3.11",
            "git_commit": "deadbeef",
        },
    )
    md = render_bench_md(doc)
    case = md.split("## Case studies")[1].split("## Summary")[0]
    lines = [ln for ln in case.splitlines() if ln.startswith("| cs")]
    assert len(lines) == 8
    cs1 = next(ln for ln in lines if ln.startswith("| cs1_occluded | default |"))
    assert "| 1.74 |" in cs1 and "| 2.00 |" in cs1  # paper 1.74 mm, ours k=2 -> 2 mm
    cs2 = next(ln for ln in lines if ln.startswith("| cs2_occluded | paper |"))
    assert "| 6.50 / 4.59 |" in cs2 and "| 8.00 / 4.00 |" in cs2  # per cable
    assert "deadbeef`" in md and "uncommitted" not in md
    assert "2 CPU(s)" in md and "Linux-x" in md
    assert "| ICP RMSE [mm] | 8.00 | 4.00 | 7 | 0.50 | -4.00 | lower |" in md
    assert "| complete [%] | 80.0 | 90.0 | 7 | 1.12 | +10.0 | higher |" in md
    assert "| topology | 0.0 % ok | 100.0 % ok | 7 | - | +100.0 pts | higher |" in md
    assert PAPER_ICP_RMSE_M["cs2_occluded"] == (0.0065, 0.00459)


def _args(tmp_path: Path, **kw) -> argparse.Namespace:
    base = {
        "quick": True,
        "random": 20,
        "seed": 1000,
        "out": str(tmp_path / "out"),
        "jobs": 2,
        "config": None,
        "no_progress": True,
    }
    base.update(kw)
    return argparse.Namespace(**base)


def test_cli_bench_quick_writes_every_field_for_every_scene_and_mode(
    tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.setattr(bench, "_builtin_scenes", _scenes)
    assert cli_bench._bench(_args(tmp_path), worker=fake_worker) == 0
    doc = json.loads((tmp_path / "out" / "bench.json").read_text())
    assert doc["command"] == "cabletouch bench --quick"
    assert {(r["label"], r["mode"]) for r in doc["rows"]} == {
        (s, m) for s in CASE_STUDIES for m in ("paper", "default")
    }
    for r in doc["rows"]:
        for f in FIELDS:
            assert r[f] is not None, (r["id"], f)
    assert doc["machine"]["cpu_count"] == os.cpu_count()
    assert doc["machine"]["git_commit"] and doc["machine"]["git_dirty"] in (True, False)
    assert (tmp_path / "out" / "bench.md").read_text().startswith("# cabletouch bench")


def test_cli_bench_reports_a_broken_scene_with_status_1(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.setattr(bench, "_builtin_scenes", _scenes)
    assert cli_bench._bench(_args(tmp_path), worker=failing_worker) == 1
    assert (
        "cs1_occluded/paper: worker failed: RuntimeError: simulated crash"
        in capsys.readouterr().err
    )


def test_cli_bench_bad_input_is_status_2_naming_it(tmp_path: Path, capsys) -> None:
    assert cli_bench._bench(_args(tmp_path, jobs=0), worker=fake_worker) == 2
    assert "--jobs" in capsys.readouterr().err
    assert (
        cli_bench._bench(_args(tmp_path, config=str(tmp_path / "no.yaml")), worker=fake_worker) == 2
    )
    assert "no.yaml" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("parameters:\n  d_min: -0.01\n")
    assert cli_bench._bench(_args(tmp_path, config=str(bad)), worker=fake_worker) == 2
    assert "parameters.d_min" in capsys.readouterr().err
    assert cli_bench._bench(_args(tmp_path, quick=False, random=-2), worker=fake_worker) == 2
    assert "--random" in capsys.readouterr().err


def test_the_progress_bar_reports_each_finished_run(tmp_path: Path) -> None:
    import io

    from rich.console import Console

    jobs = plan_jobs(tmp_path, quick=True, scenes=_scenes)[:2]
    buf = io.StringIO()
    rows = run_sweep(
        jobs,
        worker=fake_worker,
        max_workers=2,
        show_progress=True,
        console=Console(file=buf, force_terminal=False, width=120),
    )
    assert len(rows) == 2
    out = buf.getvalue()
    assert "2/2" in out and "completed" in out
