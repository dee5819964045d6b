"""Session fixtures of the VM tier: one boot (or one native run) per mode, the scenario results for the tests.

Every test under tests/vm is marked ``vm``. ``socketcan_run`` runs all SocketCAN scenarios once (chroot VM or
native), ``systemd_run`` all systemd scenarios once (systemd VM); a test then asserts on one scenario's results,
so failures are reported per scenario. When the tier cannot run here, every test is skipped with the same one-line
reason (or fails, with ``GEARCAN_VM_REQUIRED=1``, as CI may set). Timings are printed in the terminal summary.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import vmharness
from vmharness import VmRun

VM_TIMEOUT_S = {"socketcan": 720.0, "systemd": 720.0}
_runs: dict[str, VmRun] = {}


HERE = Path(__file__).resolve().parent


def _mine(item: pytest.Item) -> bool:
    return HERE in Path(str(item.fspath)).resolve().parents


def pytest_itemcollected(item: pytest.Item) -> None:
    """Every test here is ``vm`` (before ``-m`` selects) and may wait for a boot in its setup."""
    if _mine(item):
        item.add_marker(pytest.mark.vm)
        item.add_marker(pytest.mark.timeout(1800))


@pytest.hookimpl(trylast=True)  # after -m has deselected: nothing to decide when the tier is not selected
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    mine = [item for item in items if _mine(item)]
    required = os.environ.get("GEARCAN_VM_REQUIRED") == "1"  # then the session fixture fails with the reason
    reason = vmharness.quick_unavailable_reason() if mine and not required else None
    for item in mine:
        if reason:  # a skip mark folds into one summary line per file
            item.add_marker(pytest.mark.skip(reason=f"VM tier cannot run here: {reason}"))


def _run(mode: str, tmp_path_factory: pytest.TempPathFactory) -> VmRun:
    if mode in _runs:
        return _runs[mode]
    backend = vmharness.select_backend(mode)
    if backend.kind == "off":
        msg = f"VM tier ({mode}) cannot run here: {backend.reason}"
        if os.environ.get("GEARCAN_VM_REQUIRED") == "1":
            pytest.fail(msg + " (GEARCAN_VM_REQUIRED=1)")
        pytest.skip(msg)
    results_dir = tmp_path_factory.mktemp(f"vm-{mode}")
    info = vmharness.run_scenarios(mode, backend, results_dir, timeout_s=VM_TIMEOUT_S[mode])
    run = VmRun(info, vmharness.load_results(results_dir))
    _runs[mode] = run
    return run


@pytest.fixture(scope="session")
def socketcan_run(tmp_path_factory: pytest.TempPathFactory) -> VmRun:
    return _run("socketcan", tmp_path_factory)


@pytest.fixture(scope="session")
def systemd_run(tmp_path_factory: pytest.TempPathFactory) -> VmRun:
    return _run("systemd", tmp_path_factory)


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if not _runs:
        return
    tr = terminalreporter
    tr.section("vm tier timings")
    for mode, run in _runs.items():
        meta = run.results.get("_meta", {})
        host = run.results.get("_host", {})
        per = ", ".join(f"{k} {v:.0f} s" for k, v in meta.get("scenarios", {}).items())
        tr.write_line(
            f"{mode}: {run.info.backend.kind}, wall {run.info.wall_s:.0f} s (boot to runner "
            f"{meta.get('uptime_at_start_s', '?')} s, boot+shutdown overhead {host.get('overhead_s', '?')} s, "
            f"pre-import {meta.get('preimport_s') or '-'} s); {per}; results {run.info.results_dir}"
        )
