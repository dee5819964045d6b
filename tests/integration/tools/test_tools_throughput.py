"""Throughput of `gearcan analyze` (a benchmark, not a timed test: it prints the real-time factors).

pytest tests/integration/tools/test_tools_throughput.py -s --benchmark-enable
"""

from __future__ import annotations

import time
from pathlib import Path

from tools_paths import SUBARU_CFG

from gearcan.tools.analyze import run_batch
from gearcan.tools.common import setup
from gearcan.tools.logdecode import decode_log, tick_inputs


def test_analyze_throughput_on_a_whole_bus_log(subaru_log: Path, benchmark) -> None:
    st = setup(SUBARU_CFG)
    times: dict[str, float] = {}

    def analyze() -> int:
        t0 = time.perf_counter()
        decoded, _ = decode_log(subaru_log, st.gateway.decoder)
        ticks = tick_inputs(decoded, st.specs, st.period_s, st.vehicle.signed_reverse)
        t1 = time.perf_counter()
        tl = run_batch(st.estimator, ticks)
        t2 = time.perf_counter()
        times["total"], times["estimate"], times["duration"] = t2 - t0, t2 - t1, float(ticks.t_s[-1])
        return len(tl.t_s)

    n = benchmark(analyze)
    assert n > 1000
    d = times["duration"]
    print(
        f"\nanalyze {subaru_log.name}: {d / times['total']:.0f}x real time (read+decode+hold+estimate), "
        f"estimator {d / times['estimate']:.0f}x"
    )
