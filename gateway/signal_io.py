"""Reading a response signal: a one-column CSV (optional header line), a .npy array, or stdin."""

from __future__ import annotations

import os
import sys

import numpy as np

from .errors import UsageError


def _parse_csv(text: str, name: str) -> tuple[np.ndarray, list[int]]:
    """The values and the 1-based line number of each."""
    values, lines = [], []
    header_allowed = True
    for lineno, line in enumerate(text.splitlines(), start=1):
        cell = line.strip()
        if not cell:
            continue
        if any(sep in cell for sep in ",;\t"):
            raise UsageError(f"{name}:{lineno}: expected one numeric column, got {cell[:40]!r}")
        try:
            values.append(float(cell))
            lines.append(lineno)
        except ValueError:
            if header_allowed:
                header_allowed = False
                continue
            raise UsageError(f"{name}:{lineno}: not a number: {cell[:40]!r}") from None
        header_allowed = False
    return np.asarray(values, dtype=np.float64), lines


def read_signal(path: str) -> np.ndarray:
    """The samples of ``path`` ('-' for stdin) as float64; clear UsageError on any problem.

    Sample numbers in messages are 1-based; for text input the message starts with the
    file's name and 1-based line number."""
    lines = None
    name = path
    if path == "-":
        name = "<stdin>"
        data, lines = _parse_csv(sys.stdin.read(), name)
    elif path.endswith(".npy"):
        try:
            data = np.load(path, allow_pickle=False)
        except Exception as exc:  # np.load on arbitrary bytes: OSError, ValueError, EOFError, TokenError...
            raise UsageError(f"cannot read {path}: {exc}") from None
        data = np.asarray(data)
        if data.ndim == 2 and 1 in data.shape:
            data = data.reshape(-1)
        if data.ndim != 1 or not np.issubdtype(data.dtype, np.number):
            raise UsageError(f"{path}: expected a 1-D numeric array, got shape {data.shape} {data.dtype}")
        if np.issubdtype(data.dtype, np.complexfloating):
            raise UsageError(f"{path}: complex samples ({data.dtype}); give the real signal (e.g. its real part) "
                             f"as a real array")
        data = data.astype(np.float64)
    else:
        try:
            with open(path, "r", encoding="utf-8") as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"cannot read {path}: {exc}") from None
        name = os.path.basename(path)
        data, lines = _parse_csv(text, name)
    if data.size == 0:
        raise UsageError(f"{path}: no samples")
    bad = np.flatnonzero(~np.isfinite(data))
    if bad.size:
        first = int(bad[0])
        where = f"{name}:{lines[first]}: " if lines is not None else f"{path}: "
        more = f"; {bad.size} non-finite samples in all" if bad.size > 1 else ""
        raise UsageError(f"{where}sample {first + 1} is not finite ({float(data[first])!r}){more}")
    return data

