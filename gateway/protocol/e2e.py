"""AUTOSAR-style end-to-end (E2E) protection: CRC, alive counter and the receive check.

Two profiles are used, chosen per message by the ``E2EProfile`` attribute of the DBC:

* :data:`PROFILE_11` -- AUTOSAR E2E Profile 11, variant 11A (Data ID mode BOTH, which
  computes the same CRC as Profile 1 variant 1A), for classic 8-byte frames: CRC-8 SAE J1850
  (polynomial 0x1D) in byte 0, 4-bit alive counter 0..14 in the low nibble of byte 1. The
  CRC runs over the Data ID low byte, the Data ID high byte, then bytes 1..n-1, with start
  value 0x00 and no final XOR. That is what the AUTOSAR chain of ``Crc_CalculateCRC8``
  calls (start 0xFF, not first call) followed by the profile's own final ``^ 0xFF`` adds
  up to.
* :data:`PROFILE_05` -- AUTOSAR E2E Profile 5, for the 64-byte CAN FD frames: CRC-16
  CCITT-FALSE (polynomial 0x1021) little-endian in bytes 0..1, 8-bit counter in byte 2,
  CRC over bytes 2..n-1 and then the Data ID low and high byte. Profile 11 is meant for
  short frames: 0x1D is a primitive polynomial (period 255), so over more than 247 bits a
  CRC-8 with it no longer catches every two-bit error, and a 64-byte frame is 520 bits.

The receiver side is :class:`E2EChecker`, one per protected data stream. It reports the
Profile 11 / Profile 5 check results and counts them.
"""

from __future__ import annotations

import enum
import time
from dataclasses import asdict, dataclass
from typing import Callable

from cantools.autosar.end_to_end import compute_profile5_crc
from crccheck.crc import Crc8SaeJ1850


def crc8_sae_j1850(data: bytes) -> int:
    """Standard CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, final XOR 0xFF); check value 0x4B."""
    return Crc8SaeJ1850.calc(data)


def _p11_crc_python(data: bytes, data_id: int) -> int:
    # Crc8SaeJ1850 always XORs its result with 0xFF; undo that to get the raw register.
    buf = bytes((data_id & 0xFF, (data_id >> 8) & 0xFF)) + bytes(data[1:])
    return Crc8SaeJ1850.calc(buf, initvalue=0x00) ^ 0xFF


def _p05_crc_python(data: bytes, data_id: int) -> int:
    return compute_profile5_crc(bytes(data), data_id)


try:  # the same CRCs in C (csrc/mgw_frames.c, tested equal): the per-frame hot path
    from ._mgw_frames import lib as _frames

    def _p11_crc(data: bytes, data_id: int) -> int:
        return _frames.mgw_e2e_p11_crc(bytes(data), len(data), data_id)

    def _p05_crc(data: bytes, data_id: int) -> int:
        if len(data) < 4:  # cantools' Profile 5 CRC is defined from 4 bytes on; keep its answer
            return _p05_crc_python(data, data_id)
        return _frames.mgw_e2e_p05_crc(bytes(data), len(data), data_id)

except ImportError:  # pragma: no cover - only without the compiled codec
    _p11_crc, _p05_crc = _p11_crc_python, _p05_crc_python


@dataclass(frozen=True)
class E2EProfile:
    """Where one profile keeps its CRC and counter, and how it computes the CRC."""

    name: str
    crc_bytes: int  # the CRC sits little-endian in bytes 0 .. crc_bytes-1
    counter_byte: int
    counter_mask: int  # the counter is the low bits of ``counter_byte`` under this mask
    counter_modulus: int  # counter runs 0 .. counter_modulus-1 and wraps to 0
    compute_crc: Callable[[bytes, int], int]

    @property
    def counter_bits(self) -> int:
        """Width in bits of the counter field."""
        return self.counter_mask.bit_length()

    def crc(self, data: bytes, data_id: int) -> int:
        """CRC of ``data`` (the CRC bytes themselves are skipped) for ``data_id``."""
        return self.compute_crc(data, data_id)

    def stored_crc(self, data: bytes) -> int:
        """The CRC carried in ``data``."""
        return int.from_bytes(bytes(data[: self.crc_bytes]), "little")

    def counter(self, data: bytes) -> int:
        """The alive counter carried in ``data``."""
        return data[self.counter_byte] & self.counter_mask

    def protect(self, data: bytearray, data_id: int) -> None:
        """Compute the CRC over ``data`` (counter already in place) and write it in."""
        data[: self.crc_bytes] = self.crc(data, data_id).to_bytes(self.crc_bytes, "little")

    def crc_ok(self, data: bytes, data_id: int) -> bool:
        """True when the CRC carried in ``data`` matches ``data_id`` and the payload."""
        return len(data) > self.counter_byte and self.stored_crc(data) == self.crc(data, data_id)


PROFILE_11 = E2EProfile(name="P11", crc_bytes=1, counter_byte=1, counter_mask=0x0F,
                        counter_modulus=15, compute_crc=_p11_crc)
