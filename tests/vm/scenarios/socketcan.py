"""The VM tier's SocketCAN scenarios: gearcan processes and can-utils peers on a real kernel bus (vcan0, vcan1).

One process per peer, as on a bench: ``gearcan run`` (the daemon), ``gearcan sim`` (the ECUs), ``candump``,
``canplayer``, ``cangen``. Each scenario returns measurements; ``tests/vm/test_socketcan.py`` asserts on them.
Usage: ``socketcan.py --results DIR [--python PY] [SCENARIO...]`` (as root, with vcan0/vcan1 or the right to add them).
"""

from __future__ import annotations

import time
from typing import Any

from common import Ctx, candump, ensure_vcan, main, parse_candump, run


def smoke(ctx: Ctx) -> dict[str, Any]:
    """python-can's socketcan bus from the project's venv against candump and cansend, and a kernel filter."""
    import can

    ensure_vcan("vcan0", "vcan1")
    t = time.monotonic()
    help_proc = run(ctx.gearcan("--help"))
    gearcan_help_s = time.monotonic() - t
    sent = [bytes([i] * 8) for i in range(20)]
    received: list[tuple[int, str, float]] = []
    with candump(ctx, "smoke", "vcan0") as dump:
        with can.Bus(
            interface="socketcan", channel="vcan0", can_filters=[{"can_id": 0x123, "can_mask": 0x7FF}]
        ) as bus:
            for payload in sent:
                bus.send(can.Message(arbitration_id=0x200, data=payload, is_extended_id=False))
            for i in range(5):
                run(["cansend", "vcan0", "124#01"])
                run(["cansend", "vcan0", f"123#{i:02X}"])
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline and len(received) < 10:
                msg = bus.recv(0.5)
                if msg is not None:
                    received.append((msg.arbitration_id, msg.data.hex(), msg.timestamp))
    frames = parse_candump(dump)
    return {
        "gearcan_help_rc": help_proc.returncode,
        "gearcan_help_s": round(gearcan_help_s, 2),
        "python_sent": [p.hex() for p in sent],
        "candump_0x200": [f.data.hex() for f in frames if f.can_id == 0x200],
        "candump_0x123": [f.data.hex() for f in frames if f.can_id == 0x123],
        "candump_0x124": [f.data.hex() for f in frames if f.can_id == 0x124],
        "python_received": [[hex(i), d] for i, d, _ in received],
        "python_rx_timestamps": [ts for _, _, ts in received],
        "wall_time": time.time(),
    }


SCENARIOS = {
    "smoke": smoke,
}

if __name__ == "__main__":
    raise SystemExit(main(SCENARIOS))
