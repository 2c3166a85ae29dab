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
    ROW_FORMAT = ",".join(FORMATS) + "\n"
    #: Rows formatted by :meth:`write` are handed to the file this many at a time.
    BATCH = 512

    def __init__(self, path: str):
        self.path = path
        directory = os.path.dirname(os.path.abspath(path))
        fd, self._tmp = tempfile.mkstemp(prefix=".results-", suffix=".csv", dir=directory)
        self._fh = os.fdopen(fd, "w", encoding="utf-8", newline="\n")
        self._fh.write(",".join(RESULT_COLUMNS + EXTRA_COLUMNS) + "\n")
        self.rows = 0
        self._pending: list[str] = []  # rows from write() not yet handed to the file

    def write_rows(self, rows: np.ndarray) -> None:
        """Append ROW_DTYPE rows."""
        if len(rows):
            self._flush()
            cols = [rows[name] for name in RESULT_COLUMNS + EXTRA_COLUMNS]
            np.savetxt(self._fh, np.column_stack(cols), fmt=self.FORMATS, delimiter=",")
            self.rows += len(rows)

    def write(self, time_s, mode, freq_hz, damping, freq_sigma_hz, damping_sigma, wavelet_freq_hz, status):
        """Append one row (the same text as :meth:`write_rows` gives it)."""
        pending = self._pending
        pending.append(self.ROW_FORMAT % (time_s, mode, freq_hz, damping, freq_sigma_hz, damping_sigma,
                                          wavelet_freq_hz, status))
        self.rows += 1
        if len(pending) >= self.BATCH:
            self._flush()

    def _flush(self) -> None:
        if self._pending:
            self._fh.write("".join(self._pending))
            self._pending.clear()

    def commit(self) -> None:
        self._flush()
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
