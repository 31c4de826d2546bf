"""SUNTouch wire encoding and the shared processing chain."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot.suntouch import (
    BiasEstimator,
    Calibration,
    GlitchFilter,
    TactileChain,
    counts_to_volts,
    decode_counts,
    encode_counts,
    frame_size,
    volts_to_counts,
)


def test_frame_is_rows_times_cols_times_two_bytes():
    assert frame_size(6, 2) == 24
    assert frame_size(5, 5) == 50
    with pytest.raises(ValueError, match="rows and cols"):
        frame_size(0, 2)


def test_decode_is_little_endian_12_bit_and_ignores_the_upper_nibble():
    # taxel 0 = 0x0ABC with upper nibble 0xF set, taxel 1 = 0x0001
    payload = bytes([0xBC, 0xFA, 0x01, 0x00])
    counts = decode_counts(payload, 1, 2)
    assert counts.tolist() == [[0x0ABC, 0x0001]]
    assert counts_to_volts(counts)[0, 0] == pytest.approx(0x0ABC * 3.3 / 4096)


def test_encode_decode_round_trip_with_random_nibbles():
    rng = np.random.default_rng(1)
    counts = rng.integers(0, 4096, (6, 2))
    nibbles = rng.integers(0, 16, (6, 2))
    payload = encode_counts(counts, nibbles)
    assert len(payload) == 24
    np.testing.assert_array_equal(decode_counts(payload, 6, 2), counts)
    # row-major: taxel (r, c) is word r * cols + c
    assert payload[2 * 3] == counts[1, 1] & 0xFF


def test_decode_names_a_wrong_length():
    with pytest.raises(ValueError, match="24 bytes"):
        decode_counts(b"\x00" * 23, 6, 2)


def test_volts_to_counts_rounds_and_clips():
    c = volts_to_counts(np.array([[-1.0, 0.0, 3.3 / 4096 * 7.4, 5.0]]))
    assert c.tolist() == [[0, 0, 7, 4095]]
    with pytest.raises(ValueError, match="finite"):
        volts_to_counts(np.array([np.nan]))


def test_glitch_filter_drops_a_spike_and_follows_a_real_step():
    f = GlitchFilter(0.05, settle=3)
    base = np.full((6, 2), 2.0)
    assert f.accept(base)
    assert f.accept(base + 0.04)  # within 0.05 V of the reference
    spike = base.copy()
    spike[2, 1] += 0.5
    assert not f.accept(spike)  # a single taxel jumping 0.5 V
    assert f.accept(base + 0.04)  # back to normal: kept
    step = base - 0.3  # the pad really is pressed
    assert [f.accept(step) for _ in range(4)] == [False, False, True, True]


def test_bias_discards_then_averages():
    b = BiasEstimator(discard=2, average=3)
    b.start()
    out = [b.feed(np.full((1, 1), v)) for v in (9.0, 9.0, 1.0, 2.0, 3.0)]
    assert out[:4] == [None] * 4
    assert out[4][0, 0] == pytest.approx(2.0)
    assert not b.running
    assert b.feed(np.full((1, 1), 5.0)) is None  # idle until started again


def test_calibration_is_gain_times_bias_minus_volts_plus_offset_per_taxel():
    gains = np.arange(1, 13) * 1e-3
    cal = Calibration.create(6, 2, gains.tolist(), 1e-5)
    bias = np.full((6, 2), 2.5)
    d = cal.deformation(bias - 0.5, bias)  # pressing lowers the voltage
    np.testing.assert_allclose(d, gains.reshape(6, 2) * 0.5 + 1e-5)
    with pytest.raises(ValueError, match="gain_m_per_V needs 1 or 12 values"):
        Calibration.create(6, 2, [0.001] * 5)
    with pytest.raises(ValueError, match="offset_m must be finite"):
        Calibration.create(6, 2, 0.002, float("inf"))


def test_chain_outputs_nothing_until_bias_then_bias_free_volts():
    cal = Calibration.create(2, 1, 0.002)
    chain = TactileChain(2, 1, cal, None, bias_discard=1, bias_average=2)
    chain.request_bias()
    rest = np.array([[2.0], [2.2]])
    for _ in range(2):
        assert chain.process(rest).accepted and chain.bias is None
    assert chain.process(rest).bias_updated
    pressed = rest - np.array([[0.25], [0.0]])
    chain.process(pressed)
    np.testing.assert_allclose(chain.volts, [[-0.25], [0.0]])
    np.testing.assert_allclose(chain.deformation_m, [[0.0005], [0.0]])
    with pytest.raises(ValueError, match=r"\(2, 1\)"):
        chain.process(np.zeros((6, 2)))


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 8).flatmap(
        lambda r: st.integers(1, 8).flatmap(
            lambda c: st.tuples(
                st.lists(st.integers(0, 4095), min_size=r * c, max_size=r * c),
                st.lists(st.integers(0, 15), min_size=r * c, max_size=r * c),
                st.just((r, c)),
            )
        )
    )
)
def test_any_frame_round_trips_whatever_the_upper_nibbles(data):
    counts, nibbles, (rows, cols) = data
    c = np.array(counts).reshape(rows, cols)
    payload = encode_counts(c, np.array(nibbles).reshape(rows, cols))
    assert len(payload) == frame_size(rows, cols)
    np.testing.assert_array_equal(decode_counts(payload, rows, cols), c)
    np.testing.assert_array_equal(volts_to_counts(counts_to_volts(c)), c)
