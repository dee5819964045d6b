"""Noise-free trajectories of the reduced model H_m itself (exact ZOH), for core tests."""

from __future__ import annotations

import numpy as np

from gearcan.core.model import A_gear, B_gear, discretise
from gearcan.core.types import Inputs
from gearcan.core.vehicle import Vehicle


def simulate_gear_schedule(
    vehicle: Vehicle,
    schedule: list[tuple[int, float]],
    period_s: float = 0.012,
    T_e_Nm: float = 60.0,
    T_w_Nm: float = 150.0,
    omega_e0: float = 150.0,
    seed: int = 0,
) -> tuple[Inputs, np.ndarray]:
    """Piecewise H_m in the given gears [(location, duration_s)], speeds matched at each change (ideal shift)."""
    rng = np.random.default_rng(seed)
    ts, we, ww, te, truth = [], [], [], [], []
    t = 0.0
    x = None
    for loc, dur in schedule:
        gear = vehicle.gear(loc)
        Ad, Bd = discretise(A_gear(vehicle, gear), B_gear(vehicle), period_s)
        if x is None:
            x = np.array([0.0, omega_e0, omega_e0 * gear.tau])
        else:  # the engine speed jumps to the new gear's synchronous speed, wheel speed continuous
            x = np.array([0.0, x[2] / gear.tau, x[2]])
        for _ in range(int(round(dur / period_s))):
            u_e = T_e_Nm * (1.0 + 0.2 * np.sin(2 * np.pi * 0.5 * t)) + rng.normal(0, 2.0)
            ts.append(t)
            we.append(x[1])
            ww.append(x[2])
            te.append(u_e)
            truth.append(loc)
            x = Ad @ x + Bd @ np.array([u_e, T_w_Nm * np.sign(gear.tau)])
            t += period_s
    inputs = Inputs(np.array(ts), np.array(we), np.array(ww), np.array(te))
    return inputs, np.array(truth, dtype=np.int8)
