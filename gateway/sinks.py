"""Where results go: a results CSV, offline (atomic) or live (streamed), per gateway.output."""

from __future__ import annotations

import numpy as np

from . import output
from .results import EXTRA_COLUMNS, RESULT_COLUMNS

HEADER = ",".join(RESULT_COLUMNS + EXTRA_COLUMNS) + "\n"


class CsvSink:
    """Results CSV at ``target`` (a path, or a :class:`gateway.output.Target` already checked).

    Offline (default): the rows go to a temporary file that replaces the target on
    :meth:`commit`; :meth:`abort` leaves nothing. ``live=True`` (``run``, ``daq``): the file
    appears with the first row and grows, flushed and synced at least once a second (call
    :meth:`poll` from the receive loop); :meth:`commit` and :meth:`abort` both close it with
    every row written, and a run that fails before its first row leaves an existing file as
    it was. ``rotation``: numbered parts (live only, see gateway.output.StreamingFile).

    Use as a context manager: on an exception the sink aborts, else it commits.
    """

    FORMATS = ("%.9f", "%d", "%.10g", "%.10g", "%.10g", "%.10g", "%.10g", "%d")
    ROW_FORMAT = ",".join(FORMATS) + "\n"
    #: Rows formatted by :meth:`write` are handed to the file this many at a time.
    BATCH = 512

    def __init__(self, target, live: bool = False, rotation: output.Rotation | None = None,
                 channels: list[str] | None = None):
        """``channels``: the rows carry a ``channel`` column after the others (their names;
        :meth:`write_rows` gets each row's index into them): only when several channels of one
        input are tracked, so that a single channel's file keeps today's header."""
        if not isinstance(target, output.Target):
            target = output.resolve(target)
        self.target = target
        self.path = target.path
        self.live = live
        self.channels = list(channels) if channels else None
        header = HEADER if self.channels is None else HEADER[:-1] + ",channel\n"
        if live:
            self._stream = output.StreamingFile(target, header, rotation=rotation)
            self._file = None
            self._write = self._stream.write
        else:
            if rotation is not None:
                raise ValueError("rotation is for live sinks")
            self._stream = None
            self._file = output.AtomicFile(target)
            self._file.fh.write(header)
            self._write = self._file.fh.write
        self.rows = 0
        self._pending: list[str] = []  # rows from write() not yet handed to the file

    @property
    def paths(self) -> list[str]:
        """The files written (live: every part so far; offline: the target)."""
        return self._stream.paths if self._stream is not None else [str(self.target)]

    def write_rows(self, rows: np.ndarray, channel: np.ndarray | None = None) -> None:
        """Append ROW_DTYPE rows (with ``channels``: ``channel``, each row's channel index)."""
        if (channel is None) != (self.channels is None):
            raise ValueError("channel indices go with a sink made with channels, and only then")
        if len(rows):
            self._flush()
            # each column as Python numbers once, each row by one % (what np.savetxt does per
            # row, after a copy of every column to float64; 1.6x faster, the same text)
            cols = zip(*(rows[name].tolist() for name in RESULT_COLUMNS + EXTRA_COLUMNS))
            fmt = self.ROW_FORMAT
            if channel is None:
                self._write("".join([fmt % row for row in cols]))
            else:
                names, fmt = self.channels, fmt[:-1] + ",%s\n"
                self._write("".join([fmt % (*row, names[c]) for row, c in zip(cols, channel.tolist())]))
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
            self._write("".join(self._pending))
            self._pending.clear()

    def poll(self) -> None:
        """Live: hand the rows so far to the file if a second has passed (call it about once a
        second, also while no row comes)."""
        if self._stream is not None:
            self._flush()
            self._stream.poll()

    def commit(self) -> None:
        self._flush()
        if self._stream is not None:
            if not self._stream.opened:
                self._stream.write("")  # a complete run with no row: the header alone
            self._stream.close()
        else:
            self._file.commit()

    def abort(self) -> None:
        if self._stream is not None:
            self._flush()  # a live file keeps every row it had
            self._stream.close()
        else:
            self._file.abort()

    def __enter__(self) -> "CsvSink":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()
