"""Relay with hysteresis and debounce, to the sample; the NOR."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gearcan.core.decision import HysteresisDebounce, nor


def run_stream(d, norms):
    d.reset()
    return np.array([d.step(np.array([x]))[0] for x in norms])


def test_relay_hysteresis():
    d = HysteresisDebounce(1, eps_low=1.0, eps_high=2.0, debounce_samples=0)
    x = [3, 1.5, 0.9, 1.5, 1.9, 2.1, 1.5, 0.5]
    assert run_stream(d, x).tolist() == [False, False, True, True, True, False, False, True]


def test_debounce_waits_t_delay_then_checks():
    d = HysteresisDebounce(1, eps_low=1.0, eps_high=2.0, debounce_samples=3)
    x = [0.5] * 6
    # relay true from sample 0; signature after D = 3 more samples, i.e. at sample 3
    assert run_stream(d, x).tolist() == [False, False, False, True, True, True]


def test_debounce_restarts_when_relay_drops():
    d = HysteresisDebounce(1, eps_low=1.0, eps_high=2.0, debounce_samples=2)
    x = [0.5, 0.5, 2.5, 0.5, 0.5, 0.5, 0.5]
    assert run_stream(d, x).tolist() == [False, False, False, False, False, True, True]


def test_signature_falls_at_once_above_high_threshold():
    d = HysteresisDebounce(1, eps_low=1.0, eps_high=2.0, debounce_samples=1)
    x = [0.5, 0.5, 0.5, 2.01, 0.5]
    assert run_stream(d, x).tolist() == [False, True, True, False, False]


def test_nor():
    assert nor(np.array([False, False, False]))
    assert not nor(np.array([False, True, False]))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0, 4), min_size=1, max_size=80),
    st.integers(0, 4),
    st.lists(st.integers(0, 79), max_size=4),
)
def test_batch_equals_streaming(values, D, restarts):
    G = 3
    rng = np.random.default_rng(len(values))
    norms = np.array(values)[:, None] * rng.uniform(0.5, 1.5, size=(1, G))
    restart = np.zeros(len(values), dtype=bool)
    restart[0] = True
    for r in restarts:
        if r < len(values):
            restart[r] = True
    d = HysteresisDebounce(G, 1.0, 2.0, D)
    expected = []
    for k in range(len(values)):
        if restart[k]:
            d.reset()
        expected.append(d.step(norms[k]))
    np.testing.assert_array_equal(d.run(norms, restart), np.array(expected))
