"""The import rules of the layered design: dependencies point one way (cli -> commands -> service/tools -> core)."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "gearcan"

FORBIDDEN = {
    "core": (
        "can",
        "cantools",
        "time",
        "logging",
        "yaml",
        "gearcan.canio",
        "gearcan.service",
        "gearcan.sim",
        "gearcan.bench",
        "gearcan.tools",
        "gearcan.commands",
        "gearcan.config",
        "gearcan.cli",
        "matplotlib",
    ),
    "sim": (
        "gearcan.core",
        "gearcan.service",
        "gearcan.commands",
        "gearcan.bench",
        "gearcan.tools",
        "gearcan.cli",
        "can",
        "cantools",
    ),
    "bench": ("gearcan.canio", "gearcan.service", "gearcan.commands", "gearcan.cli", "can", "cantools"),
    "canio": ("gearcan.service", "gearcan.commands", "gearcan.tools", "gearcan.bench", "gearcan.cli"),
    "service": ("gearcan.commands", "gearcan.cli", "gearcan.tools"),
    "tools": ("gearcan.commands", "gearcan.cli"),
    "config": ("can", "cantools", "gearcan.canio", "gearcan.service", "gearcan.commands", "gearcan.cli"),
}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def violates(module: str, forbidden: tuple[str, ...]) -> bool:
    return any(module == f or module.startswith(f + ".") for f in forbidden)


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports(layer):
    folder = PKG / layer
    files = sorted(folder.rglob("*.py")) if folder.is_dir() else []
    bad = []
    for f in files:
        if layer == "canio" and f.name == "simtraffic.py":
            allowed_sim = True  # canio turns simulated runs into frames: it may read gearcan.sim
        else:
            allowed_sim = False
        for m in imported_modules(f):
            if violates(m, FORBIDDEN[layer]) and not (allowed_sim and m.startswith("gearcan.sim")):
                bad.append(f"{f.relative_to(PKG)} imports {m}")
    assert not bad, "\n".join(bad)


def test_core_has_no_io():
    for f in (PKG / "core").rglob("*.py"):
        text = f.read_text(encoding="utf-8")
        for word in ("open(", "print(", "time.time(", "time.monotonic("):
            assert word not in text, f"{f.name} uses {word}"
