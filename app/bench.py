"""The scene sweep behind ``cabletouch bench``: plan, run (in processes), aggregate, write.

* :func:`plan_jobs` lists the jobs: the four case studies, the stress scenes
  (every other built-in scene) and N seeded random scenes (written as YAML
  into the bench folder), each in both modes. A job is a plain ``dict``.
* :func:`run_job` is the per-scene worker: a module-level function from a
  plain dict job to a plain dict row (JSON types only), so a cluster scheduler
  could run it later as it is.
* :func:`run_sweep` runs the jobs on a ``ProcessPoolExecutor`` with a
  ``rich`` progress bar; the rows come back in job order.
* :func:`summarize` takes per mode the median of every figure, and the
  default/paper ratio of the medians over the scenes both modes measured.
* :func:`write_bench_json` / :func:`write_bench_md` write ``bench.json`` and
  ``bench.md`` (the README's table: the case studies in both modes next to the
  paper's ICP RMSE, the summary, the machine and the git commit).
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

CASE_STUDIES: tuple[str, ...] = ("cs1_clear", "cs1_occluded", "cs2_clear", "cs2_occluded")
MODES: tuple[str, ...] = ("paper", "default")
DEFAULT_RANDOM = 20
DEFAULT_JOBS = 2
RANDOM_SEED_BASE = 1000

# The seed paper's Table (ICP RMSE of the occluded situation (ii) against the
# dense cloud of situation (i)); per cable in the order of the scene's cables.
PAPER_ICP_RMSE_M: dict[str, tuple[float, ...]] = {
    "cs1_occluded": (0.00174,),
    "cs2_occluded": (0.00650, 0.00459),  # black cable, blue cable
}

# hidden parts split by what a pad could reach: feelable (under a see-through occluder, or
# in the open and missed by vision) and solid (under a solid occluder); the goal figure is
# feelable_completeness, the share of what a camera or a pad could reach
METRIC_FIELDS: tuple[str, ...] = (
    "icp_rmse_m",
    "centerline_mean_m",
    "hausdorff_m",
    "completeness",
    "feelable_completeness",
    "hidden_feelable_completeness",
    "hidden_solid_completeness",
    "topology_ok",
    "topology_feelable_ok",
)
# the yes/no figures: their medians are fractions of runs that are right
BOOL_FIELDS: tuple[str, ...] = ("topology_ok", "topology_feelable_ok")
RUN_FIELDS: tuple[str, ...] = ("touches", "robot_time_s", "wall_time_s")
FIELDS: tuple[str, ...] = METRIC_FIELDS + RUN_FIELDS
# which way is better, for the summary's reading
HIGHER_IS_BETTER = frozenset(
    {
        "completeness",
        "feelable_completeness",
        "hidden_feelable_completeness",
        "hidden_solid_completeness",
        "topology_ok",
        "topology_feelable_ok",
    }
)


class BenchError(ValueError):
    """Bad bench input (an argument or a scene); the message names it."""


# -- planning -------------------------------------------------------------
def _builtin_scenes() -> list[str]:
    from robot.sim.scene import list_scenes

    return list_scenes()


def plan_jobs(
    out_dir: str | Path,
    quick: bool = False,
    random_n: int = DEFAULT_RANDOM,
    modes: Sequence[str] = MODES,
    config: str | Path | None = None,
    seed_base: int = RANDOM_SEED_BASE,
    scenes: Callable[[], list[str]] = _builtin_scenes,
    make_random: Callable[[int, Path], Path] | None = None,
) -> list[dict[str, Any]]:
    """The jobs of one sweep, in the order the tables list them.

    ``quick`` keeps the case studies only. Random scene ``k`` has seed
    ``seed_base + k`` and is written to ``<out_dir>/scenes/random_<seed>.yaml``.
    """
    if random_n < 0:
        raise BenchError(f"--random must be >= 0 (got {random_n})")
    for m in modes:
        if m not in MODES:
            raise BenchError(f"unknown mode {m!r} (modes: {', '.join(MODES)})")
    out = Path(out_dir)
    builtin = scenes()
    missing = [s for s in CASE_STUDIES if s not in builtin]
    if missing:
        raise BenchError(f"case-study scene(s) not built in: {', '.join(missing)}")
    entries: list[tuple[str, str, str]] = [(s, s, "case") for s in CASE_STUDIES]
    if not quick:
        entries += [(s, s, "stress") for s in builtin if s not in CASE_STUDIES]
        make = make_random or write_random_scene
        for k in range(random_n):
            seed = seed_base + k
            path = make(seed, out / "scenes")
            entries.append((str(path), f"random_{seed}", "random"))
    jobs = []
    for scene, label, kind in entries:
        for mode in modes:
            jobs.append(
                {
                    "id": f"{label}/{mode}",
                    "scene": scene,
                    "label": label,
                    "kind": kind,
                    "mode": mode,
                    "seed": None,  # None: the configuration's sim.seed
                    "config": None if config is None else str(config),
                    "out_dir": str(out / "runs" / f"{label}-{mode}"),
                }
            )
    return jobs


def write_random_scene(seed: int, folder: Path) -> Path:
    """Write ``robot.sim.random_scene.generate(seed)`` as YAML and return its path."""
    from robot.sim.random_scene import generate as random_scene
    from robot.sim.scene import save_scene

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"random_{seed}.yaml"
    save_scene(random_scene(seed), path)
    return path


# -- the worker -------------------------------------------------------------
def empty_row(job: dict[str, Any]) -> dict[str, Any]:
    """A row with every field of the tables, all unknown."""
    row: dict[str, Any] = {k: job.get(k) for k in ("id", "label", "kind", "mode", "scene")}
    row.update({f: None for f in FIELDS})
    row.update(
        {
            "cable_count": None,
            "icp_rmse_per_cable_m": None,
            "status": "error",
            "reason": "",
            "record": job.get("out_dir"),
        }
    )
    return row


def row_from_result(job: dict[str, Any], result: dict[str, Any] | None) -> dict[str, Any]:
    """The table row of one run's ``result.json`` (missing figures stay ``None``)."""
    row = empty_row(job)
    if not result:
        row["reason"] = "the run wrote no result"
        return row
    metrics = result.get("metrics") or {}
    for f in METRIC_FIELDS:
        row[f] = _plain(metrics.get(f))
    row["cable_count"] = _plain(metrics.get("cable_count"))
    row["touches"] = _plain(result.get("touches"))
    row["robot_time_s"] = _plain(result.get("robot_time_s"))
    row["wall_time_s"] = _plain(result.get("wall_time_s"))
    per_cable = metrics.get("per_cable") or [
        c.get("metrics") or {} for c in result.get("cables") or []
    ]
    icps = [_plain(m.get("icp_rmse_m")) for m in per_cable if isinstance(m, dict)]
    row["icp_rmse_per_cable_m"] = icps if icps and all(v is not None for v in icps) else None
    row["status"] = str(result.get("status", "unknown"))
    row["reason"] = str(result.get("reason") or "")
    return row


