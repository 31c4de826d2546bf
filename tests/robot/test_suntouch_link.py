"""The SUNTouch driver against each emulator mode on a real pty: shape, latency, pacing, pieces."""

import logging
import threading
import time

import numpy as np
import pytest

from robot.interfaces import TactileFrame
from robot.suntouch import FrameShapeError, SUNTouchDriver
from robot.suntouch.emulator import EmulatorTiming, SUNTouchEmulator, timing_mode
from robot.suntouch.link import suggest_shapes
from robot.suntouch.protocol import VOLTS_PER_COUNT

BASE = 1000  # counts; map k carries BASE + k + 10 * taxel


def _script(n, rows=6, cols=2):
    taxel = np.arange(rows * cols).reshape(rows, cols)
    return [(BASE + k + 10 * taxel) * VOLTS_PER_COUNT for k in range(n)]


def _index(frame):
    """The script index a frame carries, checking every taxel agrees (an exact, whole map)."""
    counts = np.rint(frame.raw_volts / VOLTS_PER_COUNT).astype(int)
    k = counts.flat[0] - BASE
    taxel = np.arange(counts.size).reshape(counts.shape)
    np.testing.assert_array_equal(counts - 10 * taxel, BASE + k)
    return k


# The emulator shares this host: on a loaded machine it answers slower than the rate the
# driver measured at connect, past the bias timeout derived from it (1 s at the floor).
# Tests about something else wait longer; the FTDI test keeps the derived timeout.
BIAS_WAIT_S = 10.0


def _wait(pred, timeout=3.0):
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        if pred():
            return
        time.sleep(0.002)
    raise AssertionError("condition not met in time")


@pytest.fixture
def escaped():
    caught, old = [], threading.excepthook
    threading.excepthook = lambda args: caught.append(args.exc_value)
    yield caught
    threading.excepthook = old
    assert caught == []


# -- frame shape -------------------------------------------------------------------------
@pytest.mark.parametrize("timing", ["instant", "chunked"])
def test_a_5x5_finger_configured_as_6x2_is_a_one_line_error_at_connect(timing):
    with SUNTouchEmulator(5, 5, timing=timing) as emu:
        drv = SUNTouchDriver(emu.path, rows=6, cols=2)
        with pytest.raises(FrameShapeError) as err:
            drv.connect()
        assert not drv.is_connected and drv.latest().reason.endswith("not connected")
    msg = str(err.value)
    assert "\n" not in msg
    assert "answers 50 bytes a poll" in msg and "6 x 2 needs 24" in msg
    assert "tactile.rows / tactile.cols" in msg and "to 5 x 5" in msg
    assert isinstance(err.value, ValueError)  # bad configuration: exit 2 at the CLI


def test_a_6x2_finger_configured_as_5x5_suggests_6x2():
    with SUNTouchEmulator(6, 2) as emu, pytest.raises(FrameShapeError, match="set .* to 6 x 2"):
        SUNTouchDriver(emu.path, rows=5, cols=5).connect()


def test_a_5x5_finger_configured_as_5x5_reads_all_25_taxels_exactly(escaped):
    with (
        SUNTouchEmulator(5, 5, source=_script(500, 5, 5), timing="chunked") as emu,
        SUNTouchDriver(emu.path, rows=5, cols=5) as drv,
    ):
        assert drv.link.answer_bytes == drv.link.frame_bytes == 50
        drv.wait_bias(BIAS_WAIT_S)
        _wait(lambda: len(drv.frames_since(-1.0)) > 20)
        ks = [_index(f) for f in drv.frames_since(-1.0)]
        assert all(b > a for a, b in zip(ks, ks[1:], strict=False))
        assert drv.latest().raw_volts.shape == (5, 5)


def test_shape_suggestions():
    assert suggest_shapes(50) == [(5, 5)]
    assert suggest_shapes(24) == [(6, 2)]
    assert suggest_shapes(40) == [(5, 4), (10, 2), (20, 1)]
    assert suggest_shapes(0) == [] and suggest_shapes(25) == []


