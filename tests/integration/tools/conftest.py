"""Fixtures of the tools tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from tools_paths import SUBARU_LOG


@pytest.fixture
def subaru_log() -> Path:
    if not SUBARU_LOG.is_file():
        pytest.skip(f"shared Subaru log not present ({SUBARU_LOG})")
    return SUBARU_LOG
