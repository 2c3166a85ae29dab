"""Where a command's output goes: one policy for every command's output path.

:func:`resolve` runs before any work and refuses, with one line (UsageError), an output that
would destroy data or cannot be written:

* an empty path, a directory, a path whose directory is missing, a location where no file
  can be created (checked by creating and removing a probe file there);
* a path that names one of the command's inputs, however spelt (relative, ``./``, through a
  symlink, a hard link);
* a file that cannot be replaced (no write permission on its directory).

What is written:

* A regular file is written through a temporary file in the same directory, renamed into
  place on success and removed on every failure path (:class:`AtomicFile`): the old file
  stays as it was until the new one is complete. The new file gets an existing file's
  permission bits, else the user's umask (as ``open`` gives them).
* A symlink's target is replaced, the link stays.
* A FIFO, a character device (``/dev/null``), ``-`` and ``/dev/stdout`` are written into
  directly (``-``: standard output), never replaced by a regular file.

Live commands (``run``, ``daq``) stream into the file instead (:class:`StreamingFile`): it
appears with the first rows, so a run that fails before any result leaves an existing file
untouched; from then on the rows reach it at least once a second (flushed and synced), so a
killed process or a power cut leaves every row up to the last second readable there.
``--rotate`` starts a new numbered part by size or age for runs of days.
"""

from __future__ import annotations

import os
import re
import stat
import sys
import tempfile
import time
from dataclasses import dataclass

from .errors import UsageError

STDOUT_NAMES = ("-", "/dev/stdout")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@dataclass(frozen=True)
class Target:
    """A checked output path."""

    spec: str  # as the user typed it
    option: str  # the option that named it, for messages ("--out")
    path: str  # where the bytes go: the real path (symlinks resolved), or the device/FIFO
    kind: str  # "file" (replaced atomically), "stream" (FIFO/device, written into), "stdout"
    mode: int | None  # permission bits to give the new file (None: streams)

    @property
    def is_file(self) -> bool:
        return self.kind == "file"

    def __str__(self) -> str:
        return "standard output" if self.kind == "stdout" else self.spec


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def resolve(spec, option: str = "--out", inputs=(), allow_stream: bool = True) -> Target:
    """Check the output path ``spec`` (see the module docstring); ``inputs`` are the paths the
    command reads (None entries are ignored). ``allow_stream=False`` for outputs that must be
    files (a second file is derived from their name)."""
    spec = os.fspath(spec) if spec is not None else ""
    if spec == "":
        raise UsageError(f"{option} is empty: give a file name")
    if spec in STDOUT_NAMES:
        if not allow_stream:
            raise UsageError(f"{option} {spec}: needs a file name (a second file is written beside it)")
        return Target(spec, option, spec, "stdout", None)
    real = os.path.realpath(spec)
    for src in inputs:
        if src is None or os.fspath(src) in STDOUT_NAMES:
            continue
        if os.path.exists(os.fspath(src)) and _same_file(os.fspath(src), spec):
            raise UsageError(f"{option} {spec} is the input {os.fspath(src)}: choose another output file")
    if os.path.isdir(real):
        raise UsageError(f"{option} {spec} is a directory, not a file")
    if os.path.exists(real):
        st = os.stat(real)
        if stat.S_ISFIFO(st.st_mode) or stat.S_ISCHR(st.st_mode):
            if not allow_stream:
                raise UsageError(f"{option} {spec}: needs a regular file (a second file is written beside it)")
            if not os.access(real, os.W_OK):
                raise UsageError(f"{option} {spec}: not writable")
            return Target(spec, option, real, "stream", None)
        if not stat.S_ISREG(st.st_mode):
            raise UsageError(f"{option} {spec} is not a regular file")
        mode = stat.S_IMODE(st.st_mode)
    else:
        mode = 0o666 & ~_umask()
    directory = os.path.dirname(real)
    if not os.path.isdir(directory):
        raise UsageError(f"{option} {spec}: directory {os.path.dirname(spec) or '.'} does not exist")
    _probe(directory, spec, option)
    return Target(spec, option, real, "file", mode)


