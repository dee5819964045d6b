"""SocketCAN tier: gearcan processes and can-utils peers on a real kernel bus (native vcan or the qemu VM).

All scenarios run once per session (``socketcan_run``, tests/vm/scenarios/socketcan.py); each test asserts on one
scenario's measurements. Functional properties are always asserted; real-time bounds (``*_realtime`` tests) are
asserted natively, and in the VM only when it is fast enough to host a 12 ms loop (``VmRun.require_realtime``).
Figures (jitter, resume times, counters) are printed with ``-s`` and kept in the results folder.
"""

from __future__ import annotations

import json

import pytest
from vmharness import VmRun

PERIOD_MS = 12.0
INPUT_IDS = (0x100, 0x1A0, 0x1A4, 0x3E0, 0x3B0)


def _show(name: str, value: object) -> None:
    print(f"\n[vm] {name}: {json.dumps(value, default=str)}")


# --- smoke: python-can from the project's venv on a real kernel bus ------------------------------------------
def test_python_can_socketcan_frames_reach_candump(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("smoke")
    assert d["candump_0x200"] == d["python_sent"]


def test_kernel_filter_passes_only_subscribed_id_from_cansend(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("smoke")
    assert len(d["candump_0x124"]) == 5  # on the bus ...
    assert d["python_received"] == [["0x123", f"{i:02x}"] for i in range(5)]  # ... but never in the filtered socket
    assert all(ts > 1e9 for ts in d["python_rx_timestamps"])  # kernel wall-clock receive stamps


# --- gearcan run against gearcan sim -------------------------------------------------------------------------
def test_daemon_against_sim_sends_decodable_output(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("live_sim")
    _show("live_sim jitter", d["jitter"])
    assert d["sim_rc"] == 0
    assert d["daemon_alive_after_sim"]
    assert d["input_frames"] > 1000
    assert d["n_outputs"] > 0
    assert 1 in d["statuses"] or 2 in d["statuses"], "never a valid estimate"


def test_monitor_reads_daemon_output_with_crc_and_counter_ok(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("live_sim")
    _show("live_sim monitor", d["monitor"])
    m = d["monitor"]
    assert d["monitor_rc"] == 0, "gearcan monitor exits 0: every frame after the first passed the E2E check"
    assert m["frames"] == 300 and m["undecodable"] == 0
    assert m["e2e"].get("OK", 0) >= 299 and m["e2e"].get("WRONG SEQUENCE", 0) <= 1  # only the first (INITIAL)
    assert "WRONGCRC" not in m["p01"] and "REPEATED" not in m["p01"] and "WRONGSEQUENCE" not in m["p01"]


def test_daemon_sigterm_exit_code_0(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("live_sim")
    assert d["daemon_rc"] == 0


def test_daemon_against_sim_meets_spec_realtime(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("live_sim")
    _show("live_sim score", d["score"])
    socketcan_run.require_realtime()
    assert d["score"]["engagements"], "the maneuver has engagements"
    assert d["score"]["missed"] == 0
    assert d["score"]["within_250ms"] == 1.0


def test_daemon_output_cyclic_and_sigterm_within_1s_realtime(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("live_sim")
    socketcan_run.require_realtime()
    assert d["n_outputs"] >= 0.9 * d["sim_s"] * 1000 / PERIOD_MS
    assert d["jitter"]["p50_ms"] == pytest.approx(PERIOD_MS, abs=1.0)
    assert d["stop_s"] <= 1.0


# --- canplayer replay against gearcan analyze ------------------------------------------------------------------
def test_canplayer_replay_and_analyze_both_run(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("replay_vs_analyze")
    assert d["canplayer_rc"] == 0 and d["analyze_rc"] == 0 and d["daemon_rc"] == 0
    assert d["analyze_changes"], "analyze produced no gear timeline"
    assert d["daemon_changes"], "the daemon produced no output during the replay"


def test_canplayer_replay_matches_analyze_within_one_tick_realtime(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("replay_vs_analyze")
    _show("replay changes (daemon)", d["daemon_changes"])
    _show("replay changes (analyze)", d["analyze_changes"])
    _show("replay change dt ms", d["change_dt_ms"])
    socketcan_run.require_realtime()
    assert [g for _, g in d["daemon_changes"]] == [g for _, g in d["analyze_changes"]]
    # canplayer's own timing error (alignment spread) comes on top of the tick
    slack_ms = d["period_ms"] + d["alignment"]["spread_p99_ms"]
    assert all(dt is not None and abs(dt) <= slack_ms for dt in d["change_dt_ms"]), d["change_dt_ms"]


# --- cangen flood: kernel filters ------------------------------------------------------------------------------
def test_flood_never_reaches_python(socketcan_run: VmRun) -> None:
    """Judged on this run's counters, whatever the flood's rate: the kernel's filter statistics of the daemon's
    socket, the link's packet counter, the daemon's own count."""
    d = socketcan_run.scenario("flood")
    keys = ("flood_frames", "frames_on_bus", "kernel_passed_to_daemon", "frames_filtered_out", "daemon_frames_in")
    _show("flood", {k: d[k] for k in (*keys, "input_frames_on_bus", "bad_input", "daemon_sockets")})
    assert d["daemon_sockets"], "the daemon's socket was not in the kernel's receive lists"
    assert sorted({i for s in d["daemon_sockets"] for i in s["ids"]}) == sorted(INPUT_IDS)
    passed = d["kernel_passed_to_daemon"]
    # the flood was real: most of the bus traffic was filtered out before the daemon's socket ...
    assert d["flood_frames"] > 0 and d["frames_filtered_out"] >= passed > 0
    # ... and Python read only what the kernel passed (nothing of an unsubscribed ID)
    assert d["bad_input"].get("unknown_id", 0) == 0, d["bad_input"]
    assert d["daemon_frames_in"] is not None and 0 < d["daemon_frames_in"] <= passed


def test_flood_service_stays_up(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("flood")
    assert d["daemon_alive_after_flood"]
    assert d["outputs_during_flood"] > 0
    assert d["daemon_rc"] == 0


def test_flood_no_tick_missed_by_more_than_50ms_realtime(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("flood")
    _show("flood jitter", d["jitter_during_flood"])
    _show("flood tick stats", d["daemon_tick_stats"])
    socketcan_run.require_realtime()
    assert d["max_gap_during_flood_ms"] <= PERIOD_MS + 50.0
    assert d["daemon_frames_in"] >= 0.99 * d["input_frames_on_bus"]  # no relevant frame dropped


# --- interface down/up and deleted/re-added --------------------------------------------------------------------
def test_link_down_reported_in_status(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("link_outage")
    _show("status while vcan0 down", d["status_during_down"])
    assert d["status_during_down"] and any("bus ok" not in s for s in d["status_during_down"])


def test_link_deleted_reported_in_status(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("link_outage")
    _show("status while vcan0 deleted", d["status_during_del"])
    assert d["status_during_del"] and any("bus ok" not in s for s in d["status_during_del"])


def test_link_outages_resumed_without_restart(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("link_outage")
    _show("resume", {k: d[k] for k in ("resume_after_up_s", "resume_after_readd_s", "status_end")})
    assert d["alive_through"]
    assert d["ready_count"] == 1
    assert d["daemon_rc"] == 0
    assert d["resume_after_up_s"] is not None and d["resume_after_readd_s"] is not None
    assert d["status_end"] and d["status_end"].endswith("bus ok")


def test_link_outages_resumed_within_1s_realtime(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("link_outage")
    socketcan_run.require_realtime()
    assert d["resume_after_up_s"] <= 1.0
    assert d["resume_after_readd_s"] <= 1.0


# --- two instances ---------------------------------------------------------------------------------------------
def test_two_instances_side_by_side(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("two_instances")
    _show("two instances", d)
    for ch in ("vcan0", "vcan1"):
        assert d[ch]["daemon_rc"] == 0
        assert d[ch]["outputs"] > 0
        assert d[ch]["foreign_outputs"] == 0


def test_two_instances_both_identify_realtime(socketcan_run: VmRun) -> None:
    d = socketcan_run.scenario("two_instances")
    socketcan_run.require_realtime()
    for ch in ("vcan0", "vcan1"):
        assert d[ch]["outputs"] >= 0.9 * d["replay_s"] * 1000 / PERIOD_MS
        assert d[ch]["gears"] == d["vcan0"]["gears"] and d[ch]["gears"], "both instances see the same traffic"
