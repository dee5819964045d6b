"""`gearcan replay`: frames leave at their recorded times (median error < 1 ms on the virtual bus), speed, loops,
filters."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import can
import numpy as np

from gearcan.cli import main as cli_main
from gearcan.tools.replay import read_log, replay


def _write_log(path: Path, n: int = 120, period_s: float = 0.01, seed: int = 0) -> list[can.Message]:
    rng = np.random.default_rng(seed)
    t = 1_700_000_000.0 + np.cumsum(period_s + rng.uniform(-0.002, 0.002, n))
    msgs = [
        can.Message(
            timestamp=float(ti), arbitration_id=0x100 + (i % 3), data=bytes([i % 256] * 8), is_extended_id=False
        )
        for i, ti in enumerate(t)
    ]
    with can.Logger(str(path)) as log:
        for m in msgs:
            log.on_message_received(m)
    return msgs


class _Rx(threading.Thread):
    def __init__(self, channel: str) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.got: list[can.Message] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            m = self.bus.recv(0.05)
            if m is not None:
                self.got.append(m)

    def close(self) -> None:
        self.stop.set()
        self.join(1)
        self.bus.shutdown()


def _errors_ms(sent: list[can.Message], got: list[can.Message], speed: float) -> np.ndarray:
    """Receive times against the recorded schedule, after removing the constant offset between the two clocks (the
    median; aligning on the first frame alone would turn one late first frame into an error of every frame)."""
    log_t = np.array([m.timestamp for m in sent]) / speed
    rx_t = np.array([m.timestamp for m in got])
    d = rx_t - log_t
    return np.abs(d - np.median(d)) * 1e3


def test_replay_timing_error_under_1ms_median(tmp_path: Path) -> None:
    log = tmp_path / "timing.log"
    msgs = _write_log(log)
    rx = _Rx("replay-timing")
    rx.start()
    try:
        with can.Bus(interface="virtual", channel="replay-timing") as bus:
            stats = replay(read_log(log), bus)
        time.sleep(0.1)
    finally:
        rx.close()
    assert stats.sent == len(msgs) and len(rx.got) == len(msgs)
    assert [m.arbitration_id for m in rx.got] == [m.arbitration_id for m in msgs]
    assert [bytes(m.data) for m in rx.got] == [bytes(m.data) for m in msgs]
    err = _errors_ms(msgs, rx.got, 1.0)
    print(f"replay timing error: median {np.median(err):.3f} ms, p95 {np.percentile(err, 95):.3f} ms")
    assert np.median(err) < 1.0
    assert np.median(np.abs(stats.lateness_s)) * 1e3 < 1.0


def test_replay_speed_loops_and_filter(tmp_path: Path) -> None:
    log = tmp_path / "speed.asc"
    msgs = _write_log(log, n=60)
    rx = _Rx("replay-speed")
    rx.start()
    try:
        with can.Bus(interface="virtual", channel="replay-speed") as bus:
            t0 = time.perf_counter()
            stats = replay(read_log(log), bus, speed=4.0, loops=2, only_ids={0x100, 0x101})
            wall = time.perf_counter() - t0
        time.sleep(0.1)
    finally:
        rx.close()
    kept = [m for m in msgs if m.arbitration_id in (0x100, 0x101)]
    assert stats.sent == 2 * len(kept) == len(rx.got)
    assert stats.loops == 2 and stats.skipped == len(msgs) - len(kept)
    span = kept[-1].timestamp - kept[0].timestamp
    assert wall < 2 * span / 2.0  # faster than real time (4x asked); the timing error is the test above
    rx_t = np.array([m.timestamp for m in rx.got[: len(kept)]])
    assert np.all(np.diff(rx_t) >= 0)


def test_replay_cli_with_python_can_bus_options(tmp_path: Path, capsys) -> None:
    log = tmp_path / "cli.log"
    _write_log(log, n=20)
    rc = cli_main(["replay", str(log), "-i", "virtual", "-c", "replay-cli", "--speed", "10"])
    assert rc == 0
    assert "sent 20 frames" in capsys.readouterr().err


def test_replay_cli_missing_file_and_no_bus(tmp_path: Path, capsys) -> None:
    assert cli_main(["replay", str(tmp_path / "nope.log"), "-i", "virtual", "-c", "x"]) != 0
    assert "no such file" in capsys.readouterr().err
    log = tmp_path / "a.log"
    _write_log(log, n=3)
    assert cli_main(["replay", str(log), "--only-inputs", "-i", "virtual", "-c", "x"]) != 0
    assert "--only-inputs needs --config" in capsys.readouterr().err
