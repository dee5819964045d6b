"""Bad input never raises from ``step`` and never yields a gear: the estimate says invalid and why."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gearcan.core.registry import METHODS, make_estimator
from gearcan.core.types import Inputs, N, Validity


def warmed(vehicle, method):
    est = make_estimator(method, vehicle)
    g = vehicle.gear(3)
    t = 0.0
    for _ in range(200):
        est.step(t, 200.0, 200.0 * g.tau, 50.0)
        t += 0.012
    return est, t


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize(
    "sample, validity",
    [
        ((math.nan, 40.0, 50.0), Validity.INVALID_INPUT),
        ((200.0, math.inf, 50.0), Validity.INVALID_INPUT),
        ((-10.0, 40.0, 50.0), Validity.INVALID_INPUT),
        ((200.0, -3.0, 50.0), Validity.INVALID_INPUT),
        ((5000.0, 40.0, 50.0), Validity.INVALID_INPUT),
        ((200.0, 1e4, 50.0), Validity.INVALID_INPUT),
        ((200.0, 40.0, math.inf), Validity.INVALID_INPUT),
        ((200.0, 40.0, 1e6), Validity.INVALID_INPUT),
    ],
)
def test_bad_values_give_invalid_estimates(vehicle, method, sample, validity):
    est, t = warmed(vehicle, method)
    e = est.step(t, *sample)
    assert e.validity is validity and not e.valid
    assert e.location == N and e.confidence == 0.0


def test_missing_torque_for_the_paper_method(vehicle):
    est, t = warmed(vehicle, "paper")
    assert est.step(t, 200.0, 40.0, math.nan).validity is Validity.MISSING_TORQUE
    est2, t2 = warmed(vehicle, "ratio")  # the ratio method does not need torque
    assert est2.step(t2, 200.0, 200.0 * vehicle.gear(3).tau, math.nan).valid


@pytest.mark.parametrize("method", sorted(METHODS))
def test_timestamps_going_backwards_are_rejected(vehicle, method):
    est, t = warmed(vehicle, method)
    assert est.step(t - 0.5, 200.0, 40.0, 50.0).validity is Validity.TIME_BACKWARDS
    assert est.step(t - 0.012, 200.0, 40.0, 50.0).validity is Validity.TIME_BACKWARDS
    assert est.step(math.nan, 200.0, 40.0, 50.0).validity is Validity.INVALID_INPUT


@pytest.mark.parametrize("method", sorted(METHODS))
def test_identifies_then_restarts_after_a_gap(vehicle, method):
    est, t = warmed(vehicle, method)
    g = vehicle.gear(3)
    assert est.step(t, 200.0, 200.0 * g.tau, 50.0).location == 3
    # one second without samples: the observers restart and say so
    e = est.step(t + 1.0, 200.0, 200.0 * g.tau, 50.0)
    if method == "paper":
        assert e.validity is Validity.INITIALISING and e.location == N
    else:
        assert e.location == N


@pytest.mark.parametrize("method", sorted(METHODS))
@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=True, allow_infinity=True, width=64),
            st.floats(allow_nan=True, allow_infinity=True),
            st.floats(allow_nan=True, allow_infinity=True),
        ),
        min_size=1,
        max_size=40,
    )
)
def test_garbage_never_raises_and_never_gives_a_gear_when_invalid(vehicle, method, samples):
    est = make_estimator(method, vehicle)
    t = 0.0
    for we, ww, te in samples:
        t += 0.012
        e = est.step(t, we, ww, te)
        assert -1 <= e.location <= vehicle.n_forward
        if not e.valid:
            assert e.location == N
        if e.location != N:
            assert math.isfinite(we) and math.isfinite(ww)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_batch_on_garbage(vehicle, method):
    rng = np.random.default_rng(0)
    n = 300
    vals = rng.choice([np.nan, np.inf, -1.0, 1e9, 100.0, 0.0], size=(3, n))
    b = make_estimator(method, vehicle).run(Inputs(np.arange(n) * 0.012, vals[0], vals[1], vals[2]))
    assert np.all(b.location[~b.valid] == N)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_batch_with_no_valid_sample_at_all(vehicle, method):
    n = 50
    nan = np.full(n, np.nan)
    b = make_estimator(method, vehicle).run(Inputs(np.arange(n) * 0.012, nan, nan, nan))
    assert (b.location == N).all() and not b.valid.any()
