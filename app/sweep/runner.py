"""Running a sweep: plan, skip the runs the table holds, run the rest, append each row.

The driver alone writes the table (as each run comes back), so workers need no access to
the sweep folder's table and a killed sweep loses at most the runs in flight.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.sweep.engines import Engine, Worker
from app.sweep.plan import plan_jobs
from app.sweep.progress import SweepProgress
from app.sweep.spec import SpecError, SweepSpec
from app.sweep.table import ResultsTable, table_row
from app.sweep.worker import run_sweep_job

log = logging.getLogger(__name__)


@dataclass
class SweepOutcome:
    planned: int
    skipped: int
    ran: int = 0
    failed: int = 0
    errors: list[dict[str, Any]] = field(default_factory=list)


def run_spec(
    spec: SweepSpec,
    out_dir: str | Path,
    engine: Engine,
    resume: bool = False,
    worker: Worker = run_sweep_job,
    show_progress: bool | None = None,
    builtin: Any = None,
    run_dir: Any = None,
    retry_failed: bool = False,
) -> SweepOutcome:
    """Run every job of ``spec`` not yet in ``out_dir``'s table; rows appended as they finish.

    Without ``resume`` a folder that already holds rows is refused (:class:`SpecError`).
    ``builtin`` lists the built-in scenes (tests), ``run_dir(job)`` names a run's record
    folder under ``out_dir/runs`` (default: its run key); ``retry_failed`` runs again the
    jobs whose row is ``failed`` (a crashed node, a killed worker).
    """
    from app.record.store import git_commit

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise SpecError(f"--out {out} is a file, not a sweep folder")
    if out.is_dir() and any(out.iterdir()) and not _is_sweep(out):
        raise SpecError(
            f"--out {out} holds files but no sweep (no spec.json): give a new or empty folder"
        )
    if resume and not _is_sweep(out):  # a mistyped --out must not start a sweep from zero
        raise SpecError(
            f"--resume: {out} holds no sweep (no spec.json): drop --resume to start one"
        )
    table = ResultsTable(out)
    have = table.keys()
    if have and not resume:
        raise SpecError(
            f"{out} already holds {len(have)} run(s): pass --resume to go on, or another --out"
        )
    if resume:  # a row the killed sweep was writing: never whole, its run is done again
        table.discard_partial()
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        jobs = plan_jobs(spec, out, builtin, run_dir)
    except BaseException:
        if created:  # a spec refused while planning leaves nothing behind
            shutil.rmtree(out, ignore_errors=True)
        raise
    (out / "spec.json").write_text(json.dumps(spec.model_dump(mode="json"), indent=1) + "\n")
    (out / "plan.json").write_text(
        json.dumps(
            [{k: j[k] for k in ("run_key", "id", "arm", "arm_kind", "overrides")} for j in jobs],
            indent=0,
        )
        + "\n"
    )
    if retry_failed:  # their rows are replaced (atomically) as the runs finish again
        have -= {r["run_key"] for r in table.rows() if r["status"] == "failed"}
    todo = [j for j in jobs if j["run_key"] not in have]
    outcome = SweepOutcome(planned=len(jobs), skipped=len(jobs) - len(todo))
    commit = git_commit()

    with SweepProgress(len(todo), outcome.skipped, show=show_progress) as progress:

        def on_row(job: dict[str, Any], row: dict[str, Any]) -> None:
            table.append(table_row(job, row, engine.name, commit))
            status = str(row.get("status"))
            outcome.ran += 1
            if status in ("failed", "error"):
                outcome.failed += status == "failed"
                outcome.errors.append(
                    {"id": job["id"], "status": status, "reason": row.get("reason")}
                )
            progress.finished(job["id"], status)

        if todo:
            engine.run(todo, worker, on_row)
    return outcome


def _is_sweep(out: Path) -> bool:
    """Whether a folder holds a sweep (its spec, table or planned configs)."""
    return any((out / name).exists() for name in ("spec.json", "rows", "configs"))
