"""``cabletouch sweep`` at the door: bad arguments are one line and exit 2; --retry-failed."""

from __future__ import annotations

from pathlib import Path

import pytest
import sweep_fakes
import yaml

from app.cli import build_parser, main
from app.sweep.table import ResultsTable


def _spec(tmp_path: Path) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "name": "cli",
                "modes": ["default"],
                "scenes": {"builtin": ["cs1_clear", "cs1_occluded", "cs2_clear", "cs2_occluded"]},
            }
        )
    )
    return p


def _run(argv: list[str], worker) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args, worker=worker)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--workers", "0"], "--workers must be >= 1 (got 0)"),
        (["--address", "auto"], "--address is for the ray engine"),
        (["--resume"], "--resume needs the sweep's folder: --out DIR"),
        (["--out", "X", "--retry-failed"], "--retry-failed goes with --resume"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(
    tmp_path: Path, capsys, extra: list[str], needle: str
) -> None:
    assert main(["sweep", str(_spec(tmp_path)), *extra]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_missing_spec_is_named(tmp_path: Path, capsys) -> None:
    assert main(["sweep", str(tmp_path / "nope.yaml")]) == 2
    assert "sweep spec not found" in capsys.readouterr().err


def test_retry_failed_runs_the_failed_jobs_again(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    argv = ["sweep", str(_spec(tmp_path)), "--out", str(out), "--workers", "2", "--no-progress"]
    assert _run(argv, sweep_fakes.crashing_worker) == 1
    err = capsys.readouterr().err
    assert "cs1_clear/default: failed: ValueError: bad job on purpose" in err
    assert sorted(r["status"] for r in ResultsTable(out).rows()) == [
        "completed",
        "completed",
        "failed",
        "failed",
    ]
    assert _run(argv + ["--resume"], sweep_fakes.fast_worker) == 0  # failed rows are kept
    assert "4 already in the table, 0 ran" in capsys.readouterr().out
    assert _run(argv + ["--resume", "--retry-failed"], sweep_fakes.fast_worker) == 0
    assert "2 already in the table, 2 ran (0 failed)" in capsys.readouterr().out
    rows = ResultsTable(out).rows()
    assert len(rows) == 4 and all(r["status"] == "completed" for r in rows)


def test_resume_on_a_folder_without_a_sweep_is_refused_and_starts_nothing(
    tmp_path: Path, capsys
) -> None:
    out = tmp_path / "typo"
    argv = ["sweep", str(_spec(tmp_path)), "--out", str(out), "--resume", "--no-progress"]
    assert _run(argv, sweep_fakes.fast_worker) == 2
    err = capsys.readouterr().err
    assert f"--resume: {out} holds no sweep (no spec.json)" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
