"""The VM tier's SocketCAN scenarios: gearcan processes and can-utils peers on a real kernel bus (vcan0, vcan1).

One process per peer, as on a bench: ``gearcan run`` (the daemon), ``gearcan sim`` (the ECUs), ``candump``,
``canplayer``, ``cangen``. Each scenario returns measurements; ``tests/vm/test_socketcan.py`` asserts on them.
Usage: ``socketcan.py --results DIR [--python PY] [SCENARIO...]`` (as root, with vcan0/vcan1 or the right to add them).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

from common import (
    REPO,
    Ctx,
    Frame,
    NotifyCapture,
    candump,
    decode_output,
    ensure_vcan,
    gaps_s,
    ip,
    jitter,
    link_stats,
    main,
    parse_candump,
    require,
    run,
    stop,
    stub_reason,
)

CONFIG = REPO / "config" / "vcan.yaml"
MANEUVER = "paper-launch"
INPUT_IDS = (0x100, 0x1A0, 0x1A4, 0x3E0, 0x3B0)
READY_TIMEOUT_S = 240.0
MONITOR_FRAMES = 300  # 3.6 s of output at 12 ms, well inside the maneuver
GEAR_NAMES = {0: "N", 9: "R", 15: ""}


def gear_name(code: float) -> str:
    c = int(code)
    return GEAR_NAMES.get(c, str(c))


def write_config(ctx: Ctx, name: str, channel: str = "vcan0", output_id: int | None = None) -> Path:
    """config/vcan.yaml with absolute paths, on ``channel``, stats and bad-input lines every second."""
    import yaml

    cfg = yaml.safe_load(CONFIG.read_text())
    base = CONFIG.parent

    def absolute(p: str) -> str:
        return str((base / p).resolve())

    cfg["dbc"] = [absolute(p) if isinstance(p, str) else p for p in cfg["dbc"]]
    cfg["vehicle"] = absolute(cfg["vehicle"])
    cfg["output"]["dbc"] = absolute(cfg["output"]["dbc"])
    cfg["bus"]["channel"] = channel
    cfg.setdefault("logging", {}).update(stats_interval_s=1.0, bad_input_interval_s=1.0)
    if output_id is not None:
        cfg["output"]["id"] = output_id
        cfg["output"]["data_id"] = output_id
    path = ctx.path(f"{name}.yaml")
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def output_id(ctx: Ctx) -> int:
    import cantools

    return int(
        cantools.database.load_file(str(REPO / "dbc" / "gearcan_output.dbc"))
        .get_message_by_name("GearEstimate")
        .frame_id
    )


class Daemon:
    """``gearcan run [BUS OPTIONS] --config CFG`` with its own notify socket (READY/STATUS/WATCHDOG captured, timed)."""

    def __init__(self, ctx: Ctx, name: str, cfg: Path, bus_args: tuple[str, ...] = ()) -> None:
        self.ctx, self.name = ctx, name
        self.log = ctx.path(f"{name}.log")
        self.notify = NotifyCapture(Path(f"/tmp/gcvm-{name}-{os.getpid()}.sock"))
        env = self.notify.env(dict(os.environ, PYTHONUNBUFFERED="1"))
        self.t_start = time.time()
        self.proc = ctx.run_gearcan(name, ["run", *bus_args, "--config", str(cfg)], env=env)
        self.t_ready: float | None = None

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> float:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            t = self.notify.first("READY=1")
            if t is not None:
                self.t_ready = t
                return t - self.t_start
            if self.proc.poll() is not None:
                raise RuntimeError(f"gearcan run exited {self.proc.returncode} before READY=1: {self.tail()}")
            time.sleep(0.05)
        raise RuntimeError(f"no READY=1 within {timeout_s:.0f} s: {self.tail()}")

    def tail(self, n: int = 8) -> str:
        try:
            return " | ".join(self.log.read_text(errors="replace").strip().splitlines()[-n:])
        except OSError:
            return "(no log)"

    def stop(self) -> tuple[int, float]:
        rc, dt = stop(self.proc, signal.SIGTERM, timeout_s=10.0)
        self.notify.close()
        return rc, dt

    def stats(self) -> list[dict[str, int]]:
        """The daemon's periodic ``stats:`` log lines, parsed (``ticks T (not sent M, skipped S)``)."""
        out = []
        pat = re.compile(r"frames in (\d+) used (\d+), ticks (\d+) \(([^)]*)\)")
        for line in self.log.read_text(errors="replace").splitlines():
            m = pat.search(line)
            if not m:
                continue
            row = {"frames_in": int(m.group(1)), "frames_used": int(m.group(2)), "ticks": int(m.group(3))}
            for part in m.group(4).split(","):
                key, _, n = part.strip().rpartition(" ")
                if n.isdigit():
                    row[key.replace(" ", "_")] = int(n)
            out.append(row)
        return out

    def bad_input(self) -> dict[str, int]:
        """Sum of the rate-limited ``bad input in the last ...: KIND N, ...`` lines, per kind."""
        totals: dict[str, int] = {}
        pat = re.compile(r"bad input in the last [^:]*: (.*) \(total \d+\)")
        for line in self.log.read_text(errors="replace").splitlines():
            m = pat.search(line)
            if not m:
                continue
            for part in m.group(1).split(", "):
                kind, _, n = part.rpartition(" ")
                if n.isdigit():
                    totals[kind] = totals.get(kind, 0) + int(n)
        return totals


