"""The sweep engines' cost: overhead per run (target <= 50 ms, local) and Ray's speed-up
from 1 to 2 workers (target >= 1.8x), side by side in one run.

* overhead: N jobs of a fixed cost (``--job-s`` of sleep, standing in for a run) through the
  whole sweep path (plan, spawned pool of 1 worker, Parquet row per run) against the same
  job function called bare in this process; ``(sweep wall - bare wall) / N`` per run, the
  pool's start included. ``--real`` adds a real simulated run (bare ``run_job`` against the
  same run through ``cabletouch sweep``; each takes tens of seconds on a loaded machine).
* speed-up: N CPU-bound jobs (``--cpu-s`` of arithmetic each) on a local Ray started with 1
  CPU, then with 2; the Ray start itself is timed apart. The default job is 2 s of CPU: a
  real simulated run is 10-60 s, and on a 2-core machine Ray's own processes (raylet, GCS,
  the driver) cost about 0.1 s per task when both cores are busy, so very short jobs measure
  that cost rather than the engine (idle 2-core machine: 0.5 s jobs 1.57x, 2 s jobs 2.04x).

Usage: python bench/bench_sweep.py [--runs N] [--repeats R] [--real]
Prints one JSON line with the medians, the ratio and the load average; exit 1 when a
target is missed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

JOB_S = 0.2
CPU_S = 2.0


def sleep_job(job: dict[str, Any]) -> dict[str, Any]:
    """A run of fixed wall time, as the bench's row."""
    from app.bench import row_from_result

    time.sleep(float(job.get("job_s", JOB_S)))
    return row_from_result(job, {"status": "completed", "metrics": {}, "touches": 0})


def cpu_job(job: dict[str, Any]) -> dict[str, Any]:
    """A run of fixed CPU work (about ``cpu_s`` seconds on an idle core)."""
    from app.bench import row_from_result

    n = int(float(job.get("cpu_s", CPU_S)) * 2.0e7)
    acc = 0
    for i in range(n):
        acc += i & 7
    return row_from_result(job, {"status": "completed", "metrics": {}, "touches": acc % 2})


def _spec(n: int) -> Any:
    from app.sweep.spec import validate_spec

    return validate_spec(
        {
            "name": "bench_sweep",
            "scenes": {"builtin": ["cs1_clear"]},
            "modes": ["default"],
            "seeds": list(range(n)),
        }
    )


def _with(worker: Any, **extra: Any) -> Any:
    import functools

    return functools.partial(_call_with, worker, extra)


def _call_with(worker: Any, extra: dict[str, Any], job: dict[str, Any]) -> dict[str, Any]:
    return worker({**job, **extra})


def overhead_once(n: int, job_s: float) -> dict[str, float]:
    from app.sweep.engines import LocalEngine
    from app.sweep.plan import plan_jobs
    from app.sweep.runner import run_spec

    spec = _spec(n)
    with tempfile.TemporaryDirectory() as tmp:
        jobs = plan_jobs(spec, Path(tmp) / "bare")
        t0 = time.perf_counter()
        for j in jobs:
            sleep_job({**j, "job_s": job_s})
        bare = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_spec(
            spec,
            Path(tmp) / "sweep",
            LocalEngine(1),
            worker=_with(sleep_job, job_s=job_s),
            show_progress=False,
        )
        swept = time.perf_counter() - t0
    return {"bare_s": bare, "sweep_s": swept, "overhead_per_run_s": (swept - bare) / n}


def ray_once(ray: Any, n: int, cpu_s: float) -> float:
    from app.sweep.engines import RayEngine
    from app.sweep.runner import run_spec

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_spec(
            _spec(n),
            Path(tmp),
            RayEngine(),
            worker=_with(cpu_job, cpu_s=cpu_s),
            show_progress=False,
        )
        return time.perf_counter() - t0


def real_overhead() -> dict[str, float]:
    from app.bench import run_job
    from app.sweep.engines import LocalEngine
    from app.sweep.plan import plan_jobs
    from app.sweep.runner import run_spec

    spec = _spec(1)
    with tempfile.TemporaryDirectory() as tmp:
        (job,) = plan_jobs(spec, Path(tmp) / "bare")
        t0 = time.perf_counter()
        run_job(job)
        bare = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_spec(spec, Path(tmp) / "sweep", LocalEngine(1), show_progress=False)
        swept = time.perf_counter() - t0
    return {"real_bare_s": bare, "real_sweep_s": swept, "real_overhead_s": swept - bare}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=12, help="jobs per measurement")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--job-s", type=float, default=JOB_S)
    ap.add_argument("--cpu-s", type=float, default=CPU_S)
    ap.add_argument("--real", action="store_true", help="also one real simulated run")
    ap.add_argument("--no-ray", action="store_true")
    args = ap.parse_args()

    load_before = os.getloadavg()
    over = [overhead_once(args.runs, args.job_s) for _ in range(args.repeats)]
    out: dict[str, Any] = {
        "runs": args.runs,
        "repeats": args.repeats,
        "job_s": args.job_s,
        "overhead_per_run_ms_median": 1e3
        * statistics.median(o["overhead_per_run_s"] for o in over),
        "overhead_per_run_ms_all": [round(1e3 * o["overhead_per_run_s"], 1) for o in over],
        "overhead_target_ms": 50.0,
    }
    ok = out["overhead_per_run_ms_median"] <= 50.0
    if not args.no_ray:
        import ray

        times: dict[int, list[float]] = {}
        starts: dict[int, float] = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                _node_ip_address="127.0.0.1",
                log_to_driver=False,
                configure_logging=False,
            )
            starts[workers] = time.perf_counter() - t0
            ray_once(ray, workers, args.cpu_s)  # warm the workers up (imports)
            times[workers] = [ray_once(ray, args.runs, args.cpu_s) for _ in range(args.repeats)]
            ray.shutdown()
        m1, m2 = statistics.median(times[1]), statistics.median(times[2])
        out.update(
            {
                "cpu_s": args.cpu_s,
                "ray_start_s": {str(k): round(v, 2) for k, v in starts.items()},
                "ray_1_worker_s_median": m1,
                "ray_2_workers_s_median": m2,
                "ray_speedup_1_to_2": m1 / m2,
                "ray_speedup_target": 1.8,
                "ray_all_s": {str(k): [round(t, 2) for t in v] for k, v in times.items()},
            }
        )
        ok = ok and m1 / m2 >= 1.8
    if args.real:
        out.update(real_overhead())
    out.update(
        cpu_count=os.cpu_count(),
        load_average_before=load_before,
        load_average_after=os.getloadavg(),
        ok=ok,
    )
    print(json.dumps(out))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
