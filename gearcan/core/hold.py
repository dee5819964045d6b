"""Sample-and-hold of asynchronous input events onto the observer's tick grid (batch form of the service's hold).

A tick at time t sees, for each input, the latest event with timestamp <= t, and that event's age t - t_event.
Before the first event the value is NaN and the age is +inf.
"""

from __future__ import annotations

import numpy as np

from .types import FloatArray


def tick_grid(t_start_s: float, t_end_s: float, period_s: float) -> FloatArray:
    """Ticks t_k = t_start + k * period for t_k <= t_end (computed from k, so no accumulated rounding)."""
    if period_s <= 0:
        raise ValueError("period_s must be > 0")
    n = int(np.floor((t_end_s - t_start_s) / period_s + 1e-9)) + 1
    return t_start_s + period_s * np.arange(max(n, 0), dtype=np.float64)


def hold(event_t_s: FloatArray, event_values: FloatArray, tick_t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Zero-order hold: values[k] = event_values[j] with j the last event at or before tick k; also its age [s].

    ``event_t_s`` must be non-decreasing. ``event_values`` may be (m,) or (m, c); the result has the matching shape
    with m replaced by the number of ticks.
    """
    event_t_s = np.asarray(event_t_s, dtype=np.float64)
    event_values = np.asarray(event_values, dtype=np.float64)
    tick_t_s = np.asarray(tick_t_s, dtype=np.float64)
    idx = np.searchsorted(event_t_s, tick_t_s, side="right") - 1
    have = idx >= 0
    safe = np.where(have, idx, 0)
    if event_values.shape[0] == 0:
        shape = (tick_t_s.shape[0],) + event_values.shape[1:]
        return np.full(shape, np.nan), np.full(tick_t_s.shape[0], np.inf)
    values = event_values[safe]
    if values.ndim == 1:
        values = np.where(have, values, np.nan)
    else:
        values = np.where(have[:, None], values, np.nan)
    age = np.where(have, tick_t_s - event_t_s[safe], np.inf)
    return values, age
