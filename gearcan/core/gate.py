"""Input acceptance shared by all estimators: which samples are evaluated, and where the observers restart.

A sample is rejected (not evaluated, location N) when its timestamp is not after the previous finite one
(TIME_BACKWARDS), when a speed is NaN/inf, negative (unless the wheel speed is signed) or above its limit, or the
torque is non-finite or absurd (INVALID_INPUT), or when the estimator needs torque and it is NaN (MISSING_TORQUE).
Accepted samples form segments; a new segment (restart of the observers) begins at the first accepted sample and
after any gap longer than ``max_gap_s`` between accepted samples. The first ``warmup`` accepted samples of a
segment are INITIALISING. Accepted samples below the minimum speeds are LOW_SPEED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .types import FloatArray, Validity


@dataclass(frozen=True)
class GateLimits:
    """Plausibility limits and gates, SI units."""

    max_engine_speed_rad_s: float = 900.0  # ~8600 rpm
    max_wheel_speed_rad_s: float = 300.0  # ~320 km/h at r = 0.3 m
    max_abs_torque_Nm: float = 3000.0
    min_engine_speed_rad_s: float = 50.0  # ~480 rpm: below it the engine is stalling, no gear can be locked
    min_wheel_speed_rad_s: float = 1.5  # ~1.6 km/h at r = 0.3 m: below it every gear fits
    max_gap_s: float = 0.100  # restart after a gap longer than 8 samples; shorter outages are bridged
    signed_wheel_speed: bool = False


class SampleGate:
    """Streaming acceptance; ``check`` returns the validity and whether the observers must restart first."""

    def __init__(self, limits: GateLimits, require_torque: bool) -> None:
        self.limits = limits
        self.require_torque = require_torque
        self.reset()

    def reset(self) -> None:
        self._last_t = -math.inf
        self._last_accepted_t = -math.inf

    def check(self, t_s: float, omega_e: float, omega_w: float, T_e: float) -> tuple[Validity, bool]:
        if not math.isfinite(t_s):
            return Validity.INVALID_INPUT, False
        if not t_s > self._last_t:
            return Validity.TIME_BACKWARDS, False
        self._last_t = t_s
        v = value_validity(self.limits, self.require_torque, omega_e, omega_w, T_e)
        if v is not Validity.OK:
            return v, False
        restart = t_s - self._last_accepted_t > self.limits.max_gap_s
        self._last_accepted_t = t_s
        return Validity.OK, restart

    def low_speed(self, omega_e: float, omega_w: float) -> bool:
        lim = self.limits
        return omega_e < lim.min_engine_speed_rad_s or abs(omega_w) < lim.min_wheel_speed_rad_s


def value_validity(limits: GateLimits, require_torque: bool, omega_e: float, omega_w: float, T_e: float) -> Validity:
    """The validity of one sample's values (timestamps aside)."""
    if not (math.isfinite(omega_e) and math.isfinite(omega_w)):
        return Validity.INVALID_INPUT
    if omega_e < 0 or omega_e > limits.max_engine_speed_rad_s:
        return Validity.INVALID_INPUT
    if abs(omega_w) > limits.max_wheel_speed_rad_s or (omega_w < 0 and not limits.signed_wheel_speed):
        return Validity.INVALID_INPUT
    if math.isnan(T_e):
        return Validity.MISSING_TORQUE if require_torque else Validity.OK
    if not math.isfinite(T_e) or abs(T_e) > limits.max_abs_torque_Nm:
        return Validity.INVALID_INPUT
    return Validity.OK


@dataclass(frozen=True)
class GateResult:
    """Batch acceptance: per-sample validity before estimation, accepted mask, segment start flags, low-speed mask."""

    validity: npt.NDArray[np.int8]
    accepted: npt.NDArray[np.bool_]
    segment_start: npt.NDArray[np.bool_]
    low_speed: npt.NDArray[np.bool_]

    def segments(self) -> list[npt.NDArray[np.intp]]:
        """The row indices of each segment (accepted samples between restarts), in order."""
        ia = np.flatnonzero(self.accepted)
        bounds = np.append(np.flatnonzero(self.segment_start[ia]), ia.size)
        return [ia[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def gate_batch(
    limits: GateLimits,
    require_torque: bool,
    t_s: FloatArray,
    omega_e: FloatArray,
    omega_w: FloatArray,
    T_e: FloatArray,
) -> GateResult:
    """Vectorised ``SampleGate.check`` over a whole recording (same results, sample by sample)."""
    n = t_s.shape[0]
    finite_t = np.isfinite(t_s)
    tf = np.where(finite_t, t_s, -np.inf)
    prev_max = np.concatenate([[-np.inf], np.maximum.accumulate(tf)[:-1]]) if n else tf
    time_ok = finite_t & (t_s > prev_max)
    with np.errstate(invalid="ignore"):
        speeds_ok = np.isfinite(omega_e) & np.isfinite(omega_w)
        speeds_ok &= (omega_e >= 0) & (omega_e <= limits.max_engine_speed_rad_s)
        speeds_ok &= np.abs(omega_w) <= limits.max_wheel_speed_rad_s
        if not limits.signed_wheel_speed:
            speeds_ok &= omega_w >= 0
        t_nan = np.isnan(T_e)
        torque_bad = ~t_nan & (~np.isfinite(T_e) | (np.abs(T_e) > limits.max_abs_torque_Nm))
    validity = np.full(n, int(Validity.OK), dtype=np.int8)
    if require_torque:
        validity[t_nan] = Validity.MISSING_TORQUE
    validity[torque_bad] = Validity.INVALID_INPUT
    validity[~speeds_ok] = Validity.INVALID_INPUT
    validity[~time_ok] = Validity.TIME_BACKWARDS
    validity[~finite_t] = Validity.INVALID_INPUT
    accepted = validity == Validity.OK
    ia = np.flatnonzero(accepted)
    segment_start = np.zeros(n, dtype=bool)
    if ia.size:
        gaps = np.diff(t_s[ia]) > limits.max_gap_s
        segment_start[ia[0]] = True
        segment_start[ia[1:][gaps]] = True
    with np.errstate(invalid="ignore"):
        low = (omega_e < limits.min_engine_speed_rad_s) | (np.abs(omega_w) < limits.min_wheel_speed_rad_s)
    return GateResult(validity=validity, accepted=accepted, segment_start=segment_start, low_speed=low & accepted)
