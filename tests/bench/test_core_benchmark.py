"""Benchmarks of the core (not timed tests): streaming step cost and batch throughput, 6 gears (5 + R).

Run with figures:  .venv/bin/pytest tests/bench --benchmark-enable --benchmark-columns=median,iqr,ops
Without --benchmark-enable (as in `make test`) each body runs once, as a smoke test.
"""

import numpy as np
import pytest

from gearcan.config.vehicle import DEFAULT_VEHICLE, load_vehicle
from gearcan.core.registry import METHODS, make_estimator
from gearcan.core.types import Inputs

VEHICLE = load_vehicle(DEFAULT_VEHICLE)
N_BATCH = 200_000


def drive(n: int, seed: int = 0) -> Inputs:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.012
    gear = VEHICLE.gears[2]
    we = 200 + 30 * np.sin(0.3 * t) + rng.normal(0, 0.3, n)
    ww = we * gear.tau * (1 + 0.002 * rng.normal(size=n))
    te = 60 + 20 * np.sin(0.5 * t)
    return Inputs(t, we, ww, te)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_streaming_step(benchmark, method):
    est = make_estimator(method, VEHICLE)
    data = drive(2000)
    rows = list(
        zip(
            data.t_s.tolist(),
            data.omega_e_rad_s.tolist(),
            data.omega_w_rad_s.tolist(),
            data.T_e_Nm.tolist(),
            strict=True,
        )
    )
    for r in rows[:100]:
        est.step(*r)
    state = {"k": 100, "t": rows[99][0]}

    def one_step():
        k = state["k"] % len(rows)
        state["t"] += 0.012
        r = rows[k]
        state["k"] += 1
        return est.step(state["t"], r[1], r[2], r[3])

    e = benchmark.pedantic(one_step, rounds=20000, iterations=1, warmup_rounds=200)
    assert e.valid


@pytest.mark.parametrize("method", sorted(METHODS))
def test_batch_throughput(benchmark, method):
    est = make_estimator(method, VEHICLE)
    data = drive(N_BATCH)
    b = benchmark.pedantic(est.run, args=(data,), rounds=5, iterations=1)
    assert len(b) == N_BATCH
    benchmark.extra_info["samples"] = N_BATCH