PROFILE_05 = E2EProfile(name="P05", crc_bytes=2, counter_byte=2, counter_mask=0xFF,
                        counter_modulus=256, compute_crc=_p05_crc)
PROFILES = {11: PROFILE_11, 5: PROFILE_05}


class E2EStatus(enum.Enum):
    """Result of one E2E check, named as in the AUTOSAR profiles."""

    OK = "ok"
    REPEATED = "repeated"
    OK_SOME_LOST = "ok_some_lost"
    WRONG_SEQUENCE = "wrong_sequence"
    WRONG_CRC = "wrong_crc"
    NO_NEW_DATA = "no_new_data"


@dataclass
class E2ECounters:
    """How often each check result occurred, plus the total number of frames lost."""

    ok: int = 0
    repeated: int = 0
    ok_some_lost: int = 0
    wrong_sequence: int = 0
    wrong_crc: int = 0
    no_new_data: int = 0
    lost: int = 0

    @property
    def errors(self) -> int:
        """Results that are E2E errors: repeated, wrong sequence, wrong CRC, no new data."""
        return self.repeated + self.wrong_sequence + self.wrong_crc + self.no_new_data

    def add(self, other: E2ECounters) -> None:
        """Add ``other``'s counts to these."""
        for name, value in asdict(other).items():
            setattr(self, name, getattr(self, name) + value)

    def as_dict(self) -> dict[str, int]:
        """The counts as a plain dict, including ``errors``."""
        return {**asdict(self), "errors": self.errors}


@dataclass(frozen=True)
class CheckResult:
    """Outcome of :meth:`E2EChecker.check`: the status and how many frames were lost."""

    status: E2EStatus
    lost: int = 0


