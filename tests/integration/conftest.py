"""What the gateway and input integration tests share: a car that sends its front and rear wheel speeds in two
messages (issue 13 item 3), made from the simulated traffic's one-message WheelSpeeds frames."""

from __future__ import annotations

from collections.abc import Iterable
from types import SimpleNamespace
from typing import Any

import can
import pytest

SPLIT_WHEELS = [
    {"name": "WhlFL", "frame_id": 0x300, "start_bit": 0, "length": 16, "scale": 0.01, "unit": "km/h",
     "message": "Fronts", "cycle_time_ms": 20},
    {"name": "WhlFR", "frame_id": 0x300, "start_bit": 16, "length": 16, "scale": 0.01},
    {"name": "WhlRL", "frame_id": 0x301, "start_bit": 0, "length": 16, "scale": 0.01, "unit": "km/h",
     "message": "Rears", "cycle_time_ms": 20},
    {"name": "WhlRR", "frame_id": 0x301, "start_bit": 16, "length": 16, "scale": 0.01},
]  # fmt: skip
"""The user signals of the two messages: Fronts (0x300: FL, FR) and Rears (0x301: RL, RR), 0.01 km/h."""


def split_wheel_signal() -> dict[str, Any]:
    """The config's ``signals.wheel_speed`` for the two messages (front-wheel drive)."""
    return {
        "signals": {"FL": "Fronts.WhlFL", "FR": "Fronts.WhlFR", "RL": "Rears.WhlRL", "RR": "Rears.WhlRR"},
        "combine": "driven_axle",
        "driven_axle": "front",
        "unit": "kmh",
        "max": 300,
    }


def split_wheel_frames(msgs: Iterable[can.Message]) -> list[can.Message]:
    """``msgs`` with each WheelSpeeds frame (0x1A0) as a Fronts frame at its time and a Rears frame 0.5 ms later
    (the 15-bit speeds, the fault bits dropped), in time order."""
    out = []
    for m in msgs:
        if m.arbitration_id != 0x1A0:
            out.append(m)
            continue
        raw = int.from_bytes(m.data, "little")
        v = [(raw >> (16 * i)) & 0x7FFF for i in range(4)]
        for fid, dt, pair in ((0x300, 0.0, v[:2]), (0x301, 0.0005, v[2:])):
            data = pair[0].to_bytes(2, "little") + pair[1].to_bytes(2, "little") + bytes(4)
            out.append(can.Message(timestamp=m.timestamp + dt, arbitration_id=fid, is_extended_id=False, data=data))
    out.sort(key=lambda m: m.timestamp)
    return out


@pytest.fixture
def split_wheels() -> SimpleNamespace:
    """``user_signals``, ``signal()`` (a fresh ``signals.wheel_speed``) and ``frames(msgs)`` of the split car."""
    return SimpleNamespace(user_signals=SPLIT_WHEELS, signal=split_wheel_signal, frames=split_wheel_frames)
