"""A python-can bus that injects faults: for fault-injection tests of the CAN nodes.

:class:`FaultyBus` wraps another python-can bus. Frames going out (:meth:`send`) and coming
in (:meth:`recv`) each pass through their own :class:`FaultConfig`; every fault is drawn
from one seeded random generator per direction, so a run is reproducible, and every
injected fault is counted in :attr:`FaultyBus.stats` (``stats["rx"]`` / ``stats["tx"]``)
and, with ``record=True``, logged frame by frame in :attr:`FaultyBus.log`.

Faults, in the order they are applied to one frame (a frame suffers at most one of
drop / corrupt / masquerade; duplicate, delay and reorder come on top of a delivered frame):

``drop_rate``        drop the frame
``burst_rate``       start a burst: drop this frame and the next ``burst_length - 1``
``burst_at``         start a burst at these frame numbers, counted from ``active_from`` (at
                     the first frame the faults apply to from there: ``ids`` may pass over one)
``bitflip_rate``     flip ``bitflip_bits`` distinct data bits (an int, or a (min, max) range)
``masquerade_rate``  deliver the frame intact and then again under ``masquerade_id(id)``
                     (default id ^ 1): its E2E CRC is valid for the original Data ID only
``duplicate_rate``   deliver the frame twice in a row
``reorder_rate``     hold the frame back and deliver it after 1..``reorder_window`` later ones
``delay_rate``       hold the frame for ``delay_s`` seconds (later frames overtake it)
``error_frame_rate`` insert an error frame (``can.Message(is_error_frame=True)``) before it

Faults apply to frames whose arbitration id passes ``ids`` (a set, or None for all) and
whose number (0-based, counted over all frames of that direction) lies in
[``active_from``, ``active_until``). Frame numbers count frames *offered* to the
direction, before any fault. ``pause_at`` / ``pause_s`` stop the direction's traffic once:
the frame with that number and everything after it are held for ``pause_s`` seconds
(a sender that goes quiet and comes back: "stale data").
"""

from __future__ import annotations

import random
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass
from typing import Callable, Optional

import can

FAULT_KINDS = ("dropped", "burst_dropped", "corrupted", "bits_flipped", "masqueraded",
               "duplicated", "reordered", "delayed", "error_frames", "paused")


@dataclass
class FaultConfig:
    """What to inject in one direction (all rates are probabilities per frame)."""

    drop_rate: float = 0.0
    burst_rate: float = 0.0
    burst_length: int = 50
    burst_at: tuple = ()
    bitflip_rate: float = 0.0
    bitflip_bits: object = 1  # int, or (min, max) inclusive
    masquerade_rate: float = 0.0
    masquerade_id: Callable[[int], int] = staticmethod(lambda arbitration_id: arbitration_id ^ 1)
    duplicate_rate: float = 0.0
    reorder_rate: float = 0.0
    reorder_window: int = 4
    delay_rate: float = 0.0
    delay_s: float = 0.05
    error_frame_rate: float = 0.0
    ids: Optional[frozenset] = None
    active_from: int = 0
    active_until: Optional[int] = None
    pause_at: Optional[int] = None
    pause_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("drop_rate", "burst_rate", "bitflip_rate", "masquerade_rate", "duplicate_rate",
                     "reorder_rate", "delay_rate", "error_frame_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability, got {value!r}")
        if self.burst_length < 1 or self.reorder_window < 1:
            raise ValueError("burst_length and reorder_window must be >= 1")
        if self.ids is not None:
            self.ids = frozenset(self.ids)

    @property
    def clean(self) -> bool:
        """True when this configuration injects nothing."""
        rates = (self.drop_rate, self.burst_rate, self.bitflip_rate, self.masquerade_rate,
                 self.duplicate_rate, self.reorder_rate, self.delay_rate, self.error_frame_rate)
        return not any(rates) and not self.burst_at and self.pause_at is None


@dataclass
class Delivery:
    """One frame handed on by a direction (``record=True``)."""

    seq: int  # number of the original frame in its direction; -1 for inserted error frames
    msg: can.Message  # what was delivered
    original: Optional[can.Message]  # the frame as offered (None for error frames)
    fault: str = ""  # "", "duplicate", "corrupted", "masquerade", "reordered", "delayed", "error_frame"


