"""Benchmark of the motion layer (not a test): IK time, planning time, exploration step.

Run: ``.venv/bin/python bench/bench_motion.py [--ik-samples 1000]``

Prints the median IK solve time from a near seed (target ≤ 2 ms) and from the
rest posture, the planning time of the trajectory kinds, the robot time of a
typical exploration step (move 10 mm ahead at a safe height, guarded descent
until touch, retract) under the real-cell limits (velocity scaling 0.1), and
the guarded-stop overshoot against descent speed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robot.clock import VirtualClock
from robot.interfaces import TactileFrame
from robot.kinematics import SIA5F
from robot.motion import MotionController
from robot.safety import SafetyEnvelope
from robot.sim.arm import NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES, SimArm
from robot.trajectory import MotionLimits, TrajectoryPlanner

SURFACE_Z = 0.10


class _Surface:
    def __init__(self, arm: SimArm, clock: VirtualClock) -> None:
        self.arm, self.clock = arm, clock

    def latest(self) -> TactileFrame:
        d = max(0.0, SURFACE_Z - self.arm.true_frame_pose("pad")[2, 3])
        m = np.full((6, 2), d)
        return TactileFrame(self.clock.now(), m, m)


def _median_ms(fn, n: int) -> float:
    ts = []
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def bench_ik(k: SIA5F, n: int) -> None:
    rng = np.random.default_rng(0)
    qs = rng.uniform(0.8 * k.lower, 0.8 * k.upper, (n, 7))
    targets = [k.fk(q, "pad") for q in qs]
    seeds = qs + rng.normal(0.0, 0.02, qs.shape)
    near = _median_ms(lambda i: k.ik(targets[i], "pad", q_seed=seeds[i]), n)
    results = [k.ik(targets[i], "pad") for i in range(min(n, 300))]
    cold = _median_ms(lambda i: k.ik(targets[i], "pad"), min(n, 300))
    ok = np.mean([r.ok for r in results])
    print(f"IK median from a near seed (0.02 rad): {near:.3f} ms  (target <= 2 ms, n = {n})")
    print(f"IK median from the rest posture:       {cold:.3f} ms  (solved {ok:.1%})")


def bench_planning(k: SIA5F) -> None:
    p = TrajectoryPlanner(k, MotionLimits(velocity_scaling=0.1))
    rng = np.random.default_rng(1)
    goals = np.clip(NOMINAL_Q_HOME + rng.uniform(-0.5, 0.5, (50, 7)), k.lower, k.upper)
    p2p = _median_ms(lambda i: p.point_to_point(NOMINAL_Q_HOME, goals[i]), 50)
    T = k.fk(NOMINAL_Q_HOME, "pad")
    ahead = T.copy()
    ahead[:3, 3] += T[:3, 1] * 0.01
    down = T.copy()
    down[2, 3] -= 0.03
    line = _median_ms(lambda i: p.line(NOMINAL_Q_HOME, ahead, "pad"), 5)
    guard = _median_ms(lambda i: p.line(NOMINAL_Q_HOME, down, "pad", 0.02), 3)
    print(
        f"planning: joint p2p {p2p:.2f} ms | line 10 mm {line:.1f} ms | "
        f"guarded descent 30 mm @ 20 mm/s {guard:.1f} ms (IK every 1 ms cycle)"
    )


def bench_exploration_step(k: SIA5F) -> None:
    clock = VirtualClock()
    arm = SimArm(k, clock, NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES)
    arm.connect()
    limits = MotionLimits(velocity_scaling=0.1)
    safety = SafetyEnvelope(k, velocity_scaling=0.1)
    safety.set_plane([0.42, 0.0, SURFACE_Z], [0.0, 0.0, 1.0])
    mc = MotionController(arm, k, safety, clock, _Surface(arm, clock), limits)

    def run(handle) -> tuple[float, object]:
        t0 = clock.now()
        while not handle.done():
            clock.advance(0.02)
        return clock.now() - t0, handle.result()

    start = k.fk(NOMINAL_Q_HOME, "pad")
    start[:3, 3] = [0.42, 0.0, SURFACE_Z + 0.015]
    run(mc.move_to(start))
    wall0 = time.perf_counter()
    goal = start.copy()
    goal[:3, 3] += start[:3, 1] * 0.010
    t_move, _ = run(mc.move_linear(goal))
    t_desc, r = run(mc.guarded_move([0, 0, -1], 0.02, 0.018, lambda f: f.deformation_m.max() > 0))
    up = k.fk(arm.joint_positions(), "pad")
    up[2, 3] = SURFACE_Z + 0.015
    t_up, _ = run(mc.move_linear(up))
    wall = time.perf_counter() - wall0
    print(
        f"exploration step (velocity scaling 0.1, safe height 15 mm, descent 20 mm/s): "
        f"move 10 mm {t_move:.3f} s + descend {t_desc:.3f} s ({r.status}) + retract "
        f"{t_up:.3f} s = {t_move + t_desc + t_up:.3f} s robot time, {wall:.2f} s wall"
    )
    print("guarded-stop overshoot past the trigger (descent from 10 mm above the surface):")
    for speed in (0.005, 0.01, 0.02, 0.04):
        above = k.fk(arm.joint_positions(), "pad")
        above[2, 3] = SURFACE_Z + 0.010
        run(mc.move_to(above))
        _, r = run(mc.guarded_move([0, 0, -1], speed, 0.013, lambda f: f.deformation_m.max() > 0))
        e = r.extra
        print(
            f"  {speed * 1e3:5.1f} mm/s: overshoot {e['overshoot_m'] * 1e3:.3f} mm, "
            f"stop {e['stop_trajectory_s'] * 1e3:.0f} ms, status {r.status}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ik-samples", type=int, default=1000)
    args = ap.parse_args()
    k = SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)
    bench_ik(k, args.ik_samples)
    bench_planning(k)
    bench_exploration_step(k)


if __name__ == "__main__":
    main()
