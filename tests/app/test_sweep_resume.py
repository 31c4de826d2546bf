"""A sweep killed mid-way (SIGKILL of its process group) and started again with --resume does
every run exactly once and loses none; and one real simulated run through the whole path."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from app.cli import main
from app.sweep.table import ResultsTable

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

# the CLI's own entry (parser, spec loader, runner), with the slow fake job function
DRIVER = """
import sys
sys.path[:0] = [{root!r}, {here!r}]
import sweep_fakes
from app.cli import build_parser
args = build_parser().parse_args(sys.argv[1:])
sys.exit(args.func(args, worker=sweep_fakes.slow_worker))
"""


def _driver(*argv: str) -> subprocess.Popen:
    code = DRIVER.format(root=str(ROOT), here=str(HERE))
    return subprocess.Popen(
        [sys.executable, "-c", code, *argv],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def test_sigkill_mid_sweep_then_resume_does_every_run_exactly_once(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        yaml.safe_dump(
            {
                "name": "resume",
                "scenes": {"builtin": ["cs1_clear", "cs2_clear"]},
                "modes": ["paper", "default"],
                "grid": {"parameters.delta_y": [0.02]},
            }
        )
    )
    out = tmp_path / "out"
    args = ["sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress"]
    table = ResultsTable(out)
    proc = _driver(*args)
    deadline = time.monotonic() + 120
    while len(table.keys()) < 3:  # wait for some rows, then kill everything at once
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no rows within 120 s"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = table.keys()
    assert 3 <= len(before) < 8  # 2 arms x 2 scenes x 2 modes
    # a kill in the middle of writing a row leaves its hidden temporary file (under load it
    # happens by itself): planted here so that the case is tested every time
    (out / "rows" / ".killed-mid-write.tmp").write_bytes(b"PAR1\x15\x04")
    assert table.keys() == before  # never read as a row
    starts_before = (out / "starts.log").read_text().split()

    assert main(args) == 2  # without --resume a folder with rows is refused
    assert "pass --resume" in capsys.readouterr().err

    done = _driver(*args, "--resume")
    stdout, err = done.communicate(timeout=300)
    assert done.returncode == 0, err.decode()
    assert f"8 run(s) planned, {len(before)} already in the table".encode() in stdout
    rows = table.rows()
    keys = [r["run_key"] for r in rows]
    assert len(rows) == 8 and len(set(keys)) == 8  # every run, each once
    assert all(r["status"] == "completed" for r in rows)
    restarted = (out / "starts.log").read_text().split()[len(starts_before) :]
    assert not set(restarted) & before  # nothing already in the table ran again
    assert not list((out / "rows").glob(".*"))  # no temporary file left behind


@pytest.mark.slow
def test_one_real_simulated_run_through_the_whole_path(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "real.yaml"
    spec.write_text(
        yaml.safe_dump({"name": "real", "scenes": {"builtin": ["cs1_clear"]}, "modes": ["default"]})
    )
    out = tmp_path / "out"
    rc = main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    (row,) = ResultsTable(out).rows()
    assert row["status"] == "completed" and row["mode"] == "default"
    assert row["completeness"] > 0.9 and row["topology_ok"] is True
    assert 0 < row["icp_rmse_m"] < 0.005 and row["touches"] > 0 and row["robot_time_s"] > 0
    assert (Path(row["record"]) / "result.json").is_file()


def test_workers_exit_when_the_sweep_process_is_killed_alone(tmp_path: Path) -> None:
    """SIGKILL of the sweep's process only (not its group): its workers leave within seconds
    instead of running their jobs on for nobody."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        yaml.safe_dump(
            {
                "name": "orphans",
                "scenes": {"builtin": ["cs1_clear", "cs2_clear"]},
                "modes": ["default"],
            }
        )
    )
    out = tmp_path / "out"
    code = DRIVER.format(root=str(ROOT), here=str(HERE)).replace("slow_worker", "hanging_worker")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            code,
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "2",
            "--no-progress",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "pids").glob("*"))) < 2 if (out / "pids").is_dir() else True:
            assert proc.poll() is None and time.monotonic() < deadline, "workers never started"
            time.sleep(0.05)
        workers = [int(p.name) for p in (out / "pids").iterdir()]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 15
        alive = workers
        while alive and time.monotonic() < deadline:
            time.sleep(0.1)
            alive = [w for w in workers if _alive(w)]
        assert not alive, f"workers {alive} still run after their sweep was killed"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        for w in [int(p.name) for p in (out / "pids").glob("*")]:
            if _alive(w):
                os.kill(w, signal.SIGKILL)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:  # a zombie has exited
        return fh.read().split(")")[-1].split()[0] != "Z"
