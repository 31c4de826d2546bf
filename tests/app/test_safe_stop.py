"""Every way out of a run is a safe stop: SIGTERM, SIGHUP (like SIGINT), an exception.

Each test runs ``cabletouch run`` in a subprocess, on the simulated cell or on a cell
whose arm is the MotoROS client talking to the FS100 emulator (``arm.backend:
emulated-motoros``), and reads the run record it leaves.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from app.record.store import load_record
from robot.interfaces import MotionStatus

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow

# raises inside the tick loop after 150 ticks, then runs the CLI as usual
_RAISING = """
import sys, py_trees
from app.cli import main
_tick = py_trees.trees.BehaviourTree.tick
def tick(self, *a, **k):
    if self.count >= 150:
        raise RuntimeError("injected fault in the tick loop")
    return _tick(self, *a, **k)
py_trees.trees.BehaviourTree.tick = tick
sys.exit(main(sys.argv[1:]))
"""


def _config(tmp_path: Path, arm_backend: str) -> Path:
    data = yaml.safe_load((ROOT / "config" / "cell.sim.yaml").read_text())
    data["arm"]["backend"] = arm_backend
    path = tmp_path / f"cell.{arm_backend}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _start(tmp_path: Path, arm_backend: str, code: str | None = None):
    out = tmp_path / "run"
    args = [
        "-q",
        "run",
        "--scene",
        "cs2_clear",
        "--out",
        str(out),
        "--config",
        str(_config(tmp_path, arm_backend)),
    ]
    cmd = [sys.executable, "-c", code, *args] if code else [sys.executable, "-m", "app.cli", *args]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    return proc, out


def _wait_exploring(proc, out: Path, timeout_s: float = 150.0, touches: int = 0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ev, tl = out / "events.jsonl", out / "touches.jsonl"
        felt = tl.exists() and tl.read_text().count("\n") >= touches
        if ev.exists() and "explore_start" in ev.read_text() and felt:
            return
        if proc.poll() is not None:
            pytest.fail(f"the run ended before exploring: {proc.communicate()[1][-2000:]}")
        time.sleep(0.05)
    pytest.fail("the run never started exploring")


def _finish(proc, timeout_s: float = 120.0) -> str:
    try:
        _, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
    return err


def _assert_stopped_and_retracted(out: Path, still_rad_s: float):
    rec = load_record(out)
    assert rec.complete
    stop = [e for e in rec.events if e["kind"] == "safe_stop"]
    assert stop, "no safe_stop event"
    assert stop[0]["retract"] == MotionStatus.SUCCEEDED
    assert stop[0]["max_joint_speed"] < still_rad_s  # the arm is at rest
    return rec


@pytest.mark.parametrize(
    "sig, code, name", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGHUP, 129, "SIGHUP")]
)
def test_a_stop_signal_stops_retracts_and_closes_the_record(tmp_path, sig, code, name):
    proc, out = _start(tmp_path, "sim")
    _wait_exploring(proc, out, touches=2)
    os.kill(proc.pid, sig)
    err = _finish(proc)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    rec = _assert_stopped_and_retracted(out, 1e-6)
    assert rec.result["status"] == "interrupted"
    # issue 13: an interrupted run's result counted 0 touches while touches.jsonl held 3
    assert rec.result["touches"] == len(rec.touches) >= 2
    assert rec.events[-1] == {
        "kind": "end",
        "status": "interrupted",
        "reason": f"interrupted by {name}",
    }


def test_sigterm_on_the_motoros_cell_stops_the_fs100_and_retracts(tmp_path):
    proc, out = _start(tmp_path, "emulated-motoros")
    _wait_exploring(proc, out)
    os.kill(proc.pid, signal.SIGTERM)
    err = _finish(proc)
    assert proc.returncode == 143, err
    rec = _assert_stopped_and_retracted(out, 1e-3)
    assert rec.result["status"] == "interrupted"
    assert rec.events[-1]["reason"] == "interrupted by SIGTERM"


@pytest.mark.parametrize("arm_backend", ["sim", "emulated-motoros"])
def test_an_exception_in_the_tick_loop_stops_retracts_and_fails_the_run(tmp_path, arm_backend):
    proc, out = _start(tmp_path, arm_backend, code=_RAISING)
    err = _finish(proc, timeout_s=240.0)
    assert proc.returncode == 1, err
    rec = _assert_stopped_and_retracted(out, 1e-6 if arm_backend == "sim" else 1e-3)
    assert rec.result["status"] == "failed"
    assert rec.result["reason"] == "RuntimeError: injected fault in the tick loop"
    assert rec.events[-1]["status"] == "failed"
