"""Fast fake job functions for the sweep's engine tests (module level: spawned processes and
Ray workers import them). Each turns a job into a bench row through ``row_from_result``."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from app.bench import row_from_result


def fake_result(job: dict[str, Any]) -> dict[str, Any]:
    """A known result: the error grows with parameters.delta_y (read from the job's config)."""
    import yaml

    cfg = yaml.safe_load(job["config_yaml"]) if job.get("config_yaml") else {}
    dy = float(cfg.get("parameters", {}).get("delta_y", 0.01))
    off = cfg.get("exploration", {}).get("disabled_ideas", [])
    k = sum(map(ord, job["label"])) % 7
    err = dy * 0.1 + 0.0001 * k + (0.0005 if off else 0.0)
    return {
        "status": "completed",
        "reason": "",
        "cables": [{}],
        "metrics": {
            "icp_rmse_m": err,
            "centerline_mean_m": err / 2,
            "hausdorff_m": 3 * err,
            "completeness": 0.9 - (0.1 if off else 0.0),
            "hidden_completeness": 0.5,
            "topology_ok": not off,
            "topology_feelable_ok": True,
            "cable_count": 1,
        },
        "touches": 20 + k,
        "robot_time_s": 100.0 + k,
        "wall_time_s": 0.01,
    }


def fast_worker(job: dict[str, Any]) -> dict[str, Any]:
    return row_from_result(job, fake_result(job))


def slow_worker(job: dict[str, Any]) -> dict[str, Any]:
    """0.4 s per job, and a line per start in ``<out_dir>/../../starts.log``."""
    log = Path(job["out_dir"]).parent.parent / "starts.log"
    with open(log, "a") as fh:
        fh.write(job["run_key"] + "\n")
    time.sleep(0.4)
    return fast_worker(job)


def crashing_worker(job: dict[str, Any]) -> dict[str, Any]:
    """cs1_clear raises, cs2_clear kills its process; the rest are fine."""
    if job["label"] == "cs1_clear":
        raise ValueError("bad job on purpose")
    if job["label"] == "cs2_clear":
        os._exit(3)
    return fast_worker(job)


_flaky_seen: set[str] = set()


def flaky_worker(job: dict[str, Any]) -> dict[str, Any]:
    """Dies the first time it sees a job (per marker file), succeeds on the retry."""
    marker = Path(job["out_dir"] + ".tried")
    if not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text("1")
        os._exit(4)
    return fast_worker(job)


def hanging_worker(job: dict[str, Any]) -> dict[str, Any]:
    """Writes its process id to ``<out_dir>/../../pids/<pid>`` and never finishes."""
    pids = Path(job["out_dir"]).parent.parent / "pids"
    pids.mkdir(exist_ok=True)
    (pids / str(os.getpid())).touch()
    while True:
        time.sleep(1.0)