# -- adapter latency ---------------------------------------------------------------------
def test_low_latency_link_needs_no_warning_and_reports_the_refused_request(caplog, escaped):
    caplog.set_level(logging.WARNING, logger="robot.suntouch.driver")
    with (
        SUNTouchEmulator(source=_script(3000), timing="low-latency") as emu,
        SUNTouchDriver(emu.path) as drv,
    ):
        link = drv.link
        drv.wait_bias(BIAS_WAIT_S)
        _wait(lambda: drv.stats().frames > 200)
        ks = [_index(f) for f in drv.frames_since(-1.0)]
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))
    # a pty refuses TIOCSSERIAL: pyserial raises ValueError, the driver keeps why
    assert link.low_latency is False and "Inappropriate ioctl" in link.low_latency_detail
    assert link.round_trip_p25_s < 0.004 and link.warnings == ()  # the floor: load only adds
    assert caplog.records == []
    assert drv.frame_timeout_bounds_s[0] <= link.frame_timeout_s <= drv.frame_timeout_bounds_s[1]
    assert link.frame_timeout_s >= link.round_trip_p95_s


def test_ftdi_16ms_timer_frames_stay_correct_bias_succeeds_and_a_warning_names_the_fix(
    caplog, escaped
):
    caplog.set_level(logging.WARNING, logger="robot.suntouch.driver")
    with (
        SUNTouchEmulator(source=_script(3000), timing="ftdi-16ms") as emu,
        SUNTouchDriver(emu.path) as drv,
    ):
        link = drv.link
        t0 = time.perf_counter()
        drv.wait_bias()  # the derived timeout: 110 frames at ~60 Hz take ~1.8 s
        bias_s = time.perf_counter() - t0
        _wait(lambda: isinstance(drv.latest(), TactileFrame))
        s = drv.stats()
        ks = [_index(f) for f in drv.frames_since(-1.0)]
    assert 0.012 < link.round_trip_p25_s <= link.round_trip_s < 0.05
    assert link.frame_timeout_s > link.round_trip_p95_s
    assert link.bias_timeout_s > 110 * link.round_trip_s > 1.0  # the old fixed 1 s fails
    assert bias_s < link.bias_timeout_s
    (warning,) = link.warnings
    assert "round trip" in warning and "setserial" in warning and "latency_timer" in warning
    assert [r.getMessage() for r in caplog.records] == [warning]
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))
    assert s.timeouts == 0 and s.finger_limited > s.frames  # 1 kHz slots the adapter overran


def test_fixed_timeouts_override_the_derived_ones():
    with (
        SUNTouchEmulator(timing="ftdi-16ms") as emu,
        SUNTouchDriver(emu.path, frame_timeout_s=0.05, bias_timeout_s=4.0) as drv,
    ):
        assert (drv.link.frame_timeout_s, drv.link.bias_timeout_s) == (0.05, 4.0)
        assert drv.frame_timeout_s == 0.05


# -- pacing ------------------------------------------------------------------------------
def test_a_finger_slower_than_the_schedule_is_not_counted_as_lost(escaped):
    with (
        SUNTouchEmulator(source=_script(3000), timing="finger-500hz") as emu,
        SUNTouchDriver(emu.path, rate_hz=1000.0) as drv,
    ):
        drv.wait_bias(BIAS_WAIT_S)
        s = drv.stats()
    assert s.finger_limited > 50  # ~1 slot in 2 while the finger answers at ~500 Hz
    assert s.skipped_polls * 10 < s.finger_limited
    assert s.lost_polls == s.skipped_polls + s.timeouts + s.garbage + s.errors


@pytest.mark.parametrize(
    ("finger_round_trip_s", "took_s", "now", "next_slot", "finger_limited"),
    [
        (0.0006, 0.0025, 0.0025, 0.001, 0),  # host hiccup, finger keeps up: catch up
        (0.0006, 0.0005, 0.0025, 0.001, 0),  # the loop (not a poll) late: catch up
        (0.0020, 0.0025, 0.0025, 0.002, 1),  # the finger's pace: re-anchored, not lost
        (float("inf"), 0.0025, 0.0025, 0.002, 1),  # pace unknown yet: the finger's
        (0.0006, 0.0305, 0.0305, 0.030, 29),  # 29 slots behind: past catching up
    ],
)
def test_the_schedule_catches_up_a_host_hiccup_but_follows_a_slow_finger(
    finger_round_trip_s, took_s, now, next_slot, finger_limited
):
    drv = SUNTouchDriver("/dev/null", rate_hz=1000.0)  # (pacing only: never connected)
    drv._round_trip_s = finger_round_trip_s
    assert drv._next_slot(0.0, now, took_s, whole=True) == pytest.approx(next_slot)
    assert drv.stats().finger_limited == finger_limited and drv.stats().skipped_polls == 0