def recording(ctx: Ctx) -> tuple[Path, Path]:
    """The ECU traffic of MANEUVER as a candump log made by ``gearcan sim --dry-run --record`` (+ its truth)."""
    log = ctx.path("rec.log")
    if not log.exists():
        proc = ctx.run_gearcan(
            "rec",
            ["sim", "--maneuver", MANEUVER, "--dry-run", "--record", str(log), "--config", str(CONFIG), "--quiet"],
        )
        rc = proc.wait(timeout=300)
        if rc != 0 or not log.exists():
            raise RuntimeError(f"gearcan sim --record failed ({rc})")
    truth = truth_file(log)
    return log, truth


def truth_file(log: Path) -> Path:
    for cand in (log.with_suffix(".truth.csv"), Path(str(log) + ".truth.csv")):
        if cand.exists():
            return cand
    raise RuntimeError(f"no truth side file next to {log}")


def read_truth(path: Path) -> dict[str, Any]:
    import numpy as np

    data = np.genfromtxt(path, delimiter=",", names=True)
    return {"t_s": data["t_s"], "location": data["location"].astype(np.int8), "lever": data["lever"].astype(np.int8)}


def align_offset(dump: list[Frame], log: list[Frame]) -> dict[str, float]:
    """Offset wall - log time from the n-th frame of each input ID in both (median) and its spread."""
    import numpy as np

    diffs = []
    for cid in INPUT_IDS:
        a = [f.t_s for f in dump if f.can_id == cid]
        b = [f.t_s for f in log if f.can_id == cid]
        n = min(len(a), len(b))
        diffs += [a[i] - b[i] for i in range(n)]
    if not diffs:
        raise RuntimeError("no input frame of the log seen on the bus")
    d = np.asarray(diffs)
    med = float(np.median(d))
    return {"offset_s": med, "spread_p99_ms": float(np.percentile(np.abs(d - med), 99) * 1000), "n": int(d.size)}


def score(outputs: list[dict[str, Any]], offset_s: float, truth: dict[str, Any]) -> dict[str, Any]:
    """``gearcan bench``'s metrics of the decoded output frames against the plant truth."""
    import numpy as np

    from gearcan.bench.metrics import score_run, summarize

    t = np.array([o["t_s"] for o in outputs]) - offset_s
    code = np.array([int(o["Gear"]) for o in outputs])
    status = np.array([int(o["Status"]) for o in outputs])
    loc = np.where(code == 9, -1, np.where(code <= 8, code, 0)).astype(np.int8)
    valid = np.isin(status, (1, 2)) & (code != 15)
    keep = (t >= truth["t_s"][0]) & (t <= truth["t_s"][-1])
    m = score_run(truth["t_s"], truth["location"], truth["lever"], t[keep], loc[keep], valid[keep])
    summary = summarize([m])
    return {
        "engagements": [
            {
                "gear": e.location,
                "t_enter_s": round(e.t_enter_s, 3),
                "delay_ms": None if e.missed else round(e.delay_s * 1000, 1),
            }
            for e in m.engagements
        ],
        "within_250ms": summary.get("within_250ms"),
        "missed": sum(1 for e in m.engagements if e.missed),
        "wrong_gear_ticks": m.wrong_gear_ticks,
        "ticks": m.ticks,
        "wrong_gear_fraction": summary.get("wrong_gear_fraction"),
    }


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
        with can.Bus(interface="socketcan", channel="vcan0", can_filters=[{"can_id": 0x123, "can_mask": 0x7FF}]) as bus:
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