def _plain(v: Any) -> Any:
    """JSON-safe scalars: numpy numbers to Python, NaN to None."""
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Run one scene in one mode with the real runner; return its table row.

    Never raises: an exception becomes a row with status ``error`` and the
    exception as the reason. Wall time is the runner's own when it reports one.
    The run's report is written without figures (the bench and sweep outputs use
    none of them) unless the job says ``"figures": true``.
    """
    import py_trees

    from app.runner import RunOptions, run_reconstruction

    py_trees.blackboard.Blackboard.clear()  # a worker process runs many jobs
    start = time.perf_counter()
    try:
        outcome = run_reconstruction(
            RunOptions(
                scene=job["scene"],
                mode=job["mode"],
                config=Path(job["config"]) if job.get("config") else None,
                out_dir=Path(job["out_dir"]),
                seed=job.get("seed"),
                figures=bool(job.get("figures", False)),
            )
        )
    except Exception as err:
        row = empty_row(job)
        row["reason"] = f"{type(err).__name__}: {err}"
        row["wall_time_s"] = time.perf_counter() - start
        return row
    finally:
        py_trees.blackboard.Blackboard.clear()
    row = row_from_result(job, outcome.result)
    row["record"] = str(outcome.record_dir)
    if row["wall_time_s"] is None:
        row["wall_time_s"] = time.perf_counter() - start
    return row


# -- running ----------------------------------------------------------------
def run_sweep(
    jobs: Sequence[dict[str, Any]],
    worker: Callable[[dict[str, Any]], dict[str, Any]] = run_job,
    max_workers: int = DEFAULT_JOBS,
    show_progress: bool = True,
    console: Any = None,
) -> list[dict[str, Any]]:
    """Run every job in worker processes; rows in job order.

    ``console`` is the ``rich`` console of the progress bar (stderr's by default).

    A worker that raises gives an ``error`` row naming the exception. A
    worker process that dies breaks the pool for every job in flight: those
    jobs are run again, each alone in a fresh process, so only the job that
    really kills its process ends as an ``error`` row. The sweep goes on.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    if max_workers < 1:
        raise BenchError(f"--jobs must be >= 1 (got {max_workers})")
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    columns = (
        TextColumn("bench"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.description}"),
    )
    if console is None:
        from rich.console import Console

        console = Console(stderr=True)
    with Progress(
        *columns, console=console, disable=not show_progress, transient=False
    ) as progress:
        task = progress.add_task("", total=len(jobs))

        def done(i: int, row: dict[str, Any]) -> None:
            rows[i] = row
            progress.update(task, advance=1, description=f"{jobs[i]['id']}: {row.get('status')}")

        broken = _run_pool(jobs, submission_order(jobs), worker, max_workers, done)
        for i in broken:  # isolate: one fresh process per job whose pool broke
            again = _run_pool(jobs, [i], worker, 1, done)
            for j in again:
                row = empty_row(jobs[j])
                row["reason"] = "worker process died (killed or crashed)"
                done(j, row)
    return [r for r in rows if r is not None]


def submission_order(jobs: Sequence[dict[str, Any]]) -> list[int]:
    """Job indices, the slow ones first (paper mode's stepwise descents take longest), so
    the pool is not left waiting on one long run at the end."""
    return sorted(range(len(jobs)), key=lambda i: (jobs[i].get("mode") != "paper", i))


def _run_pool(
    jobs: Sequence[dict[str, Any]],
    indices: Iterable[int],
    worker: Callable[[dict[str, Any]], dict[str, Any]],
    max_workers: int,
    done: Callable[[int, dict[str, Any]], None],
) -> list[int]:
    """Run some jobs on one pool; returns the indices whose process pool broke."""
    from concurrent.futures.process import BrokenProcessPool

    broken: list[int] = []
    with ProcessPoolExecutor(max_workers=max_workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(worker, dict(jobs[i])): i for i in indices}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                row = fut.result()
            except BrokenProcessPool:
                broken.append(i)
                continue
            except Exception as err:  # the worker raised
                row = empty_row(jobs[i])
                row["reason"] = f"worker failed: {type(err).__name__}: {err}"
            done(i, row)
    return sorted(broken)


# -- aggregation ------------------------------------------------------------
def _number(v: Any) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float) and math.isfinite(v):
        return float(v)
    return None


