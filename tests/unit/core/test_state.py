"""core.state: a step computed ahead and undone leaves every estimator exactly as it was."""

import copy

import numpy as np
import pytest
from test_streaming_batch import random_drive

from gearcan.core.registry import METHODS, make_estimator
from gearcan.core.state import restore_state, save_state


def _rows(inputs, clutch):
    return [
        (float(t), float(a), float(b), float(c), float(cl), float("nan"))
        for t, a, b, c, cl in zip(
            inputs.t_s, inputs.omega_e_rad_s, inputs.omega_w_rad_s, inputs.T_e_Nm, clutch, strict=True
        )
    ]


@pytest.mark.parametrize("method", sorted(METHODS))
def test_undone_steps_leave_no_trace(vehicle, method):
    """Stream a random drive; before every sample, save, step on a perturbed sample (and sometimes two), restore:
    the estimates equal those of an untouched estimator on every row, bit for bit."""
    inputs = random_drive(vehicle, 3)
    rng = np.random.default_rng(0)
    clutch = (rng.random(len(inputs)) < 0.1).astype(float)
    rows = _rows(inputs, clutch)
    ref = make_estimator(method, vehicle)
    est = copy.deepcopy(ref)
    for k, row in enumerate(rows):
        saved = save_state(est)
        t, we, ww, te, cl, rev = row
        for _ in range(1 + k % 2):
            est.step(t, we * rng.uniform(0.5, 1.5), ww + rng.normal(0, 2), te, 1.0 - cl, rev)
        restore_state(saved)
        a, b = est.step(*row), ref.step(*row)
        assert (a.location, a.validity, a.signatures) == (b.location, b.validity, b.signatures), k
        assert a.confidence == b.confidence
        np.testing.assert_array_equal(a.residual_norms, b.residual_norms)


def test_restore_keeps_aliases_and_drops_new_attributes():
    class Part:  # a stand-in module name, so that save_state walks it as a gearcan object
        __module__ = "gearcan.tests"

        def __init__(self):
            self.x = np.zeros(3)
            self.view = self.x[1:]
            self.items = [1, 2]
            self.n = 0

    p = Part()
    saved = save_state(p)
    p.x[:] = 7.0
    p.items.append(3)
    p.n = 5
    p.extra = "new"
    restore_state(saved)
    assert p.x.tolist() == [0.0, 0.0, 0.0] and p.view.base is p.x
    assert p.items == [1, 2] and p.n == 0 and not hasattr(p, "extra")
