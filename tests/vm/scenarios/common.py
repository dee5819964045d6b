"""What the VM tier's scenario runners share: the runner loop, results files, peers (candump, notify socket), decoding.

Runs inside the VM (or natively as root) with the project's venv Python; writes ``<scenario>.json`` files
``{"status": "ok"|"skip"|"error", "reason", "elapsed_s", "data": {...}}`` plus per-scenario logs into the results
folder. The runners measure; the pytest tests in ``tests/vm/`` assert on the measurements.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[3]
OUTPUT_DBC = REPO / "dbc" / "gearcan_output.dbc"
INPUT_DBC = REPO / "dbc" / "example_vehicle.dbc"


class Skip(Exception):
    """A scenario cannot run yet (a component is a stub); the message says which and why."""


class ForkProc:
    """A ``gearcan`` command in a forked child of the pre-imported runner: a separate process, started in ms.

    Under software emulation one Python start that imports numpy/scipy/cantools/python-can takes minutes, so the
    VM runner imports the gearcan stack once and forks a child per command (``gearcan.cli.main(argv)``), instead
    of exec-ing ``python -m gearcan`` each time. Same interface as the part of ``subprocess.Popen`` used here.
    """

    def __init__(self, args: list[str], log: Path, env: dict[str, str] | None) -> None:
        self.args = args
        self.returncode: int | None = None
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            rc = 1
            try:
                fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
                null = os.open(os.devnull, os.O_RDONLY)
                os.dup2(null, 0)
                os.dup2(fd, 1)
                os.dup2(fd, 2)
                for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGCHLD):
                    signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)
                if env is not None:
                    os.environ.clear()
                    os.environ.update(env)
                sys.argv = ["gearcan", *args]
                from gearcan.cli import main as gearcan_main

                rc = int(gearcan_main(args) or 0)
            except SystemExit as exc:
                rc = exc.code if isinstance(exc.code, int) else 1
            except BaseException:
                traceback.print_exc()
                rc = 1
            finally:
                try:
                    sys.stdout.flush()
                    sys.stderr.flush()
                finally:
                    os._exit(rc)
        self.pid = pid

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
            time.sleep(0.05)
        assert self.returncode is not None
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


PREIMPORT = (
    "gearcan.cli",
    "gearcan.commands.run",
    "gearcan.commands.sim",
    "gearcan.commands.analyze",
    "gearcan.commands.monitor",
    "gearcan.service.monitor",
    "gearcan.config.service",
    "gearcan.service.build",
    "gearcan.service.daemon",
    "gearcan.service.logsetup",
    "gearcan.sim",
    "gearcan.canio.simtraffic",
    "gearcan.tools.hil",
    "gearcan.tools.busopts",
    "gearcan.tools.analyze",
    "gearcan.tools.atomic",
    "gearcan.tools.common",
    "gearcan.bench.metrics",
)
"""What the forked ``gearcan run|sim|analyze|monitor`` use (their lazy imports included), not every module: the
rest (the fleet's dask, calibrate's scipy.ndimage, plots) costs a minute under emulation and nobody here needs it. Nor
``scipy.signal``, which only analyze's batch path imports: that child pays it, during the replay it is compared
with (``replay_vs_analyze``)."""


def preimport_gearcan() -> float:
    """Import what the forked commands use once, so that they start at once; returns seconds."""
    import importlib

    t = time.monotonic()
    for name in PREIMPORT:
        try:
            importlib.import_module(name)
        except Exception:
            pass
    return time.monotonic() - t


@dataclass
class Ctx:
    results: Path
    python: str
    repo: Path
    fork: bool = False
    t0: float = field(default_factory=time.monotonic)
    procs: list[Any] = field(default_factory=list)

    def run_gearcan(self, name: str, args: list[str], env: dict[str, str] | None = None) -> Any:
        """Start ``gearcan ARGS`` as its own process (forked when ``fork``), output into ``<name>.log``."""
        if not self.fork:
            return self.start(name, self.gearcan(*args), env=env)
        log = self.path(f"{name}.log")
        with log.open("a") as f:
            f.write(f"$ gearcan {' '.join(args)}   (forked)\n")
        proc = ForkProc(args, log, env)
        self.procs.append(proc)
        return proc

    def path(self, name: str) -> Path:
        return self.results / name

    def gearcan(self, *args: str) -> list[str]:
        return [self.python, "-m", "gearcan", *args]

    def start(self, name: str, cmd: list[str], env: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
        """Start a peer process, stdout+stderr into ``<name>.log`` in the results folder."""
        log = self.path(f"{name}.log").open("ab")
        log.write(f"$ {' '.join(cmd)}\n".encode())
        log.flush()
        proc = subprocess.Popen(  # its own process group: cleanup ends what it started too (a shell's loop)
            cmd,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            cwd=self.repo,
            start_new_session=True,
        )
        log.close()
        self.procs.append(proc)
        return proc

    def cleanup(self) -> None:
        """Kill every peer still running, with its process group (a canplayer left looping would feed the next
        scenario, or the systemd part of a combined boot)."""
        for proc in self.procs:
            if isinstance(proc, subprocess.Popen):
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
            if proc.poll() is None:
                proc.kill()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
        self.procs.clear()


def stop(proc: Any, sig: int = signal.SIGINT, timeout_s: float = 5.0) -> tuple[int, float]:
    """Send ``sig``, wait; returns (exit code, seconds it took); kills after ``timeout_s``."""
    t = time.monotonic()
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        rc = proc.wait(timeout=5)
    return rc, time.monotonic() - t


def run(cmd: list[str], timeout_s: float = 120.0, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, cwd=cwd, check=False)


def stub_reason(ctx: Ctx, command: str) -> str | None:
    """Why ``gearcan <command>`` cannot be used yet (its --help says "not implemented yet"), or None."""
    import importlib

    try:
        help_text = str(importlib.import_module(f"gearcan.commands.{command}").HELP)
    except Exception as exc:  # a command module that does not even import
        return f"`gearcan {command}` does not import: {type(exc).__name__}: {exc}"
    if "not implemented yet" in help_text:
        return f"`gearcan {command}` is still a stub (its --help says 'not implemented yet')"
    return None


def require(ctx: Ctx, *commands: str) -> None:
    for c in commands:
        reason = stub_reason(ctx, c)
        if reason:
            raise Skip(reason)


# --- peers --------------------------------------------------------------------------------------------------------
@dataclass
class Frame:
    t_s: float  # kernel receive time stamp (wall clock) as candump prints it
    channel: str
    can_id: int
    data: bytes


def parse_candump(path: Path) -> list[Frame]:
    """``candump -L`` lines: ``(1700000000.123456) vcan0 3F0#0102...``; other lines are ignored."""
    out: list[Frame] = []
    for line in path.read_text(errors="replace").splitlines():
        parts = line.split()
        if len(parts) < 3 or not parts[0].startswith("(") or "#" not in parts[2]:
            continue
        ident, _, payload = parts[2].partition("#")
        if payload.startswith("R"):
            payload = ""
        try:
            out.append(Frame(float(parts[0].strip("()")), parts[1], int(ident, 16), bytes.fromhex(payload)))
        except ValueError:
            continue
    return out


