"""An SLCAN (LAWICEL ASCII) USB-CAN adapter, emulated on a pseudo-terminal.

:class:`SlcanDevice` opens a pty pair and bridges its master side to a python-can bus (for
example ``can.Bus(interface="virtual", channel=...)``). A host process opens the slave
side, :attr:`SlcanDevice.port_name`, as a serial port, as with a real adapter::

    bus = can.Bus(interface="slcan", channel=device.port_name, bitrate=500000)

Protocol, as python-can's ``slcan`` interface speaks it (every line ends with CR; the
device answers CR for OK and BEL for an error):

============  =========================================================================
``Sn``        set a standard bit rate (n = 0..9, python-can's table); only when closed
``sxxyy``     set BTR0/BTR1 (accepted, bit rate then unknown); only when closed
``Yn``        CAN FD data bit rate (n = 2, 5: 2 or 5 Mbit/s); only when closed
``O`` / ``L`` open the channel, normal / listen-only; ``C`` close it
``V`` / ``N`` version ``Vhhss`` / serial number ``Nxxxx``
``F``         status flags ``Fxx``; bit 3 (data overrun) = frames dropped since last read
``Zn``        timestamps off / on (4 hex digits, ms mod 60000, after each received frame)
``tiiil..``   standard frame: 3 hex id, DLC 0..8, data; answered ``z`` (``Z`` for the
              extended ``Tiiiiiiiil..``); ``r`` / ``R`` remote frames
``d`` ``b``   CAN FD frame (``b``: bit-rate switch), DLC code 0..F; ``D`` ``B`` extended
============  =========================================================================

Empty lines (python-can sends one for "no FD data bit rate") are answered OK; anything
else is answered BEL. Frames from the bus are forwarded to the host only while the
channel is open. When the host closes the pty (or dies) the device closes the channel and
waits for the next open, so a gateway can disconnect and reconnect.

Three threads: one reads and executes the host's commands (it never blocks on the host,
so a host that writes without reading cannot deadlock the bridge), one moves bus frames
into a FIFO of ``fifo_frames`` lines, one writes the FIFO and the command answers to the
pty. When the FIFO stays full for ``write_timeout`` s (the host has stopped reading),
frames are dropped and the overrun flag is set, as with a real adapter.
"""

from __future__ import annotations

import errno
import os
import select
import string
import threading
import time
import tty
from collections import deque
from typing import Optional

import can
from can.util import CAN_FD_DLC, len2dlc

OK, ERROR = b"\r", b"\a"
BITRATES = {"0": 10000, "1": 20000, "2": 50000, "3": 100000, "4": 125000, "5": 250000,
            "6": 500000, "7": 750000, "8": 1000000, "9": 83300}
DATA_BITRATES = {"2": 2000000, "5": 5000000}
FLAG_DATA_OVERRUN = 0x08
_FRAME_COMMANDS = {  # command -> (id digits, remote, FD, bit-rate switch)
    "t": (3, False, False, False), "T": (8, False, False, False),
    "r": (3, True, False, False), "R": (8, True, False, False),
    "d": (3, False, True, False), "D": (8, False, True, False),
    "b": (3, False, True, True), "B": (8, False, True, True),
}


def _hex_text(text: str) -> str:
    """``text`` if it is only hex digits (possibly none), else ValueError."""
    if text.strip(string.hexdigits):
        raise ValueError(f"not hex digits: {text!r}")
    return text


def _hex(text: str) -> int:
    return int(_hex_text(text), 16)


def parse_frame(line: str) -> can.Message:
    """The frame of an SLCAN transmit command (``t``, ``T``, ``r``, ...); ValueError if malformed."""
    digits, remote, fd, brs = _FRAME_COMMANDS[line[0]]
    if len(line) < 2 + digits:
        raise ValueError("line too short")
    ident = _hex(line[1 : 1 + digits])
    code = _hex(line[1 + digits])
    if ident > (0x7FF if digits == 3 else 0x1FFFFFFF):
        raise ValueError("bad identifier")
    if code > (15 if fd else 8):
        raise ValueError("bad DLC")
    length = CAN_FD_DLC[code]
    payload = line[2 + digits :]
    if len(payload) != (0 if remote else 2 * length):
        raise ValueError("data length does not match the DLC")
    return can.Message(arbitration_id=ident, is_extended_id=digits == 8, is_remote_frame=remote,
                       is_fd=fd, bitrate_switch=brs, dlc=length,
                       data=None if remote else bytes.fromhex(_hex_text(payload)))