def test_on_answer_pacing_polls_as_soon_as_the_answer_is_in(escaped):
    with (
        SUNTouchEmulator(source=_script(3000), timing="jittered") as emu,
        SUNTouchDriver(emu.path, pacing="on-answer") as drv,
    ):
        drv.wait_bias(BIAS_WAIT_S)
        _wait(lambda: drv.stats().frames > 300)
        s = drv.stats()
        ks = [_index(f) for f in drv.frames_since(-1.0)]
    assert s.finger_limited == 0 and s.skipped_polls == 0
    assert s.polls - s.frames <= s.timeouts + s.garbage + s.glitches + 1
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))


# -- frames only whole -------------------------------------------------------------------
def test_pieces_that_miss_the_deadline_are_never_joined_into_a_frame(escaped):
    slow = EmulatorTiming(answer_latency_s=0.0002, chunk_bytes=8, chunk_gap_s=0.004)
    # a one-sample bias and no glitch filter: every accepted frame is in frames_since
    with (
        SUNTouchEmulator(source=_script(3000), timing=slow) as emu,
        SUNTouchDriver(
            emu.path,
            frame_timeout_s=0.005,
            stale_after_s=0.1,
            bias_discard=0,
            bias_average=1,
            glitch_threshold_v=None,
        ) as drv,
    ):
        _wait(lambda: drv.stats().partial_frames >= 10)
        s = drv.stats()
        frames = drv.frames_since(-1.0)
    # the answer takes ~8 ms, the deadline 5: a poll only gets a whole answer when the
    # reader itself was late (a loaded host); whatever it accepts is one exact answer
    assert s.timeouts >= 10 and s.frames <= s.polls // 2
    for f in frames:
        _index(f)
    # the late tails are drained and counted (the newest one may still be draining)
    assert s.stray_bytes >= 8 * (s.partial_frames - 1)


def test_the_tail_guard_is_longer_for_answers_in_pieces():
    with SUNTouchEmulator(timing="low-latency") as emu, SUNTouchDriver(emu.path) as drv:
        one_piece = drv.link.tail_guard_s
    with SUNTouchEmulator(timing="chunked") as emu, SUNTouchDriver(emu.path) as drv:
        pieces = drv.link.tail_guard_s
    assert one_piece < 0.001 <= pieces  # 8-byte pieces 0.5 ms apart: a round trip ~1.6 ms


def test_answers_in_one_piece_need_no_guard_and_the_first_split_one_raises_it(caplog, escaped):
    # an adapter that forwarded whole answers at connect starts forwarding pieces (as an
    # FTDI chip does when an answer straddles its latency timer's tick)
    with (
        SUNTouchEmulator(source=_script(3000), timing="low-latency") as emu,
        SUNTouchDriver(emu.path) as drv,
    ):
        assert drv.link.tail_guard_s == 0.0 and drv.tail_guard_s == 0.0
        drv.wait_bias(BIAS_WAIT_S)
        assert drv.stats().split_answers == 0
        emu.timing = timing_mode("chunked")
        with caplog.at_level(logging.WARNING, logger="robot.suntouch.driver"):
            _wait(lambda: drv.stats().split_answers >= 5)
        guard, s = drv.tail_guard_s, drv.stats()
        n0 = s.frames
        _wait(lambda: drv.stats().frames > n0 + 20)
        ks = [_index(f) for f in drv.frames_since(-1.0)]  # exact maps only
    # at least the round trip of an answer in three pieces 0.5 ms apart (+ 0.2 ms)
    assert guard > 0.0012
    assert drv.link.tail_guard_s == 0.0  # what connect found stays on record
    assert sum("came in pieces" in r.getMessage() for r in caplog.records) == 1
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))


def test_a_fixed_guard_stays_when_answers_come_in_pieces(escaped):
    with (
        SUNTouchEmulator(timing="chunked") as emu,
        SUNTouchDriver(emu.path, tail_guard_s=0.0001) as drv,
    ):
        _wait(lambda: drv.stats().split_answers >= 3)
        assert drv.tail_guard_s == drv.link.tail_guard_s == 0.0001


