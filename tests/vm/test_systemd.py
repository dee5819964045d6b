"""systemd tier: the project's real units (systemd/gearcan.service, gearcan@.service) under systemd as PID 1.

The units run unchanged but for a drop-in (ExecStart from the venv relocated to /opt/gearcan, configs for vcan0 and
vcan1, no ExecStartPre, SCHED_OTHER and a start-up allowance for emulation); see tests/vm/scenarios/systemd.py.
Tests ending in ``_realtime`` assert 12 ms-loop time bounds; in the VM they skip unless it is fast enough.
"""

from __future__ import annotations

import json

import pytest
from vmharness import VmRun

PERIOD_MS = 12.0
DYNAMIC_UID_MIN, DYNAMIC_UID_MAX = 61184, 65519
UNIT, UNIT1 = "gearcan.service", "gearcan@vcan1.service"


def _show(name: str, value: object) -> None:
    print(f"\n[vm] {name}: {json.dumps(value, default=str)}")


def _uids(status_uid: str | None) -> list[int]:
    assert status_uid, "no Uid line for the main process"
    return [int(x) for x in status_uid.split()]


def test_notify_service_under_the_hardening_from_relocated_venv(systemd_run: VmRun) -> None:
    d = systemd_run.scenario("sd_smoke")
    _show("sd_smoke", {k: d[k] for k in ("start_s", "props", "uid", "exposure", "install_s")})
    assert d["start_rc"] == 0, d["start_err"] + "\n" + "\n".join(d["journal_tail"])
    assert d["props"]["ActiveState"] == "active"
    assert d["start_s"] >= 1.0  # the script sleeps 1 s before READY=1
    assert d["frames"] > 0  # its AF_CAN frames are on vcan0
    assert all(u != 0 for u in _uids(d["uid"]))


def _units(run: VmRun, part: str) -> dict:
    d = run.scenario("sd_units")
    if part not in d:
        pytest.fail(f"sd_units did not reach {part!r}: {d.get('error')}\n{d.get('traceback', '')}")
    return dict(d[part])


def test_start_returns_only_after_ready(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "start")
    _show("start", d)
    assert d["rc"] == 0, d["err"] + "\n" + "\n".join(d["journal_tail"])
    assert d["state_at_return"] == "active" and d["sub_at_return"] == "running"
    assert d["exec_after_call"] and d["active_before_return"]
    # systemctl blocked through the whole activation (exec -> READY=1), which takes seconds here
    assert d["call_to_return_s"] >= d["exec_to_active_s"] > 0


def test_status_shows_status_line(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "status")
    _show("status", d["line"])
    assert d["line"] and "gear" in d["line"], d["text"]


def test_runs_unprivileged_without_capabilities(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "identity")
    _show("identity", d)
    assert all(u != 0 for u in _uids(d["uid"]))
    assert all(DYNAMIC_UID_MIN <= u <= DYNAMIC_UID_MAX for u in _uids(d["uid"])) or d["user"].get("User")
    for key in ("cap_eff", "cap_prm", "cap_bnd", "cap_amb"):
        assert int(d[key], 16) == 0, f"{key} = {d[key]}"
    assert d["no_new_privs"] == "1"


def test_watchdog_restarts_a_stopped_daemon(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "watchdog")
    _show("watchdog", d)
    assert d["restarted"] and d["nrestarts"] == 1
    assert d["journal_watchdog"], "no watchdog line in the journal"
    # the last ping was at most WatchdogSec/2 before the STOP; + the SIGABRT'd process's exit (s under emulation)
    assert d["stop_to_new_exec_s"] <= d["watchdog_s"] + d["restart_sec_s"] + 1.0


def test_segv_is_restarted(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "segv")
    _show("segv", d)
    assert d["restarted"] and d["nrestarts"] == 1
    assert d["journal_segv"], "no SEGV line in the journal"


def test_reload_keeps_the_process_and_the_output(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "reload")
    _show("reload", d)
    assert d["rc"] == 0
    assert d["same_pid"]
    assert d["journal_reload"], "no reload line in the journal"


def test_reload_without_output_gap_realtime(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "reload")
    systemd_run.require_realtime()
    assert d["max_gap_ms"] <= 2 * PERIOD_MS


def test_stop_is_clean(systemd_run: VmRun) -> None:
    assert _units(systemd_run, "back_active")["gearcan"], "gearcan.service was not running before the stop"
    d = _units(systemd_run, "stop")
    _show("stop", d)
    s = d[UNIT]
    assert s["rc"] == 0 and s["Result"] == "success" and s["ExecMainStatus"] == "0"
    assert not s["sigkill"]


def test_stop_within_1s_realtime(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "stop")
    systemd_run.require_realtime()
    assert d[UNIT]["stop_s"] <= 1.0


def test_journal_has_service_log_lines(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "journal")
    assert d["lines"] > 0 and d["running_line"], d["tail"]


def test_security_exposure_at_most_1_5(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "exposure")
    _show("exposure", d)
    assert d[UNIT] is not None and d[UNIT] <= 1.5
    assert d[UNIT1] is not None and d[UNIT1] <= 1.5


def test_template_instance_side_by_side(systemd_run: VmRun) -> None:
    d = _units(systemd_run, "instances")
    _show("instances", d)
    assert d["vcan1_state"] == "active"
    assert d["vcan0_frames"] > 100 and d["vcan1_frames"] > 100
    assert d["vcan0_ids"] == ["0x3f0"] and d["vcan1_ids"] == ["0x3f1"]
