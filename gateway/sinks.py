"""Where results go: a CSV file written atomically (nothing is left behind on failure)."""

from __future__ import annotations

import os
import tempfile

import numpy as np

from .results import EXTRA_COLUMNS, RESULT_COLUMNS


class CsvSink:
    """Results CSV: rows are written to a temporary file that replaces ``path`` on commit.

    Use as a context manager: the file appears only if the block ends without an exception.
    """

    FORMATS = ("%.9f", "%d", "%.10g", "%.10g", "%.10g", "%.10g", "%.10g", "%d")

    def __init__(self, path: str):
        self.path = path
        directory = os.path.dirname(os.path.abspath(path))
        fd, self._tmp = tempfile.mkstemp(prefix=".results-", suffix=".csv", dir=directory)
        self._fh = os.fdopen(fd, "w", encoding="utf-8", newline="\n")
        self._fh.write(",".join(RESULT_COLUMNS + EXTRA_COLUMNS) + "\n")
        self.rows = 0

    def write_rows(self, rows: np.ndarray) -> None:
        """Append ROW_DTYPE rows."""
        if len(rows):
            cols = [rows[name] for name in RESULT_COLUMNS + EXTRA_COLUMNS]
            np.savetxt(self._fh, np.column_stack(cols), fmt=self.FORMATS, delimiter=",")
            self.rows += len(rows)

    def write(self, time_s, mode, freq_hz, damping, freq_sigma_hz, damping_sigma, wavelet_freq_hz, status):
        """Append one row."""
        self._fh.write(
            f"{time_s:.9f},{int(mode)},{freq_hz:.10g},{damping:.10g},{freq_sigma_hz:.10g},"
            f"{damping_sigma:.10g},{wavelet_freq_hz:.10g},{int(status)}\n"
        )
        self.rows += 1

    def commit(self) -> None:
        self._fh.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        self._fh.close()
        try:
            os.unlink(self._tmp)
        except FileNotFoundError:
            pass

    def __enter__(self) -> "CsvSink":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()
