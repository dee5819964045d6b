"""Fixtures of the tools tests: paths of the shipped configs and the shared Subaru log (skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
SUBARU_DIR = ROOT.parent / "shared" / "data" / "subaru-wrx-sti"
SUBARU_LOG = SUBARU_DIR / "allgears.log"
SUBARU_CFG = ROOT / "config" / "subaru-wrx-sti.yaml"
DEMO_CFG = ROOT / "config" / "demo.yaml"


@pytest.fixture
def subaru_log() -> Path:
    if not SUBARU_LOG.is_file():
        pytest.skip(f"shared Subaru log not present ({SUBARU_LOG})")
    return SUBARU_LOG