def test_pieces_within_the_derived_deadline_are_joined(escaped):
    slow = EmulatorTiming(answer_latency_s=0.0002, chunk_bytes=8, chunk_gap_s=0.004)
    with (
        SUNTouchEmulator(source=_script(3000), timing=slow) as emu,
        SUNTouchDriver(emu.path) as drv,
    ):
        assert drv.link.frame_timeout_s > drv.link.round_trip_s > 0.007
        drv.wait_bias(BIAS_WAIT_S)
        _wait(lambda: len(drv.frames_since(-1.0)) > 10)
        ks = [_index(f) for f in drv.frames_since(-1.0)]
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))


@pytest.mark.parametrize("mode", ["chunked", "jittered", "ftdi-1ms"])
def test_faults_in_each_mode_never_reach_the_caller(mode, escaped):
    with (
        SUNTouchEmulator(source=_script(3000), timing=mode, seed=5) as emu,
        SUNTouchDriver(emu.path, stale_after_s=0.2) as drv,
    ):
        drv.wait_bias(BIAS_WAIT_S)
        before = drv.stats()
        for _ in range(3):
            emu.inject_garbage(5)
            time.sleep(0.02)
            emu.short_frame(10)
            time.sleep(0.02)
        emu.delay(3 * drv.frame_timeout_s)
        time.sleep(4 * drv.frame_timeout_s)
        _wait(lambda: drv.stats().frames > before.frames + 30)
        after = drv.stats()
        ks = [_index(f) for f in drv.frames_since(-1.0)]
    assert after.garbage + after.timeouts + after.stray_flushes > before.garbage + before.timeouts
    assert after.timeouts > before.timeouts  # the short frame and the late answer
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))


# -- bias noise --------------------------------------------------------------------------
def test_bias_noise_is_the_pads_noise_in_the_air():
    rng = np.random.default_rng(1)
    with (
        SUNTouchEmulator(source=lambda: 2.0 + rng.normal(0.0, 0.004, (6, 2))) as emu,
        SUNTouchDriver(emu.path) as drv,
    ):
        drv.wait_bias(BIAS_WAIT_S)
        noise, s = drv.bias_noise_v, drv.stats()
    assert noise.shape == (6, 2)
    np.testing.assert_allclose(noise, 0.004, rtol=0.35)  # 100 samples: std within ~15 %
    assert s.bias_noise_v == pytest.approx(noise.max())
    assert s.last_bias_s > 0


def test_named_timing_modes_and_bad_timings():
    assert timing_mode("ftdi-16ms").latency_timer_s == 0.016
    assert timing_mode("chunked", chunk_bytes=4).chunk_bytes == 4
    with pytest.raises(ValueError, match="unknown emulator timing mode 'usb3'"):
        timing_mode("usb3")
    with pytest.raises(ValueError, match="latency_timer_s"):
        EmulatorTiming(latency_timer_s=0.0)


@pytest.mark.parametrize("pacing", ["schedule", "on-answer"])
def test_a_garbage_prefix_of_whole_pieces_never_shifts_the_frames(pacing, escaped):
    # 8 garbage bytes before a chunked answer: a count of 24 completes one piece early,
    # and every later answer would be read 8 bytes off unless the tail is noticed. The
    # emulator shares this (loaded) host, so its 0.5 ms gaps between pieces can stretch
    # past the derived guard; a 5 ms guard stands for an adapter whose gaps are bounded.
    with (
        SUNTouchEmulator(source=_script(3000), timing="chunked") as emu,
        SUNTouchDriver(emu.path, pacing=pacing, stale_after_s=0.2, tail_guard_s=0.005) as drv,
    ):
        assert drv.link.tail_guard_s == 0.005
        drv.wait_bias(BIAS_WAIT_S)
        n0 = drv.stats().frames
        for _ in range(3):
            emu.inject_garbage(8)
            time.sleep(0.05)
        _wait(lambda: drv.stats().frames > n0 + 150)
        s = drv.stats()
        ks = [_index(f) for f in drv.frames_since(-1.0)]  # exact maps only
    assert s.garbage + s.stray_flushes >= 3
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))
