"""The firmware test vectors through the kernel on the host under ASan and UBSan.

firmware/host_check.c (the firmware's driver with stdout instead of semihosting) is built with
-fsanitize=address,undefined -fno-sanitize-recover=all in double and in float, so any
out-of-bounds access, signed overflow or undefined conversion in csrc/ aborts the run; its
output must then equal the Python package's builds of the same kernel bit for bit. Skipped,
with the reason, when gcc, make or the sanitizer runtime (libasan, libubsan) is missing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIRMWARE = os.path.join(ROOT, "firmware")
sys.path.insert(0, FIRMWARE)

import compare  # noqa: E402  (firmware/compare.py)

SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all"]


def sanitizer_problem(tmp_dir: str) -> str | None:
    for tool in ("make", "gcc"):
        if shutil.which(tool) is None:
            return f"needs {tool}"
    src, exe = os.path.join(tmp_dir, "probe.c"), os.path.join(tmp_dir, "probe")
    with open(src, "w") as f:
        f.write("int main(void) { return 0; }\n")
    built = subprocess.run(["gcc", *SANITIZE, src, "-o", exe], capture_output=True, text=True)
    if built.returncode != 0:
        return f"gcc lacks the sanitizer runtime (libasan, libubsan): {built.stderr.strip()[:200]}"
    if subprocess.run([exe], capture_output=True).returncode != 0:
        return "sanitized programs do not run here (ASan could not set up its shadow memory)"
    return None


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> str:
    out = str(tmp_path_factory.mktemp("host_check"))
    problem = sanitizer_problem(out)
    if problem:
        pytest.skip(problem)
    targets = [os.path.join(out, name) for name in ("host_double.out", "host_float.out")]
    run = subprocess.run(["make", "-C", FIRMWARE, "-j2", f"BUILD={out}", f"PY={sys.executable}", *targets],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"sanitized host check failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
    return out


@pytest.mark.parametrize("precision", ["double", "float"])
def test_sanitized_kernel_matches_python_build(build, precision):
    stale = compare.stale_extension()
    assert stale is None, stale
    x, cfgs = compare.load_vectors(os.path.join(build, "vectors.npz"))
    with open(os.path.join(build, f"host_{precision}.out")) as f:
        out = compare.parse(f.read())
    results = compare.check_output(f"host-{precision}", out, x, cfgs)
    failures = [f"{r.case}: {'; '.join(r.failures)}" for r in results if not r.ok]
    assert not failures, "\n".join(failures)
    assert all(r.max_abs[name] == 0.0 for r in results for name in compare.FIELDS)
