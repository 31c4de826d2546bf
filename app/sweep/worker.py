"""The sweep's job function: ``app.bench.run_job`` on a self-contained job.

A job carries its effective configuration and (for file and random scenes) its scene as
YAML text; on a worker that does not share the planning machine's disk they are written
where the job names them before the bench worker runs, so the same job runs anywhere.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any


def _ensure_file(path: str, text: str | None) -> None:
    p = Path(path)
    if text is None or (p.is_file() and p.read_text() == text):
        return
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, p)  # atomic: two workers of the same arm never see half a file


def materialize(job: dict[str, Any]) -> None:
    """Write the job's configuration and scene files if this machine lacks them."""
    if job.get("config"):
        _ensure_file(job["config"], job.get("config_yaml"))
    if job.get("scene_yaml") is not None:
        _ensure_file(job["scene"], job["scene_yaml"])


def set_aside(out_dir: str | Path) -> Path | None:
    """Move the record folder of a run that never got its row (its sweep was killed, or its
    worker died and this is the retry) to ``<name>.interrupted-<UTC time>``, kept readable
    beside the new one; None when there is none."""
    p = Path(out_dir)
    if not p.exists():
        return None
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
    aside = p.with_name(f"{p.name}.interrupted-{stamp}")
    n = 1
    while aside.exists():
        aside, n = p.with_name(f"{p.name}.interrupted-{stamp}-{n}"), n + 1
    p.rename(aside)
    return aside


def run_sweep_job(job: dict[str, Any]) -> dict[str, Any]:
    """Run one job of a sweep with the real runner; the bench's row (never raises).

    A job runs only when the table has no row for it, so a record already in its folder is
    a run that was cut off: it is set aside (:func:`set_aside`), not refused."""
    from app.bench import run_job

    materialize(job)
    set_aside(job["out_dir"])
    return run_job(job)
