"""Vehicle parameters of the reduced-order driveline model H_m (paper section 3), SI units.

Conventions (the paper's): tau_i = omega_w / omega_e is the overall ratio from crank to wheel in location i
(tau_R < 0 when the wheel direction is signed, see ``Vehicle.signed_reverse``); k_i, b_i are the driveline
stiffness and damping *referred to the crank*, so that the transmitted torque is
T_cls = k_i * alpha + b_i * (omega_e - omega_w / tau_i), with alpha the torsion angle at the crank side.
j_w is the vehicle's equivalent inertia at the wheel (m r^2 plus the rotating parts).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .types import R


@dataclass(frozen=True, slots=True)
class GearParams:
    """One gear location q_i: ratio tau_i (omega_w/omega_e, dimensionless), k_i [Nm/rad], b_i [Nm s/rad] at crank."""

    location: int
    tau: float
    k_Nm_rad: float
    b_Nms_rad: float


@dataclass(frozen=True)
class Vehicle:
    """Parameters of H_m. ``gears`` lists the forward gears 1..n in order, then R when the car has one."""

    name: str
    j_e_kgm2: float
    """Crankshaft (engine + flywheel) inertia j_e."""
    j_w_kgm2: float
    """Vehicle equivalent inertia at the wheel j_w."""
    b_e_Nms_rad: float
    """Crankshaft viscous coefficient b_e."""
    b_w_Nms_rad: float
    """Driveline equivalent viscous coefficient at the wheel b_w."""
    tire_radius_m: float
    """Dynamic rolling radius, to convert vehicle speed to wheel speed: omega_w = v / r."""
    gears: tuple[GearParams, ...]
    mu_s: float = 0.0
    """Clutch static friction coefficient (torque per unit clutch pressure); used by H_m's guards, not by O."""
    mu_d: float = 0.0
    """Clutch kinetic friction coefficient."""
    sources: dict[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for name in ("j_e_kgm2", "j_w_kgm2", "tire_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Vehicle.{name} must be > 0")
        for name in ("b_e_Nms_rad", "b_w_Nms_rad"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"Vehicle.{name} must be >= 0")
        fwd = [g.location for g in self.gears if g.location != R]
        if fwd != list(range(1, len(fwd) + 1)):
            raise ValueError(f"forward gears must be 1..n in order, got {fwd}")
        if not 1 <= len(fwd) <= 10:
            raise ValueError("a vehicle needs 1..10 forward gears")
        for g in self.gears:
            if g.tau == 0 or g.k_Nm_rad <= 0 or g.b_Nms_rad < 0:
                raise ValueError(f"gear {g.location}: need tau != 0, k > 0, b >= 0")

    @property
    def locations(self) -> tuple[int, ...]:
        """The gear locations (1..n, then R if present), the order of every per-gear array."""
        return tuple(g.location for g in self.gears)

    @property
    def n_forward(self) -> int:
        return sum(1 for g in self.gears if g.location != R)

    @property
    def has_reverse(self) -> bool:
        return any(g.location == R for g in self.gears)

    @property
    def signed_reverse(self) -> bool:
        """True when tau_R < 0, i.e. the wheel speed input carries the direction of travel."""
        return any(g.location == R and g.tau < 0 for g in self.gears)

    def gear(self, location: int) -> GearParams:
        for g in self.gears:
            if g.location == location:
                return g
        raise KeyError(location)