def _probe(directory: str, spec: str, option: str) -> None:
    """Create and remove a file in ``directory``: the only sure test that one can be made there."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".modal-gateway-probe-", dir=directory)
    except OSError as exc:
        raise UsageError(f"{option} {spec}: cannot create a file in {os.path.dirname(spec) or '.'} "
                         f"({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


class AtomicFile:
    """A text file at ``target`` that appears only when the block ends without an exception.

    ``with AtomicFile(target) as fh: ...``; :meth:`commit` / :meth:`abort` for explicit use.
    Streams (FIFO, device, stdout) are written into directly.
    """

    def __init__(self, target: Target, binary: bool = False):
        self.target = target
        self._tmp = None
        if target.kind == "stdout":
            self.fh = sys.stdout.buffer if binary else sys.stdout
        elif target.kind == "stream":
            self.fh = open(target.path, "wb" if binary else "w",
                           **({} if binary else {"encoding": "utf-8", "newline": "\n"}))
        else:
            directory, name = os.path.split(target.path)
            try:
                fd, self._tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=directory)
            except OSError as exc:
                raise UsageError(f"{target.option} {target.spec}: cannot write ({exc.strerror or exc})") from None
            os.fchmod(fd, target.mode)
            self.fh = (os.fdopen(fd, "wb") if binary
                       else os.fdopen(fd, "w", encoding="utf-8", newline="\n"))
        self.done = False

    @property
    def temp_path(self) -> str:
        """Where the bytes are while the file is written (the target itself for streams)."""
        return self._tmp or self.target.path

    def commit(self) -> None:
        if self.done:
            return
        self.done = True
        if self.target.kind == "stdout":
            self.fh.flush()
            return
        try:
            self.fh.close()
            if self._tmp is not None:
                os.replace(self._tmp, self.target.path)
                self._tmp = None
        except OSError as exc:
            self.abort()
            raise UsageError(f"{self.target.option} {self.target.spec}: cannot write "
                             f"({exc.strerror or exc})") from None

    def abort(self) -> None:
        self.done = True
        if self.target.kind != "stdout":
            try:
                self.fh.close()
            except OSError:
                pass
        if self._tmp is not None:
            try:
                os.unlink(self._tmp)
            except FileNotFoundError:
                pass
            self._tmp = None

    def __enter__(self):
        return self.fh

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


# ----------------------------------------------------------------------------- live files
_SIZE_UNITS = {"B": 1, "kB": 10**3, "KB": 10**3, "MB": 10**6, "GB": 10**9, "KiB": 2**10, "MiB": 2**20,
               "GiB": 2**30}
_TIME_UNITS = {"s": 1.0, "min": 60.0, "h": 3600.0, "d": 86400.0}


@dataclass(frozen=True)
class Rotation:
    """Start a new part when the current one reaches ``bytes`` or ``seconds`` (None: never)."""

    bytes: int | None = None
    seconds: float | None = None


def parse_rotate(text: str | None, option: str = "--rotate") -> Rotation | None:
    """``100MB``, ``1GiB``, ``30min``, ``6h``, ``1d`` (a number and a unit) -> Rotation."""
    if text is None:
        return None
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?)\s*([A-Za-z]+)\s*", text)
    units = ", ".join(list(_SIZE_UNITS) + list(_TIME_UNITS))
    if not m or (m.group(2) not in _SIZE_UNITS and m.group(2) not in _TIME_UNITS):
        raise UsageError(f"{option} {text!r}: give a size or an age with its unit, e.g. 100MB or 6h ({units})")
    value, unit = float(m.group(1)), m.group(2)
    if unit in _SIZE_UNITS:
        size = int(value * _SIZE_UNITS[unit])
        if size < 4096:
            raise UsageError(f"{option} {text}: parts of at least 4096 bytes")
        return Rotation(bytes=size)
    seconds = value * _TIME_UNITS[unit]
    if not seconds >= 1.0:
        raise UsageError(f"{option} {text}: parts of at least 1 s")
    return Rotation(seconds=seconds)


def part_path(path: str, number: int) -> str:
    """``results.csv``, 3 -> ``results.0003.csv``."""
    stem, ext = os.path.splitext(path)
    return f"{stem}.{number:04d}{ext}"


class StreamingFile:
    """A live text file: ``header`` and appended text reach ``target`` as they come.

    Nothing is created until the first :meth:`write`; the first part is built in a temporary
    file and renamed into place, after which the same file grows. :meth:`poll` (call it about
    once a second from the receive loop, idle or not) and every :meth:`write` hand buffered
    text to the system, and sync it, once ``flush_every`` seconds have passed. With
    ``rotation`` the parts are ``stem.NNNN.ext`` (numbered on from the highest part already
    there, so an earlier run's parts are kept), each with the header.
    """

    def __init__(self, target: Target, header: str, rotation: Rotation | None = None,
                 flush_every: float = 1.0, clock=time.monotonic):
        self.target = target
        self.header = header
        self.rotation = rotation
        self.flush_every = flush_every
        self.clock = clock
        self.fh = None
        self.paths: list[str] = []  # the files written, in order
        self._size = 0
        self._opened_at = 0.0
        self._flushed_at = clock()
        self._dirty = False
        self._part = self._last_part() if rotation is not None and target.is_file else 0

    def _last_part(self) -> int:
        stem, ext = os.path.splitext(os.path.basename(self.target.path))
        pattern = re.compile(re.escape(stem) + r"\.([0-9]{4,})" + re.escape(ext) + "$")
        numbers = [int(m.group(1)) for name in os.listdir(os.path.dirname(self.target.path))
                   if (m := pattern.match(name))]
        return max(numbers, default=0)

    @property
    def opened(self) -> bool:
        return self.fh is not None

    def _open(self) -> None:
        t = self.target
        if t.kind != "file":
            self.fh = AtomicFile(t).fh
            if t.kind == "stream":
                self.fh.reconfigure(line_buffering=True)
            self.fh.write(self.header)
            self.paths.append(str(t))
        else:
            path = t.path
            if self.rotation is not None:
                self._part += 1
                path = part_path(t.path, self._part)
            staged = AtomicFile(Target(t.spec, t.option, path, "file", t.mode))
            staged.fh.write(self.header)
            staged.fh.flush()
            # The part appears complete (header) under its name, then grows in place.
            os.replace(staged.temp_path, path)
            staged._tmp = None
            self.fh = staged.fh
            # Every write (a whole batch of rows) reaches the system at once: a killed process
            # leaves whole rows, never half of one from a full buffer.
            self.fh.reconfigure(line_buffering=True)
            self.paths.append(path)
        self._size = len(self.header)
        self._opened_at = self.clock()

    def write(self, text: str) -> None:
        if self.fh is None:
            self._open()
        elif self.rotation is not None and self._due_rotation():
            self.close()
            self._open()
        self.fh.write(text)
        self._size += len(text)
        self._dirty = True
        if self.clock() - self._flushed_at >= self.flush_every:
            self.flush()

    def _due_rotation(self) -> bool:
        r = self.rotation
        return ((r.bytes is not None and self._size >= r.bytes)
                or (r.seconds is not None and self.clock() - self._opened_at >= r.seconds))

    def poll(self) -> None:
        """Flush if due (from the receive loop, also while no row comes)."""
        if self._dirty and self.clock() - self._flushed_at >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        self._flushed_at = self.clock()
        if self.fh is None or not self._dirty:
            return
        self.fh.flush()
        if self.target.kind == "file":
            os.fsync(self.fh.fileno())
        self._dirty = False

    def close(self) -> None:
        """Flush and close the current part (the file stays)."""
        if self.fh is None:
            return
        self._dirty = True
        self.flush()
        if self.target.kind != "stdout":
            self.fh.close()
        self.fh = None