def live_sim(ctx: Ctx) -> dict[str, Any]:
    """``gearcan run -i socketcan -c vcan0`` (its config names vcan9) against ``gearcan sim`` as the ECUs; output read
    back with candump + cantools and with ``gearcan monitor``."""
    require(ctx, "run", "sim")
    cfg = write_config(ctx, "live", channel="vcan9")  # the command line's bus options win over the config's
    daemon = Daemon(ctx, "live-daemon", cfg, bus_args=("-i", "socketcan", "-c", "vcan0"))
    ready_s = daemon.wait_ready()
    rec = ctx.path("live-sim.log")
    with candump(ctx, "live", "vcan0") as dump:
        # the consumer's view beside candump: the E2E receiver of `gearcan monitor` on the daemon's output
        monitor = ctx.run_gearcan(
            "live-monitor",
            ["monitor", "-i", "socketcan", "-c", "vcan0", "--config", str(cfg), "--json"]
            + ["--count", str(MONITOR_FRAMES)],
        )
        t_sim = time.time()
        sim = ctx.run_gearcan(
            "live-sim",
            [
                "sim",
                "--maneuver",
                MANEUVER,
                "--config",
                str(cfg),
                "-i",
                "socketcan",
                "-c",
                "vcan0",
                "--record",
                str(rec),
                "--json",
                str(ctx.path("live-sim.json")),
                "--quiet",
            ],
        )
        sim_rc = sim.wait(timeout=300)
        t_sim_end = time.time()
        try:
            monitor_rc = monitor.wait(timeout=60)
        except subprocess.TimeoutExpired:
            monitor_rc = None
        time.sleep(0.5)
    alive = daemon.proc.poll() is None
    rc, stop_s = daemon.stop()
    frames = parse_candump(dump)
    oid = output_id(ctx)
    outputs = decode_output(frames, oid)
    window = [o for o in outputs if t_sim <= o["t_s"] <= t_sim_end]
    al = align_offset(frames, parse_candump(rec))
    truth = read_truth(truth_file(rec))
    return {
        "ready_s": round(ready_s, 2),
        "sim_rc": sim_rc,
        "daemon_alive_after_sim": alive,
        "daemon_rc": rc,
        "stop_s": round(stop_s, 3),
        "n_outputs": len(window),
        "sim_s": round(t_sim_end - t_sim, 2),
        "input_frames": sum(1 for f in frames if f.can_id in INPUT_IDS),
        "jitter": jitter([o["t_s"] for o in window], 0.012),
        "alignment": al,
        "score": score(outputs, al["offset_s"], truth),
        "statuses": sorted({int(o["Status"]) for o in window}),
        "stats": (daemon.stats() or [{}])[-1],
        "monitor_rc": monitor_rc,
        "monitor": monitor_summary(ctx.path("live-monitor.log")),
    }


def monitor_summary(log: Path) -> dict[str, Any]:
    """The last ``summary`` line of ``gearcan monitor --json`` in its log ({} when there is none)."""
    found: dict[str, Any] = {}
    for line in log.read_text(errors="replace").splitlines():
        if line.startswith("{"):
            rec = json.loads(line)
            if rec.get("event") == "summary":
                found = rec
    return found


def changes(times: list[float], gears: list[str]) -> list[tuple[float, str]]:
    out: list[tuple[float, str]] = []
    for t, g in zip(times, gears, strict=True):
        if not out or out[-1][1] != g:
            out.append((t, g))
    return out


