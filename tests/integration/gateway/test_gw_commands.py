"""Smoke tests of `gearcan demo` and `gearcan perf` (structure only; the figures are not asserted)."""

from __future__ import annotations

import json

from gearcan.cli import main as cli_main
from gearcan.commands.demo import DEMO_TAIL_S
from gearcan.service import perf


def test_demo_runs_and_prints_live_lines_and_a_summary(capsys) -> None:
    rc = cli_main(["demo", "--maneuver", "paper-launch", "--speed", "4", "--duration", "3"])
    out = capsys.readouterr().out
    assert rc == 0
    lines = out.splitlines()
    assert lines[0].startswith("gearcan demo: paper-launch")
    live = [ln for ln in lines if "paper-launch " in ln and "%" in ln]
    assert len(live) >= 10  # a line every 100 ms of simulated time
    assert any(" valid " in ln or "initialising" in ln for ln in live)
    assert "engagements" in out or "no engagement" in out
    # it ends once the inputs have stopped (the output itself is cyclic and never stops): the last live line is
    # at most the tail after the 3 s of input, and the summary counts about one frame per 12 ms tick of that
    assert float(live[-1].split()[0]) <= 3.0 + DEMO_TAIL_S + 0.2
    n_frames = int(out.split(" output frames")[0].rsplit(" ", 1)[-1])
    assert n_frames <= (3.0 + DEMO_TAIL_S + 0.2) / 0.012


def test_perf_pieces(tmp_path) -> None:
    c = perf.measure_compute(perf.DEFAULT_CONFIG, "paper-launch")
    assert c["n"] > 500 and 0 < c["p50"] <= c["p99"] <= c["max"]
    res = perf.PerfResult(compute_tick_ms=c)
    table = perf.format_table(res)
    assert "compute per tick" in table and "max sustained input rate" in table
    assert json.loads(json.dumps(perf.as_dict(res)))["compute_tick_ms"]["n"] == c["n"]


def test_perf_cpu_floor_receives_only_the_subscribed_frames() -> None:
    f = perf.measure_cpu_floor(perf.DEFAULT_CONFIG, 0.5, relevant_fps=200, other_fps=400)
    assert f["sent_relevant"] > 50 and f["sent_other"] > 100
    # the floor's reader runs on the gateway's receive filters: the relevant frames (the last few may still be
    # queued when it stops), none of the others
    assert 0.9 * f["sent_relevant"] <= f["received"] <= f["sent_relevant"]
    assert f["loop_pct"] >= 0 and f["reader_pct"] >= 0 and f["total_pct"] == f["loop_pct"] + f["reader_pct"]
