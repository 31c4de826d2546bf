"""Issue 13's contract on the commands added after it: ``sweep`` specs and folders and
``sweep report`` on a damaged table. Each bad input is one line, exit 2, at once, and
leaves nothing that passes for a result."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import sweep_fakes
import yaml

from app.cli import main
from app.sweep.runner import run_spec
from app.sweep.spec import validate_spec


def _one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


def _spec(tmp_path: Path, **extra) -> Path:
    data = {"name": "h", "scenes": {"builtin": ["cs1_clear"]}, "modes": ["default"], **extra}
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


class InlineEngine:
    """Runs each job in this process (the engines are tested elsewhere)."""

    name = "inline"

    def run(self, jobs, worker, on_row) -> None:
        for job in jobs:
            on_row(job, worker(job))


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (
            {
                "sample": {
                    "n": 2,
                    "keys": {"parameters.theta_deg": {"low": float("nan"), "high": 4}},
                }
            },
            "sample.keys.parameters.theta_deg.low: Input should be a finite number",
        ),
        (
            {
                "sample": {
                    "n": 2,
                    "keys": {"parameters.theta_deg": {"low": 1, "high": float("inf")}},
                }
            },
            "sample.keys.parameters.theta_deg.high: Input should be a finite number",
        ),
        (
            {
                "grid": {
                    "parameters.delta_y": [0.005 + i * 1e-5 for i in range(1000)],
                    "parameters.theta_deg": [5.0 + i * 0.01 for i in range(1000)],
                }
            },
            "the spec plans 1,000,001 runs",
        ),
        (
            {"seeds": list(range(1000)), "scenes": {"random": {"count": 1000}}},
            "plans 1,000,000 runs",
        ),
    ],
    ids=["nan-range", "inf-range", "million-arm-grid", "million-runs"],
)
def test_a_bad_spec_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, extra, fragment):
    out = tmp_path / "out"
    assert main(["sweep", str(_spec(tmp_path, **extra)), "--out", str(out)]) == 2
    assert fragment in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_a_binary_or_broken_spec_is_named(tmp_path, capsys):
    blob = tmp_path / "blob.yaml"
    blob.write_bytes(bytes(range(256)) * 4)
    assert main(["sweep", str(blob), "--out", str(tmp_path / "o")]) == 2
    assert "blob.yaml: a binary file" in _one_line(capsys.readouterr().err)
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [x\n")
    assert main(["sweep", str(broken), "--out", str(tmp_path / "o")]) == 2
    assert "broken.yaml: not valid YAML at line 2" in _one_line(capsys.readouterr().err)


def test_an_arm_refused_while_planning_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "out"
    spec = _spec(tmp_path, grid={"parameters.delta_y": [-1.0]})
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    assert "parameters.delta_y: Input should be greater than 0" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("resume", [[], ["--resume"]], ids=["fresh", "resume"])
def test_a_foreign_folder_or_a_file_as_out_is_refused_untouched(tmp_path, capsys, resume):
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "holiday.jpg").write_bytes(b"\xff\xd8")
    spec = str(_spec(tmp_path))
    assert main(["sweep", spec, "--out", str(foreign), *resume]) == 2
    assert "holds files but no sweep" in _one_line(capsys.readouterr().err)
    assert [p.name for p in foreign.iterdir()] == ["holiday.jpg"]
    assert main(["sweep", spec, "--out", str(foreign / "holiday.jpg"), *resume]) == 2
    assert "is a file, not a sweep folder" in _one_line(capsys.readouterr().err)


@pytest.fixture(scope="module")
def reported(tmp_path_factory) -> Path:
    """A finished sweep (fake jobs) with its report, built once."""
    out = tmp_path_factory.mktemp("swept") / "sweep"
    spec = validate_spec(
        {
            "name": "h",
            "scenes": {"builtin": ["cs1_clear", "cs2_clear"]},
            "modes": ["default"],
            "grid": {"parameters.delta_y": [0.005, 0.02]},
        }
    )
    run_spec(spec, out, InlineEngine(), worker=sweep_fakes.fast_worker, show_progress=False)
    assert main(["sweep", "report", str(out)]) == 0
    assert (out / "report.md").is_file() and any((out / "figures").iterdir())
    return out


@pytest.fixture()
def swept(reported, tmp_path) -> Path:
    return Path(shutil.copytree(reported, tmp_path / "sweep"))


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [
        (
            lambda out: _first_row(out).write_bytes(_first_row(out).read_bytes()[:100]),
            ".parquet: damaged results row",
        ),
        (lambda out: _first_row(out).write_bytes(b""), ".parquet: damaged results row"),
        (lambda out: (out / "spec.json").write_text("{"), "spec.json: damaged"),
        (lambda out: (out / "plan.json").write_bytes(b"\xff\xfe"), "plan.json: damaged"),
    ],
    ids=["truncated-row", "empty-row", "spec-json", "plan-json"],
)
def test_report_on_a_damaged_sweep_exits_2_and_leaves_no_stale_report(
    swept, capsys, damage, fragment
):
    capsys.readouterr()
    damage(swept)
    assert main(["sweep", "report", str(swept)]) == 2
    assert fragment in _one_line(capsys.readouterr().err)
    assert not (swept / "report.md").exists() and not (swept / "figures").exists()


def _first_row(out: Path) -> Path:
    return sorted((out / "rows").glob("*.parquet"))[0]