@contextmanager
def candump(ctx: Ctx, name: str, spec: str = "vcan0") -> Iterator[Path]:
    """``candump -L SPEC > <name>.candump`` for the duration of the block (SPEC e.g. ``vcan0,3F0:7FF`` or ``any``)."""
    path = ctx.path(f"{name}.candump")
    with path.open("wb") as out:
        proc = subprocess.Popen(["candump", "-L", spec], stdout=out, stderr=subprocess.DEVNULL)
    time.sleep(0.3)
    try:
        yield path
    finally:
        time.sleep(0.2)
        stop(proc)


class NotifyCapture:
    """An ``AF_UNIX`` datagram socket to set as ``NOTIFY_SOCKET``: records every sd_notify message with its time."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.unlink(missing_ok=True)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.2)
        self.messages: list[tuple[float, str]] = []  # (time.time(), text)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self.messages.append((time.time(), data.decode(errors="replace")))

    def env(self, base: dict[str, str] | None = None) -> dict[str, str]:
        return dict(base if base is not None else os.environ, NOTIFY_SOCKET=str(self.path))

    def first(self, key: str, after: float = 0.0) -> float | None:
        for t, text in self.messages:
            if t >= after and any(line.startswith(key) for line in text.splitlines()):
                return t
        return None

    def statuses(self) -> list[tuple[float, str]]:
        out = []
        for t, text in self.messages:
            for line in text.splitlines():
                if line.startswith("STATUS="):
                    out.append((t, line[len("STATUS=") :]))
        return out

    def count(self, key: str) -> int:
        return sum(1 for _, text in self.messages for line in text.splitlines() if line.startswith(key))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1)
        self.sock.close()
        self.path.unlink(missing_ok=True)


def decode_output(frames: list[Frame], can_id: int | None = None) -> list[dict[str, Any]]:
    """The gearcan output frames decoded with cantools and the output DBC (raw values, plus ``t_s``)."""
    import cantools

    db = cantools.database.load_file(str(OUTPUT_DBC))
    msg = db.get_message_by_name("GearEstimate")
    fid = msg.frame_id if can_id is None else can_id
    out = []
    for f in frames:
        if f.can_id != fid:
            continue
        sig = msg.decode(f.data, decode_choices=False, scaling=True)
        out.append({"t_s": f.t_s, **{k: float(v) for k, v in sig.items()}})
    return out


def gaps_s(times: list[float]) -> list[float]:
    return [b - a for a, b in zip(times, times[1:], strict=False)]


def jitter(times: list[float], period_s: float) -> dict[str, float | int | None]:
    """Output period statistics from consecutive frame times (kernel time stamps)."""
    import numpy as np

    if len(times) < 3:
        return {"n": len(times), "mean_ms": None}
    d = np.diff(np.asarray(times)) * 1000.0
    return {
        "n": len(times),
        "period_ms": period_s * 1000.0,
        "mean_ms": float(d.mean()),
        "std_ms": float(d.std()),
        "p01_ms": float(np.percentile(d, 1)),
        "p50_ms": float(np.percentile(d, 50)),
        "p99_ms": float(np.percentile(d, 99)),
        "max_ms": float(d.max()),
        "min_ms": float(d.min()),
        "over_period_plus_50ms": int((d > period_s * 1000.0 + 50.0).sum()),
    }


def link_stats(iface: str) -> dict[str, int]:
    """rx/tx packet counters of a CAN interface from sysfs."""
    base = Path("/sys/class/net") / iface / "statistics"
    return {k: int((base / k).read_text()) for k in ("rx_packets", "tx_packets", "rx_dropped", "tx_dropped")}


def ip(*args: str) -> None:
    proc = run(["ip", *args], timeout_s=20)
    if proc.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {proc.stderr.strip()}")


def ensure_vcan(*names: str) -> None:
    """Natively the vcan links may not exist yet (the VM creates vcan0 and vcan1 at boot)."""
    for n in names:
        if not Path("/sys/class/net", n).exists():
            ip("link", "add", "dev", n, "type", "vcan")
        ip("link", "set", "up", n)


# --- the runner loop ------------------------------------------------------------------------------------------
Scenario = Callable[[Ctx], dict[str, Any]]


def main(
    scenarios: dict[str, Scenario],
    argv: list[str] | None = None,
    can_fork: bool = True,
    speed: Callable[[Ctx], dict[str, Any]] | None = None,
) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--results", type=Path, required=True)
    parser.add_argument("--python", default=sys.executable)
    parser.add_argument(
        "--backend", default="native", help="native or vm (vm: fork commands from a pre-imported runner)"
    )
    parser.add_argument("only", nargs="*")
    args = parser.parse_args(argv)
    args.results.mkdir(parents=True, exist_ok=True)
    fork = can_fork and os.environ.get("GEARCAN_VM_FORK", "1" if args.backend == "vm" else "0") == "1"
    ctx = Ctx(results=args.results, python=args.python, repo=REPO, fork=fork)
    t_start = time.monotonic()
    preimport_s = preimport_gearcan() if fork else None
    meta: dict[str, Any] = {
        "uname": os.uname().release,
        "python": sys.version.split()[0],
        "executable": sys.executable,
        "backend": args.backend,
        "uptime_at_start_s": _uptime(),
        "fork": fork,
        "preimport_s": None if preimport_s is None else round(preimport_s, 2),
        "scenarios": {},
    }
    meta["speed"] = {"python_loop_1M_s": round(python_loop_s(), 3)}
    if speed is not None:
        try:
            meta["speed"].update(speed(ctx))
        except Exception as exc:
            meta["speed"]["error"] = f"{type(exc).__name__}: {exc}"
    (args.results / "_meta.json").write_text(json.dumps(meta, indent=1))
    selected = [n for n in scenarios if not args.only or n in args.only]
    failed = 0
    for name in selected:
        t = time.monotonic()
        print(f"[vm-tier] {name} ...", flush=True)
        result: dict[str, Any]
        try:
            data = scenarios[name](ctx)
            result = {"status": "ok", "data": data}
        except Skip as exc:
            result = {"status": "skip", "reason": str(exc)}
        except Exception as exc:
            failed += 1
            result = {"status": "error", "reason": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
        finally:
            ctx.cleanup()
        result["elapsed_s"] = round(time.monotonic() - t, 2)
        meta["scenarios"][name] = result["elapsed_s"]
        (args.results / f"{name}.json").write_text(json.dumps(result, indent=1, default=str))
        print(f"[vm-tier] {name}: {result['status']} in {result['elapsed_s']} s {result.get('reason', '')}", flush=True)
        meta["elapsed_s"] = round(time.monotonic() - t_start, 2)
        (args.results / "_meta.json").write_text(json.dumps(meta, indent=1))
    meta["elapsed_s"] = round(time.monotonic() - t_start, 2)
    (args.results / "_meta.json").write_text(json.dumps(meta, indent=1))
    return 1 if failed else 0


def python_loop_s(n: int = 1_000_000) -> float:
    """Seconds for a plain Python loop of n additions: this machine's speed (native ~0.2 s, under TCG ~3 s)."""
    t = time.perf_counter()
    acc = 0
    for i in range(n):
        acc += i
    return time.perf_counter() - t


def _uptime() -> float | None:
    try:
        return float(Path("/proc/uptime").read_text().split()[0])
    except (OSError, ValueError):
        return None