class _CheckerSettings:
    """What every receive-side checker is made with (validated once, here)."""

    def __init__(
        self,
        data_id: int,
        profile: E2EProfile = PROFILE_11,
        max_delta_counter: int = 3,
        timeout: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not 1 <= max_delta_counter < profile.counter_modulus:
            raise ValueError(f"max_delta_counter must be 1..{profile.counter_modulus - 1}")
        self.data_id = data_id
        self.profile = profile
        self.max_delta_counter = max_delta_counter
        self.timeout = timeout
        self.clock = clock


class E2EChecker(_CheckerSettings):
    """Receive-side E2E check for one data stream (one Data ID, one counter sequence).

    ``check`` verifies the CRC and classifies the counter against the last one seen:
    delta 0 gives REPEATED, 1 gives OK, 2..``max_delta_counter`` gives OK_SOME_LOST
    (``delta - 1`` frames lost), anything larger, or a counter value the profile never
    sends, gives WRONG_SEQUENCE. The first frame that passes the CRC synchronises the
    checker and is OK. Every frame that passes the CRC with a valid counter becomes the new
    reference, so after a WRONG_SEQUENCE the next frame in sequence is OK again. Losing a
    whole multiple of the counter modulus cannot be seen from the counter.

    With a ``timeout`` (in seconds of ``clock``, or of the ``now`` values passed in),
    :meth:`poll` reports NO_NEW_DATA once no new frame (REPEATED does not count) has
    arrived for that long. Supervision starts with the first good frame, and NO_NEW_DATA
    is reported again after every further ``timeout``.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.counters = E2ECounters()
        self._last_counter: int | None = None
        self._deadline: float | None = None

    def check(self, data: bytes, now: float | None = None) -> CheckResult:
        """Check one received frame's payload, received at ``now`` (default: the clock)."""
        if not self.profile.crc_ok(data, self.data_id):
            self.counters.wrong_crc += 1
            return CheckResult(E2EStatus.WRONG_CRC)
        return self.check_counter(self.profile.counter(data), now)

    def check_counter(self, counter: int, now: float | None = None) -> CheckResult:
        """The counter part of :meth:`check`, for a frame whose CRC is known to be right."""
        result = self._classify(counter)
        if counter < self.profile.counter_modulus:
            self._last_counter = counter
        if result.status is not E2EStatus.REPEATED and self.timeout is not None:
            self._deadline = (self.clock() if now is None else now) + self.timeout
        self._count(result)
        return result

    def poll(self, now: float | None = None) -> E2EStatus | None:
        """NO_NEW_DATA if the deadline has passed at ``now`` (and re-arm it), else None."""
        now = self.clock() if now is None else now
        if self._deadline is None or now < self._deadline:
            return None
        self._deadline = now + self.timeout
        self.counters.no_new_data += 1
        return E2EStatus.NO_NEW_DATA

    def _classify(self, counter: int) -> CheckResult:
        modulus = self.profile.counter_modulus
        if counter >= modulus:
            return CheckResult(E2EStatus.WRONG_SEQUENCE)
        if self._last_counter is None:
            return CheckResult(E2EStatus.OK)
        delta = (counter - self._last_counter) % modulus
        if delta == 0:
            return CheckResult(E2EStatus.REPEATED)
        if delta == 1:
            return CheckResult(E2EStatus.OK)
        if delta <= self.max_delta_counter:
            return CheckResult(E2EStatus.OK_SOME_LOST, lost=delta - 1)
        return CheckResult(E2EStatus.WRONG_SEQUENCE)

    def _count(self, result: CheckResult) -> None:
        name = result.status.value  # the status values double as E2ECounters field names
        setattr(self.counters, name, getattr(self.counters, name) + 1)
        self.counters.lost += result.lost


#: Ticks per second of the C checker's clock (microseconds; it wraps every 71 minutes,
#: which the checker's modular arithmetic absorbs for timeouts below 35 minutes).
C_TICKS_PER_SECOND = 1_000_000
#: The longest interval, s, the C timers measure: they compare readings less than 2^31 ticks apart.
C_MAX_INTERVAL_S = 2000.0

_C_STATUS = (E2EStatus.OK, E2EStatus.REPEATED, E2EStatus.OK_SOME_LOST, E2EStatus.WRONG_SEQUENCE,
             E2EStatus.WRONG_CRC)  # MGW_E2E_OK .. MGW_E2E_WRONG_CRC


def c_ticks(seconds: float) -> int:
    """A clock reading in seconds as the C checker's uint32 tick count."""
    return round(seconds * C_TICKS_PER_SECOND) & 0xFFFFFFFF


class CE2EChecker(_CheckerSettings):
    """:class:`E2EChecker` with its state in a C ``mgw_e2e_checker`` (csrc/mgw_frames.c).

    Same interface and results (tests/test_node_protocol.py runs both side by side), except
    that times are rounded to whole microseconds (a poll within half a microsecond of a
    deadline may fall on the other side of it) and timeouts must be below 2147 s. The state
    is ``cdata``.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if _C_FRAMES is None:  # pragma: no cover - only without the compiled codec
            raise RuntimeError("the C frame codec is not built")
        timeout, profile, max_delta_counter = self.timeout, self.profile, self.max_delta_counter
        if not self.accepts_timeout(timeout):
            raise ValueError(f"timeout must be in (0, {2**31 / C_TICKS_PER_SECOND:g}) s, got {timeout!r}")
        ffi, lib = _C_FRAMES
        self._lib = lib
        self.cdata = ffi.new("mgw_e2e_checker *")
        code = {PROFILE_11.name: lib.MGW_E2E_P11, PROFILE_05.name: lib.MGW_E2E_P05}[profile.name]
        ticks = 0 if timeout is None else max(1, round(timeout * C_TICKS_PER_SECOND))
        if lib.mgw_e2e_init(self.cdata, self.data_id, code, max_delta_counter, ticks) != 0:
            raise ValueError("mgw_e2e_init rejected the checker")  # pragma: no cover
        self._lost = ffi.new("uint8_t *")

    @staticmethod
    def accepts_timeout(timeout: float | None) -> bool:
        """Whether the C checker can supervise ``timeout`` seconds (None: no supervision)."""
        return timeout is None or 0 < timeout < 2**31 / C_TICKS_PER_SECOND

    @property
    def counters(self) -> E2ECounters:
        """A snapshot of the counts (uint32 in C: they wrap after 2^32 frames)."""
        c = self.cdata.counters
        return E2ECounters(c.ok, c.repeated, c.ok_some_lost, c.wrong_sequence, c.wrong_crc,
                           c.no_new_data, c.lost)

    def check(self, data: bytes, now: float | None = None) -> CheckResult:
        """Check one received frame's payload, received at ``now`` (default: the clock)."""
        now = self.clock() if now is None else now
        data = bytes(data)
        status = self._lib.mgw_e2e_check(self.cdata, data, len(data), c_ticks(now), self._lost)
        return CheckResult(_C_STATUS[status], self._lost[0])

    def check_counter(self, counter: int, now: float | None = None) -> CheckResult:
        """The counter part of :meth:`check`, for a frame whose CRC is known to be right."""
        now = self.clock() if now is None else now
        status = self._lib.mgw_e2e_check_counter(self.cdata, counter, c_ticks(now), self._lost)
        return CheckResult(_C_STATUS[status], self._lost[0])

    def record_wrong_crc(self) -> CheckResult:
        """Count a frame whose CRC is wrong."""
        self._lib.mgw_e2e_record_wrong_crc(self.cdata)
        return CheckResult(E2EStatus.WRONG_CRC)

    def poll(self, now: float | None = None) -> E2EStatus | None:
        """NO_NEW_DATA if the deadline has passed at ``now`` (and re-arm it), else None."""
        now = self.clock() if now is None else now
        if self._lib.mgw_e2e_poll(self.cdata, c_ticks(now)) == self._lib.MGW_E2E_NO_NEW_DATA:
            return E2EStatus.NO_NEW_DATA
        return None


try:
    from ._mgw_frames import ffi as _c_ffi
    from ._mgw_frames import lib as _c_lib

    _C_FRAMES = (_c_ffi, _c_lib)
except ImportError:  # pragma: no cover - only without the compiled codec
    _C_FRAMES = None
