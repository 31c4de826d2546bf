"""Faults in the simulated cell, end to end: sensor stalls, unreachable points, SIGINT."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from app.record.store import load_record
from app.runner import RunOptions, run_reconstruction
from robot.interfaces import MotionResult, MotionStatus, SensorUnavailable
from robot.motion import DoneHandle


class StallingSensor:
    """Wraps a tactile sensor; from its first re-bias on, it is down while the pad stays there.

    The pad is re-biased in the air before every touch, so the stall hits the
    first touch of the first exploration and every retry of it; once the pad
    has moved on (more than ``radius_m`` away: the next endpoint) it is back.
    """

    def __init__(self, inner, pad_position, radius_m: float = 0.03) -> None:
        self.inner, self.pad_position, self.radius_m = inner, pad_position, radius_m
        self.where: np.ndarray | None = None
        self.since = 0.0
        self.stalled_reads = 0

    def _stalled(self) -> bool:
        return (
            self.where is not None
            and np.linalg.norm(self.pad_position() - self.where) < self.radius_m
        )

    def latest(self):
        if self._stalled():
            self.stalled_reads += 1
            return SensorUnavailable(since=self.since, reason="serial stall (injected)")
        return self.inner.latest()

    def frames_since(self, t):
        return [] if self._stalled() else self.inner.frames_since(t)

    def compute_bias(self):
        if self.where is None:
            self.where = self.pad_position()
        if self._stalled():
            self.stalled_reads += 1
            raise TimeoutError("tactile sensor unavailable (injected stall)")
        return self.inner.compute_bias()

    def connect(self):
        return self.inner.connect()

    def close(self):
        return self.inner.close()

    def __getattr__(self, name):
        return getattr(self.inner, name)


def _events(outcome, kind):
    return [e for e in load_record(outcome.record_dir).events if e["kind"] == kind]


@pytest.mark.slow
def test_sensor_stall_abandons_the_endpoint_and_the_run_goes_on(tmp_path):
    holder = {}

    def hook(cell):
        # stalls as the first exploration starts, long enough for every retry of one touch
        s = StallingSensor(cell.tactile, lambda: cell.arm.frame_pose("pad")[:3, 3])
        cell.tactile = s
        cell.motion.tactile = s
        holder["sensor"] = s

    outcome = run_reconstruction(
        RunOptions(scene="cs2_clear", out_dir=tmp_path / "run", figures=False), cell_hook=hook
    )
    assert outcome.ok, outcome.reason  # the run continues and completes
    assert holder["sensor"].stalled_reads > 0
    ends = _events(outcome, "explore_end")
    abandoned = [e for e in ends if e["reason"].startswith("abandoned")]
    assert abandoned, ends
    assert any("unavailable" in e["reason"] or "fault" in e["reason"] for e in abandoned)
    # the pad was retracted after the abandoned endpoint
    rec = load_record(outcome.record_dir)
    kinds = [e["kind"] for e in rec.events]
    i = next(
        i
        for i, e in enumerate(rec.events)
        if e["kind"] == "explore_end" and e["reason"].startswith("abandoned")
    )
    assert "retract" in kinds[i:]
    # later endpoints were explored normally after the stall
    assert any(not e["reason"].startswith("abandoned") for e in ends)
    assert outcome.result["touches"] > 0


@pytest.mark.slow
def test_unreachable_exploration_points_are_skipped_with_a_reason(tmp_path):
    def hook(cell):
        """The arm cannot reach y < -0.14 m (as if an obstacle stood there)."""
        mc = cell.motion
        for name in ("move_to", "move_linear"):
            inner = getattr(mc, name)

            def wrapped(T, frame="pad", *a, _inner=inner, **k):
                if frame == "pad" and T[1, 3] < -0.14:
                    return DoneHandle(
                        MotionResult(
                            MotionStatus.UNREACHABLE,
                            "out_of_reach: beyond y -0.14 m",
                            cell.arm.joint_positions(),
                        )
                    )
                return _inner(T, frame, *a, **k)

            setattr(mc, name, wrapped)

    outcome = run_reconstruction(
        RunOptions(scene="cs2_clear", out_dir=tmp_path / "run", figures=False), cell_hook=hook
    )
    assert outcome.ok, outcome.reason
    skipped = _events(outcome, "skip_point")
    assert skipped and all(e["reason"].startswith("unreachable") for e in skipped)
    injected = [e for e in skipped if "beyond y -0.14 m" in e["reason"]]
    assert injected and all(e["point"][1] < -0.135 for e in injected)
    # the run went on past the skipped points: the other ends were explored, models came out
    assert outcome.result["touches"] > 0 and len(outcome.result["cables"]) == 2


@pytest.mark.slow
def test_sigint_stops_the_arm_and_leaves_a_readable_record(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "-q", "run", "--scene", "cs2_clear", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            ev = out / "events.jsonl"
            if ev.exists() and "explore_start" in ev.read_text():
                break
            time.sleep(0.05)
        else:
            pytest.fail("the run never started exploring")
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    rec = load_record(out)
    assert rec.complete and rec.result["status"] == "interrupted"
    stop = [e for e in rec.events if e["kind"] == "safe_stop"]
    assert stop and stop[0]["max_joint_speed"] < 1e-6  # the arm is at rest
    assert stop[0]["retract"] == MotionStatus.SUCCEEDED
    assert rec.events[-1] == {
        "kind": "end",
        "status": "interrupted",
        "reason": "interrupted by the user (SIGINT)",
    }
    json.loads((out / "manifest.json").read_text())
    assert np.isfinite(rec.result["wall_time_s"])


@pytest.mark.slow
def test_paper_descents_stop_on_pad_overload_with_a_named_fault(tmp_path):
    # issue 12: paper-mode Δz steps are plain linear moves; the motion layer watches them
    # like guarded moves. With the pad's limit under one Δz step (1.2 mm < 1.5 mm), steps
    # that would press past it stop with a fault naming the limit; the run goes on.
    limit = 0.0012
    peaks: list[float] = []

    def hook(cell):
        cell.motion.safety.max_pad_deformation = limit
        inner = cell.tactile.latest

        def latest():
            frame = inner()
            if not isinstance(frame, SensorUnavailable):
                peaks.append(float(np.max(frame.deformation_m)))
            return frame

        cell.tactile.latest = latest

    outcome = run_reconstruction(
        RunOptions(scene="cs1_clear", mode="paper", out_dir=tmp_path / "run", figures=False),
        cell_hook=hook,
    )
    assert outcome.ok, outcome.reason
    faults = [e for e in _events(outcome, "failure") if "max_pad_deformation" in e["reason"]]
    assert faults, "no descent was stopped on overload"
    assert all(e["reason"].startswith("fault:") for e in faults)
    # stopped just past the limit (unwatched, before issue 12: 1.64 mm on this run)
    assert max(peaks) < limit + 0.0002
