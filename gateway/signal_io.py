"""Reading a response signal: a one-column CSV (optional header line), a .npy array, or stdin;
or several channels of a multi-column one (:func:`read_signals`)."""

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
            raise UsageError(f"{name}:{lineno}: expected one numeric column, got {cell[:40]!r} "
                             f"(choose columns with --channel NAME|INDEX)")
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
        text, name = _read_text(path)
        data, lines = _parse_csv(text, name)
    _check_samples(data, path, name, lines)
    return data


def _read_text(path: str) -> tuple[str, str]:
    """(the text of a file or of stdin for '-', the name messages give it)."""
    if path == "-":
        return sys.stdin.read(), "<stdin>"
    try:
        with open(path, "r", encoding="utf-8") as fh:
            return fh.read(), os.path.basename(path)
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read {path}: {exc}") from None


def _check_samples(data: np.ndarray, path: str, label: str, lines, what: str = "") -> None:
    """No samples, or a non-finite one: UsageError naming the (1-based) sample and its line."""
    if data.size == 0:
        raise UsageError(f"{path}: no samples")
    bad = np.flatnonzero(~np.isfinite(data))
    if bad.size:
        first = int(bad[0])
        where = f"{label}:{lines[first]}: " if lines is not None else f"{path}: "
        more = f"; {bad.size} non-finite samples in all" if bad.size > 1 else ""
        raise UsageError(f"{where}{what}sample {first + 1} is not finite ({float(data[first])!r}){more}")



_SEPARATORS = (",", ";", "\t")


def _columns(text: str, name: str) -> tuple[list[str] | None, list[list[str]], list[int]]:
    """(header names or None, rows of cells, 1-based line numbers) of a delimited text."""
    lines = [(k, line.strip()) for k, line in enumerate(text.splitlines(), start=1) if line.strip()]
    if not lines:
        return None, [], []
    first = lines[0][1]
    sep = next((c for c in _SEPARATORS if c in first), None)
    split = (lambda x: [c.strip() for c in x.split(sep)]) if sep else (lambda x: [x])
    header = None
    cells = split(first)
    try:
        [float(c) for c in cells]
    except ValueError:
        header = cells
        lines = lines[1:]
    return header, [split(x) for _, x in lines], [k for k, _ in lines]


def channel_names(path: str) -> list[str]:
    """The channels of a multi-column input: its header names, or 0, 1, ... without one."""
    return [name for name, _ in _select(path, None, names_only=True)]


def _select(path: str, channels, names_only: bool = False):
    if path.endswith(".npy"):
        try:
            data = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise UsageError(f"cannot read {path}: {exc}") from None
        data = np.asarray(data)
        if data.ndim == 1:
            data = data[:, None]
        if data.ndim != 2 or not np.issubdtype(data.dtype, np.number) or np.issubdtype(data.dtype, np.complexfloating):
            raise UsageError(f"{path}: expected a real numeric array of shape (samples, channels), got "
                             f"{data.shape} {data.dtype}")
        names = [str(k) for k in range(data.shape[1])]
        columns = lambda k: (data[:, k].astype(np.float64), None)  # noqa: E731
        label = path
    else:
        text, label = _read_text(path)
        header, rows, linenos = _columns(text, label)
        width = len(header) if header is not None else (len(rows[0]) if rows else 1)
        names = header if header is not None else [str(k) for k in range(width)]

        def columns(k):
            values = np.empty(len(rows))
            for i, (cells, lineno) in enumerate(zip(rows, linenos)):
                if len(cells) != width:
                    raise UsageError(f"{label}:{lineno}: {len(cells)} columns, the first line has {width}")
                try:
                    values[i] = float(cells[k])
                except ValueError:
                    raise UsageError(f"{label}:{lineno}: not a number in column {names[k]}: {cells[k][:40]!r}") from None
            return values, linenos
    if names_only:
        return [(n, None) for n in names]
    out = []
    for want in channels:
        if want in names:
            k = names.index(want)
        elif want.isdigit() and int(want) < len(names):
            k = int(want)
        else:
            raise UsageError(f"--channel {want}: {path} has the channels {', '.join(names[:20])}")
        values, linenos = columns(k)
        _check_samples(values, path, label, linenos, what=f"channel {names[k]}: ")
        out.append((names[k], values))
    return out


def read_signals(path: str, channels: list[str]) -> list[tuple[str, np.ndarray]]:
    """(name, samples) of each of ``channels`` (a header name, or a 0-based column index) of a
    multi-column CSV (separated by , ; or tab, with an optional header line), a 2-D .npy
    (samples x channels; channels by index) or stdin ('-'). Clear UsageError on any problem."""
    if not channels:
        raise ValueError("no channel named")
    return _select(path, list(channels))
