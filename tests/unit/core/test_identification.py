"""Every row of the D_O transition table, and the batch form against the streaming form."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gearcan.core.identification import IdentificationLogic
from gearcan.core.types import N, R

GEARS = (1, 2, 3, 4, 5, R)


def bits(*gears):
    return sum(1 << GEARS.index(g) for g in gears)


@pytest.mark.parametrize(
    "row, start, mask, evaluated, low, expected",
    [
        (1, 3, bits(3), False, False, N),  # not evaluated -> N
        (2, 3, bits(3), True, True, N),  # low speed -> N
        (3, 3, bits(3, 4), True, False, 3),  # keep gear while its signature holds
        (3, R, bits(R, 1), True, False, R),
        (4, N, bits(2), True, False, 2),  # N -> j when r_j alone is true
        (4, 3, bits(4), True, False, 4),  # i -> j when r_i fell and r_j alone is true
        (5, 3, 0, True, False, N),  # gear -> N when r_i goes false (r_N true)
        (5, N, 0, True, False, N),
        (6, N, bits(1, 2), True, False, N),  # ambiguous from N: wait
        (7, 3, bits(1, 2), True, False, N),  # gear left, rest ambiguous
    ],
)
def test_transition_table(row, start, mask, evaluated, low, expected):
    logic = IdentificationLogic(GEARS)
    logic.location = start
    assert logic.step_mask(mask, evaluated, low) == expected
    # the batch form gives the same answer for the same history
    sig0 = np.array([[(bits(start) >> j) & 1 for j in range(6)]], dtype=bool) if start != N else np.zeros((1, 6), bool)
    sig1 = np.array([[(mask >> j) & 1 for j in range(6)]], dtype=bool)
    out = logic.run(np.vstack([sig0, sig1]), np.array([True, evaluated]), np.array([False, low]))
    assert out[0] == start and out[1] == expected


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 63), st.booleans(), st.booleans()), min_size=1, max_size=120))
def test_batch_equals_streaming(rows):
    logic = IdentificationLogic(GEARS)
    expected = [logic.step_mask(m, ev, lo) for m, ev, lo in rows]
    sig = np.array([[(m >> j) & 1 for j in range(6)] for m, _, _ in rows], dtype=bool)
    ev = np.array([r[1] for r in rows])
    lo = np.array([r[2] for r in rows])
    np.testing.assert_array_equal(IdentificationLogic(GEARS).run(sig, ev, lo), np.array(expected, dtype=np.int8))
