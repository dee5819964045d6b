"""The VM tier's systemd scenarios: the project's real unit files under systemd as PID 1, with a drop-in for the VM.

Runs as root from vcan-vm's oneshot unit (``--systemd``). Installing gearcan the way a box would have it:

- the interpreter (``sys.base_prefix``, e.g. pyenv's under /root), the checkout and the venv's site-packages are
  bind-mounted to ``/opt/gearcan/{python,src,deps}``, because ``ProtectHome=yes`` and ``PrivateTmp=yes`` hide
  /root, /home and /tmp from the service (status=203/EXEC otherwise); ``/opt/gearcan/venv`` is a venv of that
  interpreter whose .pth files add the checkout and the dependencies. This works wherever the checkout and its
  ``make install`` venv live. ``LD_LIBRARY_PATH`` points at the interpreter's lib (its RUNPATH is under /root).
- ``/etc/gearcan/gearcan.yaml`` and ``/etc/gearcan/vcan1.yaml``: config/vcan.yaml with absolute paths.
- ``systemd/gearcan.service`` and ``systemd/gearcan@.service`` copied unchanged to /etc/systemd/system, plus a
  drop-in ``vm.conf``: ExecStart from the venv, no ExecStartPre (the ``--check`` run would double every start's
  minutes-long import under emulation), TimeoutStartSec=600 (start-up under emulation). The hardening is untouched.

Usage: ``systemd.py --results DIR [--python PY] [SCENARIO...]``.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from pathlib import Path
from typing import Any

from common import REPO, Ctx, candump, decode_output, gaps_s, main, parse_candump, require, run

OPT = Path("/opt/gearcan")
ETC = Path("/etc/gearcan")
UNIT_DIR = Path("/etc/systemd/system")
UNIT = "gearcan.service"
UNIT1 = "gearcan@vcan1.service"
UNIT2 = "gearcan@vcan2.service"
SMOKE = "gearcan-smoke.service"
ACTIVE_TIMEOUT_S = 420.0


def sh(*cmd: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    return run(list(cmd), timeout_s=timeout_s)


def show(unit: str, *props: str) -> dict[str, str]:
    out = sh("systemctl", "show", unit, *(f"-p{p}" for p in props)).stdout
    return dict(line.split("=", 1) for line in out.splitlines() if "=" in line)


def timespan_s(text: str) -> float | None:
    """systemd's time span as ``systemctl show`` prints it ("3s", "500ms", "1min 30s", "infinity") in seconds."""
    units = {"us": 1e-6, "ms": 1e-3, "s": 1.0, "min": 60.0, "h": 3600.0}
    total, found = 0.0, False
    for num, unit in re.findall(r"([0-9.]+)\s*(us|ms|min|s|h)\b", text):
        total += float(num) * units[unit]
        found = True
    if text.isdigit():
        return int(text) / 1e6
    return total if found else None


def mono_usec() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000


def journal(unit: str) -> list[str]:
    return sh("journalctl", "-u", unit, "--no-pager", "-o", "short-monotonic").stdout.splitlines()


class Progress:
    """Every few seconds, the units' state and journal tail into ``progress.txt`` (readable live on the host)."""

    def __init__(self, ctx: Ctx, units: tuple[str, ...], every_s: float = 15.0) -> None:
        import threading

        self.path = ctx.path("progress.txt")
        self.units, self.every_s = units, every_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.every_s):
            parts = [f"--- {time.strftime('%H:%M:%S')} uptime {Path('/proc/uptime').read_text().split()[0]}"]
            for u in self.units:
                parts.append(f"{u}: {show(u, 'ActiveState', 'SubState', 'MainPID', 'NRestarts', 'StatusText')}")
                parts += journal(u)[-4:]
            parts.append(sh("sh", "-c", "top -b -n 1 | head -15").stdout)
            with self.path.open("a") as f:
                f.write("\n".join(parts) + "\n")

    def close(self) -> None:
        self._stop.set()
        for u in self.units:
            self.path.with_name(f"journal-{u}.txt").write_text("\n".join(journal(u)) + "\n")


def wait_for(pred: Any, timeout_s: float, step_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step_s)
    return False


def proc_status(pid: int) -> dict[str, str]:
    out: dict[str, str] = {}
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            k, _, v = line.partition(":")
            out[k] = v.strip()
    except OSError:
        pass
    return out


