"""A tiny Type=notify service for the systemd smoke scenario: READY after 1 s, STATUS, WATCHDOG, a CAN frame/100 ms.

Runs under the same hardening as gearcan.service, from the relocated venv (/opt/gearcan/venv), and imports
gearcan's sd_notify to prove the checkout is importable there. Sends 0x7E0 frames on vcan0 through a raw AF_CAN
socket so that candump can see the sandboxed process on the bus.
"""

from __future__ import annotations

import os
import socket
import struct
import time

from gearcan.service.sdnotify import SdNotifier


def main() -> int:
    sd = SdNotifier()
    sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    sock.bind(("vcan0",))
    time.sleep(1.0)
    sd.ready(f"smoke uid={os.getuid()}")
    k = 0
    while True:
        sock.send(struct.pack("=IB3x8s", 0x7E0, 8, k.to_bytes(8, "little")))
        if k % 5 == 0:
            sd.watchdog(time.monotonic())
        k += 1
        time.sleep(0.1)


if __name__ == "__main__":
    raise SystemExit(main())