def _median(values: Iterable[float]) -> float | None:
    vals = list(values)
    return statistics.median(vals) if vals else None


def summarize(rows: Sequence[dict[str, Any]], modes: Sequence[str] = MODES) -> dict[str, Any]:
    """Medians per mode and default/paper ratios, over the runs each figure was measured in.

    A ratio (and difference) uses only the scenes where *both* modes measured
    that figure (the side-by-side comparison). The yes/no figures (``BOOL_FIELDS``:
    ``topology_ok``, ``topology_feelable_ok``) have a ``<field>_fraction`` per mode,
    and their ratio and difference compare the fractions of runs that are right.
    """
    by_mode: dict[str, Any] = {}
    for mode in modes:
        mine = [r for r in rows if r.get("mode") == mode]
        medians = {
            f: _median(v for r in mine if (v := _number(r.get(f))) is not None) for f in FIELDS
        }
        by_mode[mode] = {
            "runs": len(mine),
            "completed": sum(r.get("status") == "completed" for r in mine),
            "medians": medians,
        }
        for f in BOOL_FIELDS:
            yes = [_number(r.get(f)) for r in mine if r.get(f) is not None]
            by_mode[mode][f"{f}_fraction"] = (sum(yes) / len(yes)) if yes else None
    ratios: dict[str, Any] = {}
    if "default" in modes and "paper" in modes:
        index = {(r.get("label"), r.get("mode")): r for r in rows}
        labels = sorted({r.get("label") for r in rows}, key=str)
        for f in FIELDS:
            pairs = [
                (d, p)
                for lab in labels
                if (d := _number(index.get((lab, "default"), {}).get(f))) is not None
                and (p := _number(index.get((lab, "paper"), {}).get(f))) is not None
            ]
            md = _median(d for d, _ in pairs)
            mp = _median(p for _, p in pairs)
            ratio = md / mp if md is not None and mp not in (None, 0.0) else None
            diff = md - mp if md is not None and mp is not None else None
            ratios[f] = {
                "pairs": len(pairs),
                "default_median": md,
                "paper_median": mp,
                "ratio": ratio,
                "difference": diff,
                "higher_is_better": f in HIGHER_IS_BETTER,
            }
            if f in BOOL_FIELDS and pairs:  # a yes/no figure: compare fractions ok
                fd = sum(d for d, _ in pairs) / len(pairs)
                fp = sum(p for _, p in pairs) / len(pairs)
                ratios[f].update(
                    default_fraction_ok=fd,
                    paper_fraction_ok=fp,
                    ratio=fd / fp if fp else None,
                    difference=fd - fp,
                )
    return {"modes": by_mode, "default_over_paper": ratios}