# --- installing gearcan inside the VM -------------------------------------------------------------------------
def mount_bind(src: str, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    proc = sh("mount", "--bind", src, str(dst))
    if proc.returncode != 0:
        raise RuntimeError(f"mount --bind {src} {dst}: {proc.stderr.strip()}")


def write_configs() -> None:
    import yaml

    src_cfg = REPO / "config" / "vcan.yaml"
    ETC.mkdir(parents=True, exist_ok=True)
    for name, channel, bump in (("gearcan", "vcan0", 0), ("vcan1", "vcan1", 1), ("vcan2", "vcan2", 2)):
        cfg = yaml.safe_load(src_cfg.read_text())

        def opt_path(p: str) -> str:
            return str(OPT / "src" / (src_cfg.parent / p).resolve().relative_to(REPO))

        cfg["dbc"] = [opt_path(p) if isinstance(p, str) else p for p in cfg["dbc"]]
        cfg["vehicle"] = opt_path(cfg["vehicle"])
        cfg["output"]["dbc"] = opt_path(cfg["output"]["dbc"])
        cfg["bus"]["channel"] = channel
        cfg.setdefault("logging", {}).update(stats_interval_s=1.0)
        if bump:
            cfg["output"]["id"] = 0x3F0 + bump
            cfg["output"]["data_id"] = 0x3F0 + bump
        path = ETC / f"{name}.yaml"
        path.write_text(yaml.safe_dump(cfg, sort_keys=False))
        path.chmod(0o644)


def install(ctx: Ctx) -> dict[str, Any]:
    """Bind-mount interpreter, checkout and deps to /opt/gearcan, make the venv, configs, units and drop-ins."""
    t = time.monotonic()
    ver = f"{sys.version_info.major}.{sys.version_info.minor}"
    site = sysconfig.get_paths()["purelib"]
    mount_bind(sys.base_prefix, OPT / "python")
    mount_bind(str(REPO), OPT / "src")
    mount_bind(site, OPT / "deps")
    venv = OPT / "venv"
    (venv / "bin").mkdir(parents=True, exist_ok=True)
    vsite = venv / "lib" / f"python{ver}" / "site-packages"
    vsite.mkdir(parents=True, exist_ok=True)
    (venv / "pyvenv.cfg").write_text(
        f"home = {OPT / 'python' / 'bin'}\ninclude-system-site-packages = false\nversion = {sys.version.split()[0]}\n"
    )
    real = Path(sys.base_prefix) / "bin" / f"python{ver}"
    (venv / "bin" / "python").symlink_to(OPT / "python" / "bin" / real.name)
    (vsite / "00-gearcan-src.pth").write_text(f"{OPT / 'src'}\n")
    (vsite / "01-gearcan-deps.pth").write_text(f"import site; site.addsitedir({str(OPT / 'deps')!r})\n")
    launcher = venv / "bin" / "gearcan"
    launcher.write_text(f"#!{venv / 'bin' / 'python'}\nimport sys\nfrom gearcan.cli import main\nsys.exit(main())\n")
    launcher.chmod(0o755)
    # byte-compile the checkout once (the service has PYTHONDONTWRITEBYTECODE=1 and a read-only file system)
    sh(str(venv / "bin" / "python"), "-m", "compileall", "-q", str(OPT / "src" / "gearcan"), timeout_s=300)
    write_configs()
    env = f"Environment=LD_LIBRARY_PATH={OPT / 'python' / 'lib'}\n"
    # gearcan.service (reload, stop) only: SIGHUP rebuilds the estimator on the main loop, ~5 s under emulation
    # without a watchdog ping; the template instances keep the unit's WatchdogSec for the watchdog test
    extra = {UNIT: "WatchdogSec=30\n", "gearcan@.service": ""}
    for unit, cfg in ((UNIT, "gearcan"), ("gearcan@.service", "%i")):
        shutil.copy(REPO / "systemd" / unit, UNIT_DIR / unit)
        d = UNIT_DIR / f"{unit}.d"
        d.mkdir(exist_ok=True)
        (d / "vm.conf").write_text(
            "# gearcan's VM test tier: the venv under /opt; no ExecStartPre (it doubles the minutes-long start-up\n"
            "# under emulation); SCHED_OTHER: a SCHED_FIFO process importing from the VM's 9p root starves the\n"
            "# kernel workers that serve its own reads (netfs), and start-up then takes > 10 min\n"
            "[Service]\nExecStartPre=\nExecStart=\n"
            f"ExecStart={launcher} run --config {ETC}/{cfg}.yaml\n{env}TimeoutStartSec=600\n"
            "CPUSchedulingPolicy=other\n" + extra[unit]
        )
    # the smoke unit: gearcan.service's hardening with a tiny notify script
    smoke = (REPO / "systemd" / UNIT).read_text()
    smoke = re.sub(r"^ExecStartPre=.*\n", "", smoke, flags=re.M)
    smoke = re.sub(
        r"^ExecStart=.*$",
        f"ExecStart={venv / 'bin' / 'python'} {OPT / 'src' / 'tests' / 'vm' / 'scenarios' / 'notify_smoke.py'}",
        smoke,
        flags=re.M,
    )
    smoke = re.sub(r"^WatchdogSec=.*$", "WatchdogSec=10", smoke, flags=re.M)
    smoke = smoke.replace("[Service]\n", f"[Service]\n{env}", 1)
    (UNIT_DIR / SMOKE).write_text(smoke)
    sh("systemctl", "daemon-reload")
    return {"install_s": round(time.monotonic() - t, 2), "base_prefix": sys.base_prefix, "site": site}


# --- scenarios ------------------------------------------------------------------------------------------------
def smoke(ctx: Ctx) -> dict[str, Any]:
    """A tiny notify service under gearcan.service's hardening, from the relocated venv: start, status, frames."""
    info = install(ctx)
    with candump(ctx, "sd-smoke", "vcan0,7E0:7FF") as dump:
        t = time.monotonic()
        start = sh("systemctl", "start", SMOKE, timeout_s=300)
        start_s = time.monotonic() - t
        props = show(SMOKE, "ActiveState", "SubState", "MainPID", "StatusText", "Result")
        pid = int(props.get("MainPID", "0") or 0)
        st = proc_status(pid) if pid else {}
        time.sleep(1.0)
    sec = security(SMOKE)
    stop_p = sh("systemctl", "stop", SMOKE)
    frames = parse_candump(dump)
    status = sh("systemctl", "status", SMOKE, "--no-pager").stdout
    return {
        **info,
        "start_rc": start.returncode,
        "start_err": start.stderr.strip()[-400:],
        "start_s": round(start_s, 2),
        "props": props,
        "uid": st.get("Uid"),
        "cap_eff": st.get("CapEff"),
        "frames": len(frames),
        "exposure": sec,
        "stop_rc": stop_p.returncode,
        "journal_tail": journal(SMOKE)[-8:],
        "status_text": status[-600:],
    }


def security(unit: str) -> float | None:
    out = sh("systemd-analyze", "security", unit, "--no-pager").stdout
    m = re.search(r"Overall exposure level for \S+: ([0-9.]+)", out)
    return float(m.group(1)) if m else None


def gearcan_units(ctx: Ctx) -> dict[str, Any]:
    """The real units: start/READY, STATUS=, identity, journal, security, reload, watchdog, SEGV, stop."""
    require(ctx, "run")
    if not (REPO / "systemd" / UNIT).exists():
        from common import Skip

        raise Skip("systemd/gearcan.service does not exist yet")
    if not (OPT / "venv").exists():
        install(ctx)
    res: dict[str, Any] = {}
    progress = Progress(ctx, (UNIT, UNIT1, UNIT2))
    try:
        _gearcan_units(ctx, res)
    except Exception as exc:  # keep what was measured; the tests of the missing parts fail on their own
        import traceback

        res["error"] = f"{type(exc).__name__}: {exc}"
        res["traceback"] = traceback.format_exc()
    finally:
        progress.close()
    return res


def _gearcan_units(ctx: Ctx, res: dict[str, Any]) -> dict[str, Any]:
    # 1. three units side by side (one per destructive test, so that nothing waits for a second minutes-long
    #    start-up under emulation); `systemctl start gearcan` must block until READY=1
    if not Path("/sys/class/net/vcan2").exists():
        sh("ip", "link", "add", "dev", "vcan2", "type", "vcan")
        sh("ip", "link", "set", "up", "vcan2")
    sh("systemctl", "start", "--no-block", UNIT1, UNIT2)
    t_call = mono_usec()
    try:
        start = sh(
            "systemctl", "start", UNIT, timeout_s=float(os.environ.get("GEARCAN_VM_START_TIMEOUT_S", ACTIVE_TIMEOUT_S))
        )
    except subprocess.TimeoutExpired:
        res["start"] = {
            "rc": None,
            "err": "systemctl start timed out",
            "journal_tail": journal(UNIT)[-30:],
            "journal1_tail": journal(UNIT1)[-15:],
            "status": sh("systemctl", "status", UNIT, "--no-pager").stdout,
        }
        return res
    t_ret = mono_usec()
    p = show(
        UNIT,
        "ActiveState",
        "SubState",
        "MainPID",
        "ExecMainStartTimestampMonotonic",
        "ActiveEnterTimestampMonotonic",
        "StatusText",
        "NRestarts",
        "User",
        "DynamicUser",
        "Result",
    )
    res["start"] = {
        "rc": p and start.returncode,
        "err": start.stderr.strip()[-600:],
        "call_to_return_s": round((t_ret - t_call) / 1e6, 2),
        "state_at_return": p.get("ActiveState"),
        "sub_at_return": p.get("SubState"),
        "exec_to_active_s": _dt(p, "ExecMainStartTimestampMonotonic", "ActiveEnterTimestampMonotonic"),
        "active_before_return": int(p.get("ActiveEnterTimestampMonotonic", "0") or 0) <= t_ret,
        "exec_after_call": int(p.get("ExecMainStartTimestampMonotonic", "0") or 0) >= t_call,
        "journal_tail": journal(UNIT)[-10:] if start.returncode else [],
    }
    if start.returncode != 0:
        res["status_text"] = sh("systemctl", "status", UNIT, "--no-pager").stdout[-1500:]
        return res
    for u in (UNIT1, UNIT2):
        wait_for(lambda u=u: show(u, "ActiveState").get("ActiveState") in ("active", "failed"), ACTIVE_TIMEOUT_S, 0.5)
    pid = int(p["MainPID"])
    # 2. systemctl status shows STATUS=; identity and capabilities of the main process
    time.sleep(1.5)
    status = sh("systemctl", "status", UNIT, "--no-pager").stdout
    m = re.search(r'Status: "([^"]*)"', status)
    st = proc_status(pid)
    res["status"] = {"line": m.group(1) if m else None, "text": status[-800:]}
    res["identity"] = {
        "uid": st.get("Uid"),
        "gid": st.get("Gid"),
        "cap_eff": st.get("CapEff"),
        "cap_prm": st.get("CapPrm"),
        "cap_bnd": st.get("CapBnd"),
        "cap_amb": st.get("CapAmb"),
        "no_new_privs": st.get("NoNewPrivs"),
        "user": show(UNIT, "User", "DynamicUser"),
    }
    # 3. journal and the security score (the live units: file + drop-in)
    lines = sh("journalctl", "-u", UNIT, "--no-pager", "-o", "cat").stdout.splitlines()
    res["journal"] = {
        "lines": len(lines),
        "running_line": any("gearcan running" in x for x in lines),
        "tail": lines[-5:],
    }
    res["exposure"] = {UNIT: security(UNIT), UNIT1: security(UNIT1)}  # gearcan@vcan2 is the same template
    res["exposure_offline"] = _offline_security()
    # 4. both instances side by side on vcan0 and vcan1, and the reload without a gap
    with candump(ctx, "sd-reload", "any,3F0:7FE") as dump:
        time.sleep(2.0)
        t_reload = time.time()
        reload = sh("systemctl", "reload", UNIT, timeout_s=120)
        t_reload_done = time.time()
        time.sleep(2.0)
    frames = parse_candump(dump)
    v0 = [f.t_s for f in frames if f.channel == "vcan0"]
    v1 = [f.t_s for f in frames if f.channel == "vcan1"]
    before = [t for t in v0 if t < t_reload - 0.05]
    around = [t for t in v0 if t_reload - 0.5 <= t <= t_reload_done + 1.0]
    res["reload"] = {
        "rc": reload.returncode,
        "reload_s": round(t_reload_done - t_reload, 3),
        "max_gap_ms": round(max(gaps_s(around), default=float("nan")) * 1000, 1),
        "max_gap_before_ms": round(max(gaps_s(before), default=float("nan")) * 1000, 1),
        "same_pid": int(show(UNIT, "MainPID")["MainPID"]) == pid,
        "journal_reload": [x for x in journal(UNIT) if "reload" in x.lower()][-3:],
        "nrestarts": show(UNIT, "NRestarts")["NRestarts"],
    }
    res["instances"] = {
        "vcan0_frames": len(v0),
        "vcan1_frames": len(v1),
        "vcan1_ids": sorted({hex(f.can_id) for f in frames if f.channel == "vcan1"}),
        "vcan0_ids": sorted({hex(f.can_id) for f in frames if f.channel == "vcan0"}),
        "vcan1_state": show(UNIT1, "ActiveState")["ActiveState"],
        "decoded_vcan0": len(decode_output([f for f in frames if f.channel == "vcan0"])),
    }
    # 5. kill -STOP gearcan@vcan1 (watchdog) and kill -SEGV gearcan@vcan2, together: both must be restarted
    q = show(UNIT1, "WatchdogUSec", "RestartUSec", "NRestarts", "MainPID", "ActiveState")
    q2 = show(UNIT2, "NRestarts", "MainPID", "ActiveState")
    res["before_kill"] = {UNIT1: q, UNIT2: q2}
    pid1, pid2 = int(q["MainPID"]), int(q2["MainPID"])
    n1, n2 = int(q["NRestarts"]), int(q2["NRestarts"])
    if pid1 <= 0 or pid2 <= 0 or q["ActiveState"] != "active" or q2["ActiveState"] != "active":
        raise RuntimeError(f"the template instances are not running: {res['before_kill']}")
    t_stop = mono_usec()
    os.kill(pid1, signal.SIGSTOP)
    t_segv = mono_usec()
    os.kill(pid2, signal.SIGSEGV)

    def restarted(unit: str, old_pid: int, n_old: int) -> bool:
        s = show(unit, "MainPID", "NRestarts")
        return int(s.get("NRestarts", "0")) > n_old and int(s.get("MainPID", "0")) not in (0, old_pid)

    ok2 = wait_for(lambda: restarted(UNIT2, pid2, n2), 60, 0.05)
    r2 = show(UNIT2, "ExecMainStartTimestampMonotonic", "NRestarts", "MainPID")
    sh("systemctl", "stop", "--no-block", UNIT2)  # done: leave the CPU to the others
    ok1 = wait_for(lambda: restarted(UNIT1, pid1, n1), 120, 0.05)
    r1 = show(UNIT1, "ExecMainStartTimestampMonotonic", "NRestarts", "MainPID")
    sh("systemctl", "stop", "--no-block", UNIT1)

    def usec(p: dict[str, str], key: str) -> float | None:
        return timespan_s(p.get(key, ""))

    res["watchdog"] = {
        "unit": UNIT1,
        "restarted": ok1,
        "watchdog_s": usec(q, "WatchdogUSec"),
        "restart_sec_s": usec(q, "RestartUSec"),
        "stop_to_new_exec_s": round((int(r1["ExecMainStartTimestampMonotonic"]) - t_stop) / 1e6, 3) if ok1 else None,
        "nrestarts": int(r1["NRestarts"]) - n1,
    }
    res["segv"] = {
        "unit": UNIT2,
        "restarted": ok2,
        "segv_to_new_exec_s": round((int(r2["ExecMainStartTimestampMonotonic"]) - t_segv) / 1e6, 3) if ok2 else None,
        "nrestarts": int(r2["NRestarts"]) - n2,
    }
    # 6. `systemctl stop gearcan`, running since step 1: a clean exit within 1 s
    res["back_active"] = {"gearcan": show(UNIT, "ActiveState")["ActiveState"] == "active"}
    t = time.monotonic()
    rc = sh("systemctl", "stop", UNIT, timeout_s=60).returncode
    dt = time.monotonic() - t
    s = show(UNIT, "Result", "ExecMainCode", "ExecMainStatus", "ActiveState", "NRestarts")
    res["stop"] = {
        UNIT: {
            "rc": rc,
            "stop_s": round(dt, 3),
            **s,
            "sigkill": any("SIGKILL" in x or "Killing" in x for x in journal(UNIT)[-10:]),
        }
    }
    wait_for(lambda: show(UNIT1, "ActiveState")["ActiveState"] == "inactive", 30, 0.5)
    time.sleep(1.0)  # journald, starved under emulation, writes the kill lines late
    res["watchdog"]["journal_watchdog"] = [x for x in journal(UNIT1) if "atchdog" in x][-3:]
    res["segv"]["journal_segv"] = [x for x in journal(UNIT2) if "SEGV" in x or "status=11" in x][-3:]
    return res


def _dt(p: dict[str, str], a: str, b: str | None) -> float | None:
    try:
        end = int(p[b]) if b else mono_usec()
        return round((end - int(p[a])) / 1e6, 3)
    except (KeyError, ValueError):
        return None


def _offline_security() -> float | None:
    out = sh("systemd-analyze", "security", "--offline=true", str(REPO / "systemd" / UNIT), "--no-pager").stdout
    m = re.search(r"Overall exposure level for \S+: ([0-9.]+)", out)
    return float(m.group(1)) if m else None


SCENARIOS = {
    "sd_smoke": smoke,
    "sd_units": gearcan_units,
}

if __name__ == "__main__":
    raise SystemExit(main(SCENARIOS, can_fork=False))
