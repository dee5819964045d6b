"""Paths shared by the tools tests: the shipped configs and the shared Subaru log (tests skip when it is absent)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SUBARU_DIR = ROOT.parent / "shared" / "data" / "subaru-wrx-sti"
SUBARU_LOG = SUBARU_DIR / "allgears.log"
SUBARU_CFG = ROOT / "config" / "subaru-wrx-sti.yaml"
DEMO_CFG = ROOT / "config" / "demo.yaml"
