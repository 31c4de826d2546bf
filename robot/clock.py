"""Clocks: wall time on the cell, virtual time in simulation."""

from __future__ import annotations

import time
from collections.abc import Callable


class WallClock:
    """Monotonic wall time."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s)


class VirtualClock:
    """Simulated time that only moves when told to.

    ``sleep`` and ``advance`` move the clock instead of waiting, so a simulated
    run takes seconds of wall time and still reports the robot time it would
    take on the cell. Simulated devices that must be integrated finely (the
    arm, a guarded move's 1 kHz monitor) register a *stepper*: ``advance``
    then walks time forward in steps of ``step_s`` and calls every stepper
    with the new time after each step, in registration order.
    """

    def __init__(self, start_s: float = 0.0, step_s: float = 0.001) -> None:
        if step_s <= 0:
            raise ValueError(f"VirtualClock step_s must be > 0, got {step_s}")
        self._t = float(start_s)
        self.step_s = float(step_s)
        self._steppers: list[Callable[[float], None]] = []

    def now(self) -> float:
        return self._t

    def sleep(self, duration_s: float) -> None:
        self.advance(duration_s)

    def add_stepper(self, stepper: Callable[[float], None]) -> None:
        self._steppers.append(stepper)

    def remove_stepper(self, stepper: Callable[[float], None]) -> None:
        if stepper in self._steppers:
            self._steppers.remove(stepper)

    def advance(self, duration_s: float) -> None:
        if duration_s < 0:
            raise ValueError(f"VirtualClock cannot go back in time (advance by {duration_s} s)")
        end = self._t + duration_s
        if not self._steppers:
            self._t = end
            return
        while self._t < end - 1e-12:
            self._t = min(self._t + self.step_s, end)
            for stepper in list(self._steppers):
                stepper(self._t)