def replay_vs_analyze(ctx: Ctx) -> dict[str, Any]:
    """canplayer replays a ``gearcan sim --record`` log into the daemon; compare with ``gearcan analyze`` on it."""
    require(ctx, "run", "sim", "analyze")
    log, _truth = recording(ctx)
    cfg = write_config(ctx, "replay")
    daemon = Daemon(ctx, "replay-daemon", cfg)
    ready_s = daemon.wait_ready()
    out_dir = ctx.path("replay-analyze")
    analyze = ["analyze", str(log), "--config", str(cfg), "--out", str(out_dir), "--no-plot", "--quiet"]
    # in the VM analyze (its import of scipy.signal alone is a minute there) runs during the replay; natively after
    # it, so that it does not take the daemon's CPU while its timing is judged
    an = ctx.run_gearcan("replay-analyze", analyze) if ctx.fork else None
    with candump(ctx, "replay", "vcan0") as dump:
        player = ctx.start("replay-canplayer", ["canplayer", "-I", str(log)])
        player_rc = player.wait(timeout=300)
        time.sleep(0.5)
    rc, stop_s = daemon.stop()
    if an is None:
        an = ctx.run_gearcan("replay-analyze", analyze)
    an_rc = an.wait(timeout=900)
    if an_rc != 0:
        raise RuntimeError(f"gearcan analyze failed ({an_rc})")
    import csv
    import json

    summary = json.loads((out_dir / "summary.json").read_text())
    t0 = float(summary.get("t0_s") or 0.0)
    rows = list(csv.DictReader((out_dir / "timeline.csv").open()))
    an_t = [float(r["t_s"]) + t0 for r in rows]
    an_g = [r["gear"] if r["status"].upper() in ("VALID", "DEGRADED") else "" for r in rows]
    frames = parse_candump(dump)
    al = align_offset(frames, parse_candump(log))
    outputs = decode_output(frames, output_id(ctx))
    d_t = [o["t_s"] - al["offset_s"] for o in outputs]
    d_g = [gear_name(o["Gear"]) if int(o["Status"]) in (1, 2) else "" for o in outputs]
    lo, hi = max(an_t[0], d_t[0]), min(an_t[-1], d_t[-1])
    d_ch = [c for c in changes(d_t, d_g) if lo <= c[0] <= hi]
    a_ch = [c for c in changes(an_t, an_g) if lo <= c[0] <= hi]
    # each daemon change against the analyze change to the same gear nearest in time
    matched = []
    for t, g in d_ch:
        cands = [ta for ta, ga in a_ch if ga == g]
        matched.append(None if not cands else min((ta - t for ta in cands), key=abs))
    return {
        "ready_s": round(ready_s, 2),
        "canplayer_rc": player_rc,
        "daemon_rc": rc,
        "analyze_rc": an_rc,
        "alignment": al,
        "daemon_changes": [[round(t, 4), g] for t, g in d_ch],
        "analyze_changes": [[round(t, 4), g] for t, g in a_ch],
        "change_dt_ms": [None if m is None else round(m * 1000, 1) for m in matched],
        "period_ms": 12.0,
        "jitter": jitter([o["t_s"] for o in outputs], 0.012),
    }


def can_receivers() -> dict[str, dict[str, Any]]:
    """The kernel's CAN receive lists (``/proc/net/can/rcvlist_fil``, ``rcvlist_sff``): per socket (the ``userdata``
    pointer, hashed) its filter IDs and how many frames each filter matched, i.e. passed to that socket."""
    out: dict[str, dict[str, Any]] = {}
    for name in ("rcvlist_fil", "rcvlist_sff"):
        try:
            text = Path("/proc/net/can", name).read_text()
        except OSError:
            continue
        for line in text.splitlines():
            parts = line.split()
            if len(parts) < 7 or not parts[5].isdigit():
                continue
            try:
                can_id = int(parts[1], 16) & 0x1FFFFFFF
            except ValueError:
                continue
            sock = out.setdefault(parts[4], {"device": parts[0], "ids": [], "matches": 0, "ident": parts[6]})
            sock["ids"].append(can_id)
            sock["matches"] += int(parts[5])
    for sock in out.values():
        sock["ids"] = sorted(set(sock["ids"]))
    return out


