"""One direction of imports (ARCHITECTURE.md): firmware_sim (test equipment) may use gateway;
gateway's library code never imports firmware_sim; only the commands that drive simulations
reach it, from the CLI layer; nothing imports a private CLI module (``gateway.cli._*``)."""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: CLI commands that drive simulations and so may import firmware_sim.
SIMULATING_COMMANDS = {"demo", "emulate", "simulate", "bench", "bench_gateway"}


def imported_modules(path: pathlib.Path) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    return names


def python_files(*dirs: str):
    for d in dirs:
        yield from sorted((ROOT / d).rglob("*.py"))


def test_the_scanner_sees_relative_and_absolute_imports(tmp_path, monkeypatch):
    pkg = ROOT / "gateway" / "cli" / "demo.py"
    names = imported_modules(pkg)
    assert "gateway.config" in names  # from ..config import ...
    assert "firmware_sim.hil_loop" in names  # absolute


@pytest.mark.parametrize("path", list(python_files("gateway")), ids=lambda p: str(p.relative_to(ROOT)))
def test_gateway_library_never_imports_firmware_sim(path):
    rel = path.relative_to(ROOT).parts
    if rel[:2] == ("gateway", "cli") and path.stem in SIMULATING_COMMANDS:
        return
    bad = sorted(n for n in imported_modules(path) if n.split(".")[0] == "firmware_sim")
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


@pytest.mark.parametrize("path", list(python_files("gateway", "firmware_sim", "tests", "scripts", "fuzz", "firmware")),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_nothing_imports_a_private_cli_module(path):
    if path.parent == ROOT / "gateway" / "cli":
        return  # the CLI package's own modules
    bad = sorted(n for n in imported_modules(path) if n.startswith("gateway.cli._"))
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