def _copy(msg: can.Message, **changes) -> can.Message:
    fields = dict(arbitration_id=msg.arbitration_id, data=bytearray(msg.data or b""),
                  is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                  is_error_frame=msg.is_error_frame, is_fd=msg.is_fd,
                  bitrate_switch=msg.bitrate_switch, dlc=msg.dlc, timestamp=msg.timestamp,
                  channel=msg.channel)
    fields.update(changes)
    if "data" in changes and "dlc" not in changes:
        fields["dlc"] = len(fields["data"])
    return can.Message(**fields)


class FaultPipeline:
    """The faults of one direction: frames in (:meth:`offer`), frames out (:meth:`take`)."""

    def __init__(self, config: FaultConfig, seed: int, record: bool = False):
        self.config = config
        self.rng = random.Random(seed)
        self.record = record
        self.stats: Counter = Counter({k: 0 for k in FAULT_KINDS})
        self.offered = 0
        self.delivered = 0
        self.log: list[Delivery] = []
        self.offered_log: list[can.Message] = []  # every frame offered (record=True)
        self._ready: deque[Delivery] = deque()
        self._held: list[list] = []  # [frames still to overtake, Delivery] (reorder)
        self._delayed: list[tuple[float, Delivery]] = []
        self._burst_left = 0
        self._bursts_due = sorted(config.burst_at)  # burst_at not yet started
        self._pause_until: Optional[float] = None
        self._paused: deque = deque()
        self._lock = threading.Lock()

    # -- in
    def offer(self, msg: can.Message, now: float) -> None:
        with self._lock:
            seq = self.offered
            self.offered += 1
            if self.record:
                self.offered_log.append(msg)
            cfg = self.config
            if cfg.pause_at is not None and seq == cfg.pause_at:
                self._pause_until = now + cfg.pause_s
                self.stats["paused"] += 1
            if self._pause_until is not None and (now < self._pause_until or self._paused):
                self._paused.append((seq, msg))
                return
            self._inject(seq, msg, now)

    def _applies(self, seq: int, msg: can.Message) -> bool:
        cfg = self.config
        if seq < cfg.active_from or (cfg.active_until is not None and seq >= cfg.active_until):
            return False
        return cfg.ids is None or msg.arbitration_id in cfg.ids

    def _inject(self, seq: int, msg: can.Message, now: float) -> None:
        cfg, rng, st = self.config, self.rng, self.stats
        self._overtake()
        if not self._applies(seq, msg):
            self._out(Delivery(seq, msg, msg))
            return
        if cfg.error_frame_rate and rng.random() < cfg.error_frame_rate:
            st["error_frames"] += 1
            self._out(Delivery(-1, can.Message(is_error_frame=True, timestamp=now), None, "error_frame"))
        if self._burst_left > 0:
            self._burst_left -= 1
            st["burst_dropped"] += 1
            return
        due = self._bursts_due and seq - cfg.active_from >= self._bursts_due[0]
        if due:
            self._bursts_due.pop(0)
        if due or (cfg.burst_rate and rng.random() < cfg.burst_rate):
            self._burst_left = cfg.burst_length - 1
            st["burst_dropped"] += 1
            return
        if cfg.drop_rate and rng.random() < cfg.drop_rate:
            st["dropped"] += 1
            return
        if cfg.bitflip_rate and msg.data and rng.random() < cfg.bitflip_rate:
            bits = cfg.bitflip_bits
            n = rng.randint(*bits) if isinstance(bits, (tuple, list)) else int(bits)
            data = bytearray(msg.data)
            for bit in rng.sample(range(8 * len(data)), min(n, 8 * len(data))):
                data[bit // 8] ^= 1 << (bit % 8)
            st["corrupted"] += 1
            st["bits_flipped"] += n
            self._out(Delivery(seq, _copy(msg, data=data), msg, "corrupted"))
            return
        delivery = Delivery(seq, msg, msg)
        extra = []
        if cfg.masquerade_rate and rng.random() < cfg.masquerade_rate:
            st["masqueraded"] += 1
            extra.append(Delivery(seq, _copy(msg, arbitration_id=cfg.masquerade_id(msg.arbitration_id)),
                                  msg, "masquerade"))
        if cfg.duplicate_rate and rng.random() < cfg.duplicate_rate:
            st["duplicated"] += 1
            extra.append(Delivery(seq, _copy(msg), msg, "duplicate"))
        if cfg.delay_rate and rng.random() < cfg.delay_rate:
            st["delayed"] += 1
            delivery.fault = "delayed"
            self._delayed.append((now + cfg.delay_s, delivery))
            for e in extra:
                self._delayed.append((now + cfg.delay_s, e))
            return
        if cfg.reorder_rate and rng.random() < cfg.reorder_rate:
            st["reordered"] += 1
            delivery.fault = "reordered"
            self._held.append([rng.randint(1, cfg.reorder_window), delivery, extra])
            return
        self._out(delivery)
        for e in extra:
            self._out(e)

    def _overtake(self) -> None:
        """Called before each offered frame: frames held for reordering count down and are
        released once their number of later frames has passed them."""
        still = []
        for item in self._held:
            if item[0] <= 0:
                self._out(item[1])
                for e in item[2]:
                    self._out(e)
            else:
                item[0] -= 1
                still.append(item)
        self._held = still

    def _out(self, delivery: Delivery) -> None:
        self.delivered += 1
        if self.record:
            self.log.append(delivery)
        self._ready.append(delivery)

    # -- out
    def due(self, now: float) -> None:
        """Release delayed and paused frames whose time has come."""
        with self._lock:
            if self._delayed:
                keep = []
                for when, d in self._delayed:
                    if when <= now:
                        self._out(d)
                    else:
                        keep.append((when, d))
                self._delayed = keep
            if self._pause_until is not None and now >= self._pause_until:
                self._pause_until = None
                while self._paused:
                    seq, msg = self._paused.popleft()
                    self._inject(seq, msg, now)

    def flush(self) -> None:
        """Release everything held (reordered frames at the end of the traffic)."""
        with self._lock:
            for item in self._held:
                self._out(item[1])
                for e in item[2]:
                    self._out(e)
            self._held = []

    def next_due(self) -> Optional[float]:
        times = [w for w, _ in self._delayed]
        if self._pause_until is not None:
            times.append(self._pause_until)
        return min(times) if times else None

    def take(self) -> Optional[can.Message]:
        with self._lock:
            return self._ready.popleft().msg if self._ready else None

    @property
    def holding(self) -> bool:
        return bool(self._held or self._delayed or self._paused)


class FaultyBus(can.BusABC):
    """``inner`` with faults injected on receive (``rx``) and on send (``tx``).

    The inner bus is shut down with this one unless ``own_inner=False``.
    """

    def __init__(self, inner: can.BusABC, rx: FaultConfig | None = None, tx: FaultConfig | None = None,
                 seed: int = 0, record: bool = False, own_inner: bool = True, **kwargs):
        self.inner = inner
        self.own_inner = own_inner
        self.rx = FaultPipeline(rx or FaultConfig(), seed * 2 + 1, record)
        self.tx = FaultPipeline(tx or FaultConfig(), seed * 2 + 2, record)
        self.channel_info = f"faulty({getattr(inner, 'channel_info', '?')})"
        super().__init__(channel=getattr(inner, "channel", None), **kwargs)

    @property
    def stats(self) -> dict[str, dict[str, int]]:
        """Injected faults per direction, plus frames offered and delivered."""
        out = {}
        for name, p in (("rx", self.rx), ("tx", self.tx)):
            out[name] = {**p.stats, "offered": p.offered, "delivered": p.delivered}
        return out

    @property
    def log(self) -> dict[str, list[Delivery]]:
        return {"rx": self.rx.log, "tx": self.tx.log}

    # -- send
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        now = time.monotonic()
        self.tx.due(now)
        self.tx.offer(msg, now)
        self._drain_tx(timeout)

    def _drain_tx(self, timeout) -> None:
        while (m := self.tx.take()) is not None:
            self.inner.send(m, timeout)

    def flush_tx(self) -> None:
        """Send everything the tx direction still holds (reordered, delayed, paused)."""
        now = time.monotonic()
        self.tx.due(now + 1e9)
        self.tx.flush()
        self._drain_tx(None)

    # -- receive
    def _recv_internal(self, timeout: float | None):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            now = time.monotonic()
            self.rx.due(now)
            self.tx.due(now)
            self._drain_tx(None)
            m = self.rx.take()
            if m is not None:
                return m, False
            wait = None if deadline is None else max(0.0, deadline - now)
            nxt = self.rx.next_due()
            if nxt is not None:
                wait = max(0.0, nxt - now) if wait is None else min(wait, max(0.0, nxt - now))
            msg = self.inner.recv(timeout=wait if wait is None or wait > 0 else 0.0)
            if msg is not None:
                self.rx.offer(msg, time.monotonic())
                continue
            if self.rx._held:  # the line went quiet: reordered frames come out now
                self.rx.flush()
                continue
            if deadline is not None and time.monotonic() >= deadline:
                return None, False

    def shutdown(self) -> None:
        super().shutdown()
        if self.own_inner:
            self.inner.shutdown()
