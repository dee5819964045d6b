"""The paper's decision function (section 4, Fig. 8): passive-hysteresis relay plus debouncing, per gear.

Relay F_hyst: h[k] = true if ||r~_i[k]|| < eps_low, false if ||r~_i[k]|| > eps_high, else h[k-1] (false at start).
Debounce: when h turns true, wait t_delay and set the signature r_i true only if h is still true, i.e.
r_i[k] = h held true for the last D + 1 samples, D = round(t_delay / T); r_i falls as soon as h does.
Neutral: r_N = NOR(r_1, ..., r_R).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .types import FloatArray

BoolArray = npt.NDArray[np.bool_]


class HysteresisDebounce:
    """Relay + debounce for G residuals at once (streaming), with a batch form that gives identical signatures."""

    def __init__(self, n_gears: int, eps_low: float, eps_high: float, debounce_samples: int) -> None:
        if not 0 < eps_low <= eps_high:
            raise ValueError("need 0 < eps_low <= eps_high")
        if debounce_samples < 0:
            raise ValueError("debounce_samples must be >= 0")
        self.n_gears = n_gears
        self.eps_low = float(eps_low)
        self.eps_high = float(eps_high)
        self.D = int(debounce_samples)
        self._h = np.zeros(n_gears, dtype=bool)
        self._count = np.zeros(n_gears, dtype=np.int64)

    def reset(self) -> None:
        self._h[:] = False
        self._count[:] = 0

    def step(self, norms: FloatArray) -> BoolArray:
        """One sample: update relay and debounce counters; return the signatures r_i."""
        h = self._h
        h |= norms < self.eps_low
        h &= ~(norms > self.eps_high)
        c = self._count
        c += 1
        c *= h
        sig: BoolArray = c > self.D
        return sig

    def run(self, norms: FloatArray, restart: BoolArray) -> BoolArray:
        """Batch form over (n, G) norms; ``restart[k]`` clears the state just before sample k."""
        n = norms.shape[0]
        k = np.arange(n)[:, None]
        event = np.where(norms < self.eps_low, 1, np.where(norms > self.eps_high, 0, -1))
        ev = event.copy()
        ev[restart, :] = np.where(ev[restart, :] == -1, 0, ev[restart, :])  # a restart is a 'false' event
        has = ev != -1
        last = np.maximum.accumulate(np.where(has, k, -1), axis=0)
        h = np.where(last >= 0, np.take_along_axis(ev, np.maximum(last, 0), axis=0), 0).astype(bool)
        # debounce: samples since the last false relay output (or since the restart)
        marker = np.where(~h, k, -1)
        rk = np.flatnonzero(restart)
        marker[rk, :] = np.maximum(marker[rk, :], rk[:, None] - 1)
        last_false = np.maximum.accumulate(marker, axis=0)
        count = k - last_false
        sig: BoolArray = count > self.D
        return sig


def nor(signatures: BoolArray) -> bool:
    """r_N = NOR(r_1, ..., r_R): true when no gear signature is true."""
    return not bool(np.any(signatures))