def flood(ctx: Ctx) -> dict[str, Any]:
    """``cangen vcan0 -g 0`` floods random IDs while canplayer plays the ECUs: kernel filters keep Python quiet.

    What is judged comes from counters of this run, not from the emulator's speed: the daemon's socket's filter
    statistics (the kernel's receive list, ``can_receivers``), the link's packet counters, the daemon's own count.
    """
    require(ctx, "run", "sim")
    log, _ = recording(ctx)
    cfg = write_config(ctx, "flood")
    daemon = Daemon(ctx, "flood-daemon", cfg)
    ready_s = daemon.wait_ready()
    # the daemon's socket: the only one with filters when no candump runs yet
    mine = {k: v for k, v in can_receivers().items() if v["device"] == "vcan0" and v["ident"] == "raw"}
    link0 = link_stats("vcan0")
    spec = "vcan0," + ",".join(f"{i:03X}:7FF" for i in INPUT_IDS)
    oid = output_id(ctx)
    with candump(ctx, "flood-out", f"vcan0,{oid:03X}:7FF") as out_dump, candump(ctx, "flood-in", spec) as in_dump:
        player = ctx.start("flood-canplayer", ["canplayer", "-l", "i", "-I", str(log)])
        time.sleep(3.0)
        before = link_stats("vcan0")
        t_flood = time.time()
        gen = ctx.start("flood-cangen", ["timeout", "10", "cangen", "vcan0", "-g", "0", "-i"])
        gen.wait(timeout=60)
        t_flood_end = time.time()
        after = link_stats("vcan0")
        alive_after_flood = daemon.proc.poll() is None
        time.sleep(2.0)
        stop(player)
        time.sleep(1.6)  # one more stats line after the last input frame
    stats = daemon.stats()
    bad = daemon.bad_input()
    receivers = can_receivers()
    link1 = link_stats("vcan0")
    rc, stop_s = daemon.stop()
    outputs = parse_candump(out_dump)
    inputs = parse_candump(in_dump)
    out_t = [f.t_s for f in outputs]
    flood_t = [t for t in out_t if t_flood - 0.1 <= t <= t_flood_end + 0.1]
    daemon_socks = [receivers[k] for k in mine if k in receivers]
    kernel_passed = sum(s["matches"] for s in daemon_socks) if daemon_socks else None
    on_bus = link1["rx_packets"] - link0["rx_packets"]
    return {
        "daemon_sockets": daemon_socks,
        "kernel_passed_to_daemon": kernel_passed,
        "frames_on_bus": on_bus,
        "frames_filtered_out": None if kernel_passed is None else on_bus - kernel_passed,
        "ready_s": round(ready_s, 2),
        "daemon_alive_after_flood": alive_after_flood,
        "daemon_rc": rc,
        "stop_s": round(stop_s, 3),
        "flood_s": round(t_flood_end - t_flood, 2),
        "flood_frames": after["tx_packets"] - before["tx_packets"],
        "input_frames_on_bus": len(inputs),
        "daemon_frames_in": stats[-1]["frames_in"] if stats else None,
        "daemon_tick_stats": stats[-1] if stats else None,
        "bad_input": bad,
        "outputs_during_flood": len(flood_t),
        "max_gap_during_flood_ms": round(max(gaps_s(flood_t), default=float("nan")) * 1000, 1),
        "jitter_during_flood": jitter(flood_t, 0.012),
    }


def link_outage(ctx: Ctx) -> dict[str, Any]:
    """ip link set vcan0 down/up, then ip link del/re-add, under the daemon: status shows it, output resumes."""
    require(ctx, "run", "sim")
    log, _ = recording(ctx)
    cfg = write_config(ctx, "link")
    daemon = Daemon(ctx, "link-daemon", cfg)
    ready_s = daemon.wait_ready()
    pid = daemon.proc.pid
    oid = output_id(ctx)
    events: dict[str, float] = {}
    with candump(ctx, "link", f"any,{oid:03X}:7FF") as dump:
        # canplayer exits when its interface goes away: restart it in a loop, as a bench script would
        player = ctx.start(
            "link-canplayer", ["sh", "-c", f"while :; do canplayer -l i -I {log} 2>/dev/null; sleep 0.1; done"]
        )
        time.sleep(3.0)
        events["down"] = time.time()
        ip("link", "set", "vcan0", "down")
        time.sleep(2.0)
        ip("link", "set", "vcan0", "up")
        events["up"] = time.time()
        time.sleep(3.0)
        events["del"] = time.time()
        ip("link", "del", "dev", "vcan0")
        time.sleep(2.0)
        ip("link", "add", "dev", "vcan0", "type", "vcan")
        ip("link", "set", "up", "vcan0")
        events["readd"] = time.time()
        time.sleep(4.0)
        alive = daemon.proc.poll() is None
        os.killpg(player.pid, signal.SIGKILL)  # the loop and its canplayer -l i (its own group: ctx.start)
    statuses = daemon.notify.statuses()
    ready_count = daemon.notify.count("READY=1")
    rc, stop_s = daemon.stop()
    out_t = [f.t_s for f in parse_candump(dump) if f.channel == "vcan0"]

    def first_after(t: float) -> float | None:
        later = [x for x in out_t if x >= t]
        return round(later[0] - t, 3) if later else None

    def status_between(a: float, b: float) -> list[str]:
        return [text for t, text in statuses if a <= t <= b]

    return {
        "ready_s": round(ready_s, 2),
        "pid": pid,
        "alive_through": alive,
        "ready_count": ready_count,
        "daemon_rc": rc,
        "resume_after_up_s": first_after(events["up"]),
        "resume_after_readd_s": first_after(events["readd"]),
        "status_during_down": status_between(events["down"] + 0.3, events["up"] + 0.5),
        "status_during_del": status_between(events["del"] + 0.3, events["readd"] + 0.5),
        "status_end": statuses[-1][1] if statuses else None,
        "outputs_total": len(out_t),
    }