def git_dirty() -> bool | None:
    """Whether tracked files differ from the commit (``None`` outside a git checkout)."""
    import subprocess

    try:
        res = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(res.stdout.strip()) if res.returncode == 0 else None


def machine_info() -> dict[str, Any]:
    """The machine a sweep ran on, and the code it ran."""
    from app.record.store import git_commit

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "git_commit": git_commit(),
        "git_dirty": git_dirty(),
    }


# -- writing ----------------------------------------------------------------
def bench_document(
    rows: Sequence[dict[str, Any]],
    command: str,
    elapsed_s: float,
    machine: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Everything ``bench.json`` holds."""
    return {
        "command": command,
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "elapsed_s": elapsed_s,
        "machine": machine if machine is not None else machine_info(),
        "fields": list(FIELDS),
        "paper_icp_rmse_m": {k: list(v) for k, v in PAPER_ICP_RMSE_M.items()},
        "rows": list(rows),
        "summary": summarize(rows),
    }


def write_bench_json(path: str | Path, doc: dict[str, Any]) -> Path:
    p = Path(path)
    p.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return p


def _mm(v: Any) -> str:
    return "-" if _number(v) is None else f"{v * 1000:.2f}"


def _pct(v: Any) -> str:
    return "-" if _number(v) is None else f"{v * 100:.1f}"


def _s(v: Any) -> str:
    return "-" if _number(v) is None else f"{v:.1f}"


def _int(v: Any) -> str:
    return "-" if _number(v) is None else f"{v:.0f}"


def _topo(v: Any) -> str:
    return "-" if v is None else ("ok" if v else "wrong")


_COLUMNS: tuple[tuple[str, str, Callable[[Any], str]], ...] = (
    ("icp_rmse_m", "ICP RMSE [mm]", _mm),
    ("centerline_mean_m", "centreline mean [mm]", _mm),
    ("hausdorff_m", "Hausdorff [mm]", _mm),
    ("completeness", "complete [%]", _pct),
    ("feelable_completeness", "feelable complete [%]", _pct),
    ("hidden_feelable_completeness", "hidden feelable [%]", _pct),
    ("hidden_solid_completeness", "hidden solid [%]", _pct),
    ("topology_ok", "topology", _topo),
    ("topology_feelable_ok", "topology (ends a pad can reach)", _topo),
    ("touches", "touches", _int),
    ("robot_time_s", "robot time [s]", _s),
    ("wall_time_s", "wall time [s]", _s),
)


def _table(header: Sequence[str], body: Iterable[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return lines


def _paper_cell(label: str) -> str:
    vals = PAPER_ICP_RMSE_M.get(label)
    return " / ".join(f"{v * 1000:.2f}" for v in vals) if vals else "-"


def _ours_per_cable(row: dict[str, Any]) -> str:
    vals = row.get("icp_rmse_per_cable_m")
    return " / ".join(_mm(v) for v in vals) if vals else _mm(row.get("icp_rmse_m"))


def _status(row: dict[str, Any]) -> str:
    st = str(row.get("status"))
    reason = str(row.get("reason") or "").replace("|", "/").replace("\n", " ")
    return st if st == "completed" or not reason else f"{st}: {reason[:80]}"


def case_study_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The README table: the four case studies in both modes next to the paper's ICP RMSE."""
    header = ["scene", "mode", "paper ICP RMSE [mm]", "ours ICP RMSE [mm] (per cable)"]
    header += [title for f, title, _ in _COLUMNS if f != "icp_rmse_m"] + ["status"]
    body = []
    for r in rows:
        if r.get("kind") != "case":
            continue
        cells = [
            str(r.get("label")),
            str(r.get("mode")),
            _paper_cell(str(r.get("label"))),
            _ours_per_cable(r),
        ]
        cells += [fmt(r.get(f)) for f, _, fmt in _COLUMNS if f != "icp_rmse_m"]
        body.append(cells + [_status(r)])
    return _table(header, body)


def summary_table(summary: dict[str, Any]) -> list[str]:
    fmts = {f: fmt for f, _, fmt in _COLUMNS}
    titles = {f: t for f, t, _ in _COLUMNS}
    modes = summary["modes"]
    ratios = summary.get("default_over_paper") or {}
    header = (
        ["figure"]
        + [f"median {m}" for m in modes]
        + ["pairs", "default / paper", "default - paper", "better"]
    )
    body = []
    for f in FIELDS:
        cells = [titles[f]] + [
            fmts[f](modes[m]["medians"].get(f))
            if f not in BOOL_FIELDS
            else _pct(modes[m][f"{f}_fraction"]) + " % ok"
            for m in modes
        ]
        r = ratios.get(f) or {}
        ratio = r.get("ratio")
        diff = r.get("difference")
        diff_s = (
            "-"
            if diff is None
            else (f"{diff * 100:+.1f} pts" if f in BOOL_FIELDS else _signed(fmts[f], diff))
        )
        cells += [
            str(r.get("pairs", "-")),
            "-" if ratio is None else f"{ratio:.2f}",
            diff_s,
            "higher" if f in HIGHER_IS_BETTER else "lower",
        ]
        body.append(cells)
    runs = (
        ["runs (completed)"]
        + [f"{modes[m]['runs']} ({modes[m]['completed']})" for m in modes]
        + ["", "", "", ""]
    )
    return _table(header, body + [runs])


def _signed(fmt: Callable[[Any], str], value: float) -> str:
    text = fmt(abs(value))
    return text if text == "-" else ("-" if value < 0 else "+") + text


def all_runs_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    header = ["scene", "kind", "mode"] + [t for _, t, _ in _COLUMNS] + ["status"]
    body = [
        [str(r.get("label")), str(r.get("kind")), str(r.get("mode"))]
        + [fmt(r.get(f)) for f, _, fmt in _COLUMNS]
        + [_status(r)]
        for r in rows
    ]
    return _table(header, body)


COMPLETENESS_NOTE = (
    "Completeness is the share of the true centreline within 3 mm of the model. Hidden "
    "parts are split by what a pad could reach: *feelable* (under a see-through occluder, "
    "under the upper cable of a crossing, or in the open and missed by vision) and *solid* "
    "(under a solid occluder: no pad can reach it). *Feelable complete* counts all a camera "
    "or a pad could reach (everything but the solid parts): the goal figure."
)

SIM_NOTE = (
    "These figures come from the simulated cell (rendered RGB-D with a noise model, a "
    "contact model of the 6 x 2 pad, a simulated SIA5F on a virtual clock), not from the "
    "paper's real cell. The paper's ICP RMSE registers the reconstruction of the occluded "
    "situation (ii) against the dense segmented cloud of the clear situation (i) on real "
    "cables; ours is measured against the simulator's exact centreline. Robot time is the "
    "virtual clock's time the motions would take on the arm; wall time is this machine's."
)


def render_bench_md(doc: dict[str, Any]) -> str:
    """``bench.md``: case-study table, summary, every run, and where it ran."""
    m = doc["machine"]
    lines = [
        "# cabletouch bench",
        "",
        f"Command: `{doc['command']}`  ",
        f"Date: {doc['date']}; sweep wall time {doc['elapsed_s']:.0f} s  ",
        f"Machine: {m.get('platform')}, {m.get('processor')}, {m.get('cpu_count')} CPU(s), "
        f"Python {m.get('python')}  ",
        f"Git commit: `{m.get('git_commit')}`"
        + (" (with uncommitted changes to tracked files)" if m.get("git_dirty") else ""),
        "",
        "## Case studies, both modes, next to the paper",
        "",
        *case_study_table(doc["rows"]),
        "",
        "The paper's ICP RMSE (its Table II) is for the occluded situation (ii): CS1 1.74 mm; "
        "CS2 6.50 mm (black cable) / 4.59 mm (blue cable).",
        "",
        COMPLETENESS_NOTE,
        "",
        "## Summary",
        "",
        *summary_table(doc["summary"]),
        "",
        "Medians over the runs that measured each figure; *default / paper* is the ratio of "
        "the medians over the scenes both modes measured (side by side in this sweep).",
        "",
        "## Every run",
        "",
        *all_runs_table(doc["rows"]),
        "",
        "## Simulation versus the paper's cell",
        "",
        SIM_NOTE,
        "",
    ]
    return "\n".join(lines)


def write_bench_md(path: str | Path, doc: dict[str, Any]) -> Path:
    p = Path(path)
    p.write_text(render_bench_md(doc))
    return p
