"""Result rows: the seven-column contract shared by ``track``, ``run`` and ``demo``."""

from __future__ import annotations

import numpy as np

#: Leading columns of every results CSV, in this order (other tools depend on it).
RESULT_COLUMNS = (
    "time_s",
    "mode",
    "freq_hz",
    "damping",
    "freq_sigma_hz",
    "damping_sigma",
    "wavelet_freq_hz",
)
#: Columns that follow them.
EXTRA_COLUMNS = ("status",)

ROW_DTYPE = np.dtype(
    [("time_s", np.float64), ("mode", np.int64)]
    + [(name, np.float64) for name in RESULT_COLUMNS[2:]]
    + [("status", np.int64)]
)


def rows_from_estimates(estimates: np.ndarray, mode: int, fs: float) -> np.ndarray:
    """ROW_DTYPE rows of one mode's estimates (time = newest input sample used)."""
    rows = np.zeros(len(estimates), dtype=ROW_DTYPE)
    rows["time_s"] = estimates["index"].astype(np.float64) / fs
    rows["mode"] = mode
    for name in RESULT_COLUMNS[2:]:
        rows[name] = estimates[name]
    rows["status"] = estimates["status"]
    return rows


def merge_order(rows: np.ndarray) -> np.ndarray:
    """The permutation that puts rows in time order, then mode order (stable)."""
    return np.lexsort((rows["mode"], rows["time_s"]))


def merge(per_mode: list[np.ndarray]) -> np.ndarray:
    """All modes' rows in time order, then mode order."""
    if not per_mode:
        return np.zeros(0, dtype=ROW_DTYPE)
    rows = np.concatenate(per_mode)
    return rows[merge_order(rows)]


def read_channels(path: str) -> np.ndarray | None:
    """The ``channel`` column of a results CSV (one name per row, as read_results' rows), or
    None when the file has none (one channel tracked)."""
    import csv

    with open(path, "r", encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        if "channel" not in header:
            return None
        at = header.index("channel")
        return np.array([row[at] for row in reader if row], dtype=object)


def read_results(path: str) -> np.ndarray:
    """Rows of a results CSV written by a CsvSink."""
    with open(path, "r", encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    if tuple(header[: len(RESULT_COLUMNS)]) != RESULT_COLUMNS:
        raise ValueError(f"{path}: not a results file (header {header[:7]})")
    known = [i for i, name in enumerate(header) if name in ROW_DTYPE.names]  # e.g. not "channel"
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, usecols=known)
    rows = np.zeros(len(data), dtype=ROW_DTYPE)
    for j, i in enumerate(known):
        rows[header[i]] = data[:, j]
    return rows
