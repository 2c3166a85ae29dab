"""Builds cannot hide: in an installed checkout (``pip install -e .``, what ``make venv`` and
.ci/run do), every C extension that setup.py's ``cffi_modules`` builds must import. The
library falls back to Python (or tests skip) when an extension is missing, which is right
for someone reading the code without a compiler, and wrong here: a broken build would turn
whole test files into skips and still pass.
"""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import os

import pytest

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))


def cffi_modules() -> list[str]:
    """The extension modules setup.py builds: its ``cffi_modules`` entries' FFI builders'
    module names (what ``set_source`` was given)."""
    tree = ast.parse(open(os.path.join(ROOT, "setup.py"), encoding="utf-8").read())
    entries = [elt.value for node in ast.walk(tree) if isinstance(node, ast.keyword) and node.arg == "cffi_modules"
               for elt in node.value.elts]
    from gateway import _build

    return [getattr(_build, entry.split(":")[1])._assigned_source[0] for entry in entries]


def installed() -> bool:
    try:
        dist = importlib.metadata.distribution("modal-gateway")
    except importlib.metadata.PackageNotFoundError:
        return False
    return dist is not None


def test_setup_builds_the_three_extensions():
    assert sorted(cffi_modules()) == ["gateway._mgw_kernel", "gateway._mgw_kernel_f32",
                                      "gateway.protocol._mgw_frames"]


@pytest.mark.skipif(not installed(), reason="not an installed checkout (pip install -e .): "
                                            "the C extensions are not expected to exist")
@pytest.mark.parametrize("module", cffi_modules())
def test_every_c_extension_imports_in_an_installed_checkout(module):
    mod = importlib.import_module(module)  # an ImportError here is the failure
    assert hasattr(mod, "lib") and hasattr(mod, "ffi")
