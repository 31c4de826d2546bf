"""A job whose record folder already holds a cut-off run (its sweep was killed, or its worker
died and this is the retry) runs again, and the cut-off record is kept beside it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import app.bench
from app.sweep.worker import run_sweep_job, set_aside


def _cut_off_record(folder: Path) -> None:
    folder.mkdir(parents=True)
    (folder / "manifest.json").write_text(json.dumps({"scene": "cs1_clear"}))
    (folder / "events.jsonl").write_text('{"t": 0.0, "event": "start"}\n')


def test_a_cut_off_record_is_set_aside_and_the_job_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "runs" / "abc123"
    _cut_off_record(out)
    seen: list[bool] = []

    def fake_run_job(job: dict[str, Any]) -> dict[str, Any]:
        seen.append(Path(job["out_dir"]).exists())  # the runner would refuse an old record
        Path(job["out_dir"]).mkdir()
        return {"status": "completed"}

    monkeypatch.setattr(app.bench, "run_job", fake_run_job)
    row = run_sweep_job({"out_dir": str(out), "config": None, "scene_yaml": None})
    assert row == {"status": "completed"} and seen == [False]
    (aside,) = [p for p in (tmp_path / "runs").iterdir() if p.name != "abc123"]
    assert aside.name.startswith("abc123.interrupted-")
    assert json.loads((aside / "manifest.json").read_text()) == {"scene": "cs1_clear"}
    assert (aside / "events.jsonl").read_text().startswith('{"t": 0.0')


def test_set_aside_never_overwrites_an_earlier_cut_off_record(tmp_path: Path) -> None:
    out = tmp_path / "abc123"
    names = set()
    for _ in range(3):  # three cut-offs within the same second
        _cut_off_record(out)
        aside = set_aside(out)
        assert aside is not None and not out.exists()
        names.add(aside.name)
    assert len(names) == 3
    assert set_aside(out) is None  # nothing there: nothing moved
