"""csrc/ is warning-clean and cppcheck-clean, as csrc/README.md promises (`make -C firmware lint`).

The lint target compiles every csrc/ source at -O0, -O2, -O3 and -Os with the Makefile's WARN
flags (-Werror) on host gcc (double and float) and arm-none-eabi-gcc (float, default and
firmware-sized limits), then runs cppcheck (--enable=warning,style,performance,portability) in
double and in float. Skipped, with the reason, when a tool is missing (Debian: make gcc
gcc-arm-none-eabi libnewlib-arm-none-eabi cppcheck).
"""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIRMWARE = os.path.join(ROOT, "firmware")

# tool -> the Debian package that provides it
TOOLS = {"make": "make", "gcc": "gcc", "arm-none-eabi-gcc": "gcc-arm-none-eabi", "cppcheck": "cppcheck"}


def missing_tools(tmp_dir: str) -> list[tuple[str, str]]:
    """(what is missing, Debian package) for every tool the lint target needs and cannot find."""
    missing = [(tool, pkg) for tool, pkg in TOOLS.items() if shutil.which(tool) is None]
    if shutil.which("arm-none-eabi-gcc") is not None:
        # The compiler alone is not enough: csrc/ includes <math.h> and <string.h>, newlib's.
        src = os.path.join(tmp_dir, "probe.c")
        with open(src, "w") as f:
            f.write("#include <math.h>\n#include <string.h>\nint probe(void) { return 0; }\n")
        probe = subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16",
                                "-mfloat-abi=hard", "-ffreestanding", "-c", src,
                                "-o", os.path.join(tmp_dir, "probe.o")], capture_output=True, text=True)
        if probe.returncode != 0:
            missing.append(("newlib headers for arm-none-eabi", "libnewlib-arm-none-eabi"))
    return missing


def test_csrc_lint_clean(tmp_path):
    missing = missing_tools(str(tmp_path))
    if missing:
        pytest.skip(f"needs {', '.join(what for what, _ in missing)} "
                    f"(apt-get install {' '.join(pkg for _, pkg in missing)})")
    build = tmp_path / "lint"
    run = subprocess.run(["make", "-C", FIRMWARE, "lint", f"BUILD={build}"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"make -C firmware lint failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
    assert "lint: csrc/ clean" in run.stdout
