"""The validation plant (detailed hybrid driveline H_M), its sensors and CAN timing, and the maneuver library.

Public interface (see docs/sim.md): ``simulate(maneuver, seed=0, **overrides) -> SimRun``, ``named_maneuvers()``,
``suite("quick" | "full", seed=0) -> list[ManeuverSpec]``, and the record types ``SimRun``, ``Truth``,
``EngineFrames``, ``AbsFrames``, ``TransmissionFrames``, ``BodyFrames``. This package never imports
``gearcan.core``: the plant has its own parameters (``PlantVehicle``) on purpose.
"""

from __future__ import annotations

from .driver import Style
from .maneuvers import ManeuverSpec, engagement_count, named_maneuvers, random_spec, suite
from .params import DEFAULT_PLANT, PlantVehicle
from .run import AbsFrames, BodyFrames, EngineFrames, SimRun, TransmissionFrames, Truth, simulate
from .sensors import SensorConfig

__all__ = [
    "DEFAULT_PLANT",
    "AbsFrames",
    "BodyFrames",
    "EngineFrames",
    "ManeuverSpec",
    "PlantVehicle",
    "SensorConfig",
    "SimRun",
    "Style",
    "TransmissionFrames",
    "Truth",
    "engagement_count",
    "named_maneuvers",
    "random_spec",
    "simulate",
    "suite",
]