def two_instances(ctx: Ctx) -> dict[str, Any]:
    """Two daemons side by side, vcan0 and vcan1, per-interface configs (as gearcan@vcan0 and gearcan@vcan1)."""
    require(ctx, "run", "sim")
    log, _ = recording(ctx)
    base_id = output_id(ctx)
    ids = {"vcan0": base_id, "vcan1": base_id + 1}
    daemons = {ch: Daemon(ctx, f"two-{ch}", write_config(ctx, f"two-{ch}", ch, ids[ch])) for ch in ids}
    ready = {ch: round(d.wait_ready(), 2) for ch, d in daemons.items()}
    with candump(ctx, "two", "any") as dump:
        t_play = time.time()
        p0 = ctx.start("two-canplayer0", ["canplayer", "-I", str(log)])
        p1 = ctx.start("two-canplayer1", ["canplayer", "vcan1=vcan0", "-I", str(log)])
        p0.wait(timeout=300)
        p1.wait(timeout=300)
        t_play_end = time.time()
        time.sleep(0.5)
    result: dict[str, Any] = {
        "ready_s": ready,
        "output_ids": {ch: hex(i) for ch, i in ids.items()},
        "replay_s": round(t_play_end - t_play, 2),
    }
    frames = parse_candump(dump)
    for ch, d in daemons.items():
        rc, stop_s = d.stop()
        own = [o for o in decode_output([f for f in frames if f.channel == ch], ids[ch]) if o["t_s"] <= t_play_end]
        other = [f for f in frames if f.channel == ch and f.can_id in ids.values() and f.can_id != ids[ch]]
        result[ch] = {
            "daemon_rc": rc,
            "stop_s": round(stop_s, 3),
            "outputs": len(own),
            "foreign_outputs": len(other),
            "gears": sorted({gear_name(o["Gear"]) for o in own if int(o["Status"]) in (1, 2)}),
            "jitter": jitter([o["t_s"] for o in own], 0.012),
        }
    return result


def tick_cost(ctx: Ctx) -> dict[str, Any]:
    """The gateway pipeline's CPU time per tick on this machine (decode + estimate + encode, no bus, no sleeping)."""
    if stub_reason(ctx, "run") or stub_reason(ctx, "sim"):
        return {}
    import can

    from gearcan.config.service import load_service_config
    from gearcan.service.build import build_gateway

    log, _ = recording(ctx)
    pipeline = build_gateway(load_service_config(write_config(ctx, "speed"))).pipeline
    msgs = [
        can.Message(timestamp=f.t_s, arbitration_id=f.can_id, data=f.data, is_extended_id=f.can_id > 0x7FF)
        for f in parse_candump(log)[:1500]
    ]
    t_tick, i, n = msgs[0].timestamp, 0, 0
    t = time.perf_counter()
    while i < len(msgs):
        t_tick += 0.012
        while i < len(msgs) and msgs[i].timestamp <= t_tick:
            pipeline.feed(msgs[i], msgs[i].timestamp)
            i += 1
        pipeline.tick(t_tick)
        n += 1
    return {"tick_ms": round((time.perf_counter() - t) / n * 1000, 3), "ticks": n}


SCENARIOS = {
    "smoke": smoke,
    "live_sim": live_sim,
    "replay_vs_analyze": replay_vs_analyze,
    "flood": flood,
    "link_outage": link_outage,
    "two_instances": two_instances,
}

if __name__ == "__main__":
    raise SystemExit(main(SCENARIOS, speed=tick_cost))
