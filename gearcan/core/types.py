"""Locations, validity codes and the estimate records every estimator returns (streaming and batch).

Location codes (int): ``N = 0`` (driveline open or clutch slipping, the paper's q_N), forward gears ``1..n``,
reverse ``R = -1``. Arrays of locations are ``int8``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

N: int = 0
"""Location q_N: driveline open (neutral and/or clutch open) or clutch slipping."""
R: int = -1
"""Location q_RG: reverse gear engaged and clutch locked."""

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def location_name(location: int) -> str:
    """``0 -> 'N'``, ``-1 -> 'R'``, ``i -> 'i'``."""
    if location == N:
        return "N"
    if location == R:
        return "R"
    return str(int(location))


def parse_location(text: str) -> int:
    """Inverse of :func:`location_name` (accepts 'N', 'R', '1'..'9')."""
    t = text.strip().upper()
    if t == "N":
        return N
    if t == "R":
        return R
    value = int(t)
    if value < 1:
        raise ValueError(f"not a location: {text!r}")
    return value


class Validity(enum.IntEnum):
    """Why an estimate can or cannot be trusted. Only ``OK`` and ``LOW_SPEED`` are valid estimates."""

    OK = 0
    """Residuals evaluated; the location is the identification logic's output."""
    LOW_SPEED = 1
    """Below the minimum speed every gear fits the data: the location is N by definition (valid)."""
    INITIALISING = 2
    """Observers (re)started less than the warm-up time ago: the location is not yet known."""
    INVALID_INPUT = 3
    """This sample had NaN/inf, negative or absurd speeds: the location is not known."""
    TIME_BACKWARDS = 4
    """The sample's timestamp is not after the previous accepted one: sample rejected."""
    MISSING_TORQUE = 5
    """The estimator needs the engine torque and the sample has none."""

    @property
    def valid(self) -> bool:
        return self in (Validity.OK, Validity.LOW_SPEED)


@dataclass(frozen=True, slots=True)
class Estimate:
    """One step's estimate.

    ``location`` is N whenever ``validity`` is not valid, so a consumer that forgets to check ``valid`` never sees a
    wrong gear. ``signatures`` is a bitmask over ``gears`` (bit j set when r_{gears[j]} is true).
    ``residual_norms`` holds the estimator's per-gear evidence, NaN when not computed: for the observers the relative
    residual ||r~_i|| / max(omega_e, omega_ref) (dimensionless), for the ratio method |ln(ratio / tau_i)|.
    ``confidence`` is the estimator's probability that ``location`` is right, in [0, 1] (0 when invalid).
    """

    t_s: float
    location: int
    validity: Validity
    signatures: int
    residual_norms: tuple[float, ...]
    confidence: float

    @property
    def valid(self) -> bool:
        return self.validity.valid


@dataclass(frozen=True)
class BatchEstimate:
    """The batch form of a sequence of :class:`Estimate` (one row per sample).

    Arrays: ``t_s`` (n,), ``location`` (n,) int8, ``validity`` (n,) int8 of :class:`Validity`,
    ``signatures`` (n,) int64 bitmask, ``residual_norms`` (n, len(gears)) float64, ``confidence`` (n,) float64.
    """

    gears: tuple[int, ...]
    t_s: FloatArray
    location: npt.NDArray[np.int8]
    validity: npt.NDArray[np.int8]
    signatures: npt.NDArray[np.int64]
    residual_norms: FloatArray
    confidence: FloatArray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        ok: npt.NDArray[np.bool_] = (self.validity == Validity.OK) | (self.validity == Validity.LOW_SPEED)
        return ok

    def row(self, k: int) -> Estimate:
        """Row k as an :class:`Estimate` (for comparisons with the streaming form)."""
        return Estimate(
            t_s=float(self.t_s[k]),
            location=int(self.location[k]),
            validity=Validity(int(self.validity[k])),
            signatures=int(self.signatures[k]),
            residual_norms=tuple(float(x) for x in self.residual_norms[k]),
            confidence=float(self.confidence[k]),
        )


@dataclass(frozen=True)
class Inputs:
    """Observer inputs on the sampling grid (batch form), SI units.

    ``omega_e_rad_s``: crank speed; ``omega_w_rad_s``: wheel speed (mean of the driven wheels, signed when the
    direction is known); ``T_e_Nm``: estimated mean engine torque (NaN where missing). Optional discrete outputs psi:
    ``clutch_pressed`` (bool or NaN-free float 0/1, NaN when unknown) and ``reverse`` (reverse light / direction).
    """

    t_s: FloatArray
    omega_e_rad_s: FloatArray
    omega_w_rad_s: FloatArray
    T_e_Nm: FloatArray
    clutch_pressed: FloatArray | None = None
    reverse: FloatArray | None = None

    def __post_init__(self) -> None:
        n = self.t_s.shape[0]
        for name in ("omega_e_rad_s", "omega_w_rad_s", "T_e_Nm"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"Inputs.{name} must have shape ({n},)")

    def __len__(self) -> int:
        return int(self.t_s.shape[0])