def format_frame(msg: can.Message) -> str:
    """The SLCAN line (without CR) that reports a received frame to the host."""
    ext = msg.is_extended_id
    ident = f"{msg.arbitration_id:08X}" if ext else f"{msg.arbitration_id:03X}"
    if msg.is_remote_frame:
        return ("R" if ext else "r") + ident + f"{msg.dlc:d}"
    data = bytes(msg.data)
    if msg.is_fd:
        letter = "b" if msg.bitrate_switch else "d"
        head = (letter.upper() if ext else letter) + ident + f"{len2dlc(len(data)):X}"
    else:
        head = ("T" if ext else "t") + ident + f"{len(data):d}"
    return head + data.hex().upper()


class Outbox:
    """Lines waiting for the host: command answers (never refused) and a bounded frame FIFO."""

    def __init__(self, fifo_frames: int):
        self.fifo_frames = fifo_frames
        self._answers: deque[bytes] = deque()
        self._frames: deque[bytes] = deque()
        self._cond = threading.Condition()

    def put_answer(self, line: bytes) -> None:
        with self._cond:
            self._answers.append(line)
            self._cond.notify_all()

    def put_frame(self, line: bytes, timeout: float) -> bool:
        """Queue a frame, waiting up to ``timeout`` s for room; False if it was dropped."""
        with self._cond:
            if not self._cond.wait_for(lambda: len(self._frames) < self.fifo_frames, timeout):
                return False
            self._frames.append(line)
            self._cond.notify_all()
            return True

    def get(self, timeout: float) -> Optional[bytes]:
        """The next line, answers first; None if nothing came within ``timeout`` s."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._answers or self._frames, timeout):
                return None
            line = (self._answers or self._frames).popleft()
            self._cond.notify_all()
            return line

    def drop_frames(self) -> None:
        with self._cond:
            self._frames.clear()
            self._cond.notify_all()

    def clear(self) -> None:
        with self._cond:
            self._answers.clear()
            self._frames.clear()
            self._cond.notify_all()


class SlcanDevice:
    """An SLCAN adapter on a pty, bridged to ``bus``; use :meth:`start` / :meth:`stop`.

    Also a context manager (starts on entry, stops on exit). Stop it before shutting the
    bus down.
    """

    POLL_S = 0.05  # how often the threads look at the stop request

    def __init__(self, bus: can.BusABC, version: str = "1013", serial_number: str = "MGW1",
                 fifo_frames: int = 1024, write_timeout: float = 2.0):
        self.bus = bus
        self.version = version
        self.serial_number = serial_number
        self.write_timeout = write_timeout
        self._master, slave = os.openpty()
        #: Path of the pty the host opens as its serial port.
        self.port_name = os.ttyname(slave)
        tty.setraw(slave)  # no echo, no CR/LF translation; kept after the slave is closed
        os.close(slave)  # the host's open/close is then visible as hangup on the master
        os.set_blocking(self._master, False)
        #: Bit rate the host set (None: not set, or set as BTR registers).
        self.bitrate: Optional[int] = None
        self.data_bitrate: Optional[int] = None
        self.listen_only = False
        self.timestamps = False
        self._flags = 0
        self._line = bytearray()
        self._outbox = Outbox(fifo_frames)
        self._state = threading.Condition()
        self._open = False
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []

    @property
    def is_open(self) -> bool:
        """True while the host has the CAN channel open (after ``O`` or ``L``)."""
        return self._open

    def start(self) -> "SlcanDevice":
        """Start bridging."""
        self._threads = [threading.Thread(target=target, daemon=True)
                         for target in (self._from_host, self._from_bus, self._to_host)]
        for thread in self._threads:
            thread.start()
        return self

    def stop(self) -> None:
        """Stop bridging and close the pty; the bus is left to its owner."""
        self._stopping.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads = []
        if self._master >= 0:
            os.close(self._master)
            self._master = -1

    def wait_opened(self, timeout: float) -> bool:
        """Wait until the host has opened the channel; False on timeout."""
        with self._state:
            return self._state.wait_for(lambda: self._open, timeout)

    def wait_closed(self, timeout: float) -> bool:
        """Wait until the host has closed the channel or the pty; False on timeout."""
        with self._state:
            return self._state.wait_for(lambda: not self._open, timeout)

    def __enter__(self) -> "SlcanDevice":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- host -> device
    def _from_host(self) -> None:
        poller = select.poll()
        poller.register(self._master, select.POLLIN)
        while not self._stopping.is_set():
            if not poller.poll(self.POLL_S * 1000):
                continue
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError as exc:  # EIO: no process has the pty open
                if exc.errno != errno.EIO:
                    raise
                self._hang_up()
                self._stopping.wait(0.02)
                continue
            self._receive(data)

    def _hang_up(self) -> None:
        """The host closed the pty: forget its half line and answers; close the channel."""
        self._line.clear()
        self._set_open(False)
        self._outbox.clear()

    def _receive(self, data: bytes) -> None:
        for byte in data:
            if byte == OK[0]:
                line, self._line = self._line.decode("ascii", "replace"), bytearray()
                self._outbox.put_answer(self._command(line))
            else:
                self._line.append(byte)

    def _command(self, line: str) -> bytes:
        """Execute one command line; the answer (with its CR or BEL)."""
        if not line:
            return OK
        head, arg = line[0], line[1:]
        if head in _FRAME_COMMANDS:
            return self._transmit(line)
        if head in "VN" and not arg:
            return (head + (self.version if head == "V" else self.serial_number)).encode() + OK
        if head == "F" and not arg:
            with self._state:
                flags, self._flags = self._flags, 0
            return f"F{flags:02X}".encode() + OK
        if head == "C" and not arg:
            self._set_open(False)
            return OK
        if self._open:  # the rest is only allowed while the channel is closed
            return ERROR
        if head in "OL" and not arg:
            self.listen_only = head == "L"
            self._set_open(True)
        elif head == "S" and arg in BITRATES:
            self.bitrate = BITRATES[arg]
        elif head == "s" and len(arg) == 4 and not arg.strip(string.hexdigits):
            self.bitrate = None
        elif head == "Y" and arg in DATA_BITRATES:
            self.data_bitrate = DATA_BITRATES[arg]
        elif head == "Z" and arg in ("0", "1"):
            self.timestamps = arg == "1"
        else:
            return ERROR
        return OK

    def _transmit(self, line: str) -> bytes:
        if not self._open or self.listen_only:
            return ERROR
        try:
            msg = parse_frame(line)
            self.bus.send(msg)
        except (ValueError, can.CanError):
            return ERROR
        return (b"Z" if msg.is_extended_id else b"z") + OK

    def _set_open(self, is_open: bool) -> None:
        with self._state:
            if not is_open:
                self._outbox.drop_frames()  # not for the next session
            self._open = is_open
            self._state.notify_all()

    # -- device -> host
    def _from_bus(self) -> None:
        while not self._stopping.is_set():
            msg = self.bus.recv(self.POLL_S)
            if msg is None or msg.is_error_frame or not self._open:
                continue
            line = format_frame(msg)
            if self.timestamps:
                line += f"{int(time.monotonic() * 1000) % 60000:04X}"
            if not self._outbox.put_frame(line.encode() + OK, self.write_timeout):
                with self._state:
                    self._flags |= FLAG_DATA_OVERRUN

    def _to_host(self) -> None:
        while not self._stopping.is_set():
            line = self._outbox.get(self.POLL_S)
            if line is not None:
                self._write(line)

    def _write(self, data: bytes) -> None:
        """Write one whole line to the pty, unless the host hangs up or the device stops."""
        view = memoryview(data)
        while view and not self._stopping.is_set():
            try:
                view = view[os.write(self._master, view):]
            except BlockingIOError:
                select.select([], [self._master], [], self.POLL_S)
            except OSError as exc:  # EIO: the host hung up
                if exc.errno != errno.EIO:
                    raise
                return
