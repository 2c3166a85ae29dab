"""Fault matrix of the HIL loop: accelerator -> FaultyBus -> gateway, one cell per fault.

Each cell runs the in-process loop of ``modal-gateway demo`` (accelerator in a thread, the
gateway in the caller's thread, python-can virtual bus) on the stationary 1-DOF rig
(10 Hz, 2 % damping), with a :class:`~firmware_sim.faulty_bus.FaultyBus` between the
gateway and the bus, the accelerator sending classic FilteredSample frames or (``fd=True``)
FilteredSampleFD frames of up to 13 outputs. Faults are injected only during a window of
stream time (``FAULT_START`` .. ``FAULT_END`` s); the results are then compared with the offline
tracker on the same signal (the clean loop reproduces it bit for bit, tests/test_hil.py):

* after ``RECOVERY_MEMORIES`` memory lengths past the end of the faults, every valid
  estimate is within ``FREQ_TOL`` (relative) and ``DAMPING_TOL`` (absolute) of the clean
  run's estimate of the same instant;
* the error of the mean valid estimate over the last memory length against the rig's
  truth is reported (not asserted: with this memory the estimator's own spread, about
  0.8 % and 1 pp, is the tracker's accuracy, not the bus's; scripts/accuracy.py).

:func:`expected_e2e` predicts the gateway decoder's E2E counters from the FaultyBus log
alone (each stream's profile, 11 for classic frames and 5 for FD: counter arithmetic on what
was delivered), so a cell can assert that the counters match exactly what was injected. ``scripts/fault_matrix.py`` prints the table.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Optional

import can
import numpy as np

from gateway.config import NODE_INVALID_MASK, STATUS_BITS, TrackerConfig
from gateway.protocol import message_specs
from gateway.protocol.codec import load_database

from .accelerator import Accelerator, AcceleratorNode
from .faulty_bus import FaultConfig, FaultyBus

SCENARIO = "rig"
DURATION = 34.0  # s of signal: the faults end at 20 s, recovery is judged from 30 s
MEMORY = 5.0  # s
FAULT_START, FAULT_END = 10.0, 20.0  # s of stream time
RECOVERY_MEMORIES = 2.0
FREQ_TOL = 0.01
DAMPING_TOL = 0.005
FS = 1000.0
FILTERED_IDS = frozenset(range(0x200, 0x210))
FILTERED_FD_ID = message_specs()["FilteredSampleFD"].message.frame_id
FD_OUTPUTS = 13  # outputs per FilteredSampleFD frame


@dataclass
class Cell:
    name: str
    rx: FaultConfig = field(default_factory=FaultConfig)  # accelerator -> gateway
    tx: FaultConfig = field(default_factory=FaultConfig)  # gateway -> accelerator
    pause_s: float = 0.0  # the accelerator stops sending at FAULT_START for this long
    restart: bool = False  # a new accelerator (indices and counters from zero) at FAULT_START
    identical: bool = False  # no sample can be lost: results must equal the clean run's bits
    about: str = ""


@dataclass
class CellResult:
    cell: Cell
    rows: np.ndarray
    clean: np.ndarray
    injected: dict
    e2e: dict
    expected_e2e: dict
    stats: object
    frame_errors: dict
    accel_outputs: int
    instants: int  # decimated instants the accelerator(s) sent (active filter)
    wall_s: float
    recovered_at: Optional[float]  # stream time from which every valid row is in tolerance
    max_df: float  # after FAULT_END + RECOVERY_MEMORIES memories, vs the clean run
    max_dz: float
    truth_df: float
    truth_dz: float
    nan: bool
    invalid_in_fault: int  # rows flagged invalid in the fault window
    bridged_rows: int
    published_invalid: int  # ModalResultB frames the gateway sent without VALID
    error: str = ""
    received: list = field(default_factory=list)  # the frames the gateway got, in order
    sent: list = field(default_factory=list)  # the frames the gateway sent, in order

    @property
    def e2e_match(self) -> bool:
        keys = ("ok", "repeated", "ok_some_lost", "wrong_sequence", "wrong_crc", "lost")
        return all(self.e2e.get(k, 0) == self.expected_e2e.get(k, 0) for k in keys)

    @property
    def passed(self) -> bool:
        return (not self.error and not self.nan and self.e2e_match and self.max_df <= FREQ_TOL
                and self.max_dz <= DAMPING_TOL)


def cells() -> list[Cell]:
    """The matrix. Frame numbers of the fault window are filled in by :func:`run_cell`."""
    fs_ids = FILTERED_IDS
    return [
        Cell("clean", identical=True, about="no fault"),
        Cell("loss 1 %", FaultConfig(drop_rate=0.01)),
        Cell("loss 5 %", FaultConfig(drop_rate=0.05)),
        Cell("loss 20 %", FaultConfig(drop_rate=0.20)),
        Cell("burst 50 (x3)", FaultConfig(burst_at=(50, 300, 600), burst_length=50, ids=fs_ids)),
        Cell("burst 100 (resync)", FaultConfig(burst_at=(50,), burst_length=100, ids=fs_ids)),
        Cell("duplicates 5 %", FaultConfig(duplicate_rate=0.05), identical=True),
        Cell("reorder w=3 5 %", FaultConfig(reorder_rate=0.05, reorder_window=3)),
        Cell("bit flip 1 bit 2 %", FaultConfig(bitflip_rate=0.02, bitflip_bits=1)),
        Cell("bit flip 2-4 bits 2 %", FaultConfig(bitflip_rate=0.02, bitflip_bits=(2, 4))),
        Cell("masquerade 2 %", FaultConfig(masquerade_rate=0.02), identical=True),
        Cell("error frames 2 %", FaultConfig(error_frame_rate=0.02), identical=True),
        Cell("tx loss 20 %", tx=FaultConfig(drop_rate=0.20), about="results and tune requests lost"),
        Cell("stale 3 s", pause_s=3.0, identical=True),
        Cell("accelerator restart", restart=True),
    ]


# ----------------------------------------------------------------------------- E2E model
def expected_e2e(deliveries, ids=None) -> dict:
    """E2E counters a fresh Decoder must report for ``deliveries`` (FaultyBus log order).

    Each stream's profile arithmetic (one stream per CAN ID: one mode): a frame whose bytes
    differ from the sender's (corrupted) or that came under another ID (masquerade) fails
    its CRC unless the CRC happens to match (computed, for multi-bit flips); the others are
    classified by their counter against the last frame that passed.
    """
    specs = {s.message.frame_id: s for s in message_specs().values()}
    last: dict = {}
    out = Counter({k: 0 for k in ("ok", "repeated", "ok_some_lost", "wrong_sequence",
                                  "wrong_crc", "lost")})
    for d in deliveries:
        m = d.msg
        if m.is_error_frame or (ids is not None and m.arbitration_id not in ids):
            continue
        spec = specs.get(m.arbitration_id)
        if spec is None or len(m.data) != spec.message.length:
            continue
        data = bytes(m.data)
        if not spec.profile.crc_ok(data, spec.data_id):
            out["wrong_crc"] += 1
            continue
        key = m.arbitration_id
        counter = data[spec.profile.counter_byte] & spec.profile.counter_mask
        modulus = spec.profile.counter_modulus
        if counter >= modulus:
            out["wrong_sequence"] += 1
            continue
        if key not in last:
            out["ok"] += 1
        else:
            delta = (counter - last[key]) % modulus
            if delta == 0:
                out["repeated"] += 1
            elif delta == 1:
                out["ok"] += 1
            elif delta <= spec.max_delta_counter:
                out["ok_some_lost"] += 1
                out["lost"] += delta - 1
            else:
                out["wrong_sequence"] += 1
        last[key] = counter
    return dict(out)


# ----------------------------------------------------------------------------- the loop
#: The gateway's idle timeout in a cell: the longest pause (3 s) and 2 s to spare.
IDLE_TIMEOUT = 5.0


def _accelerator_thread(bus, fs, configs, signal, cell, start_sample, stop, out, fd=False):
    block = min(c.decimation for c in configs)
    segments = [(0, len(signal))]
    if cell.restart:
        segments = [(0, start_sample), (start_sample, len(signal))]
    nodes = []
    try:
        for a, b in segments:
            accel = Accelerator(fs, [c.f0 for c in configs], cycles=configs[0].cycles,
                                samples_per_period=configs[0].samples_per_period,
                                estimator=configs[0].estimator)
            node = AcceleratorNode(bus, accel, source=None, max_ahead=64, ahead_timeout=0.02, fd=fd)
            nodes.append(node)
            for k in range(a, b, block):
                if stop.is_set():
                    break
                if cell.pause_s and k == start_sample:
                    time.sleep(cell.pause_s)
                node._process(signal[k : min(k + block, b)])
                node._service_bus(0.0)
                node._wait_for_gateway()
            node._flush_fd()  # FD: the outputs still in a frame's buffer, before it stops
        for _ in range(5):  # the end of stream, several times: it may be lost too
            bus.send(nodes[-1].encoder.status("ACCEL", 0, 0, end_of_stream=True))
    except BaseException as exc:  # reported by the caller
        out["error"] = f"accelerator: {exc!r}"
    out["outputs"] = sum(n.stats.outputs for n in nodes)
    out["instants"] = sum(sum(n._sent_instants) for n in nodes)


def _frame_window(instants_per_s: float, t0: float, t1: float, fd: bool = False) -> tuple[int, int]:
    """Frame numbers (rx direction, about one FilteredSample per instant, or one
    FilteredSampleFD per 13, plus heartbeats)."""
    per_s = instants_per_s / (FD_OUTPUTS if fd else 1) + 10.0  # heartbeats at 10 Hz
    return int(t0 * per_s), int(t1 * per_s)


def clean_rows(signal, configs):
    from gateway.kernel import Tracker
    from gateway.results import merge, rows_from_estimates

    return merge([rows_from_estimates(Tracker(c).process(signal), k, FS) for k, c in enumerate(configs)])


def simulate(seed: int = 0):
    from . import scenarios

    sc, sim, f0s = scenarios.simulate(SCENARIO, duration=DURATION, seed=seed)
    configs = [TrackerConfig(fs=sim.fs, f0=f0, memory=MEMORY) for f0 in f0s]
    return sim, configs


_cache: dict = {}


def _for_fd(cfg: FaultConfig) -> FaultConfig:
    """A cell's faults for FD traffic (a copy): those aimed at the filtered samples aim at the
    FilteredSampleFD frames too, and a burst loses about as many instants as with classic
    frames (13 outputs a frame), starting at the same point of the stream."""
    ids = cfg.ids
    if ids is not None and ids & FILTERED_IDS:
        ids = frozenset(ids) | {FILTERED_FD_ID}
    return replace(cfg, ids=ids, burst_length=max(1, math.ceil(cfg.burst_length / FD_OUTPUTS)),
                   burst_at=tuple(round(p / FD_OUTPUTS) for p in cfg.burst_at))


def run_cell(cell: Cell, seed: int = 0, timeout: float = 60.0, fd: bool = False) -> CellResult:
    """Run one cell of the matrix (bounded by ``timeout`` s of wall time); ``fd``: the
    accelerator sends FilteredSampleFD frames (13 outputs each), and a cell's faults that
    target the filtered samples target those."""
    from gateway.node import BusSilent, GatewayNode

    if seed not in _cache:
        sim, configs = simulate(seed)
        _cache[seed] = (sim, configs, clean_rows(sim.signal, configs))
    sim, configs, clean = _cache[seed]
    fs = sim.fs
    d = configs[0].decimation
    start_sample = int(FAULT_START * fs) // d * d
    first, last = _frame_window(fs / d, FAULT_START, FAULT_END, fd)
    # The gateway's start-up handshake puts frames before the stream: a TuneAck per mode in,
    # a TuneRequest per mode and Heartbeat_GATEWAY out. The windows move by as many, so that
    # the faults hit the same stream frames as without it.
    rx, tx = (_for_fd(c) for c in (cell.rx, cell.tx)) if fd else (cell.rx, cell.tx)
    startup = {id(rx): len(configs), id(tx): len(configs) + 1}
    for cfg in (rx, tx):
        if cfg.active_from == 0 and cfg.active_until is None:
            cfg.active_from, cfg.active_until = first + startup[id(cfg)], last + startup[id(cfg)]
    channel = f"faults-{id(cell)}-{time.monotonic_ns()}"
    bus_accel = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    inner = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    bus = FaultyBus(inner, rx=rx, tx=tx, seed=seed + 17, record=True)
    stop = threading.Event()
    out: dict = {}
    thread = threading.Thread(target=_accelerator_thread, daemon=True,
                              args=(bus_accel, fs, configs, sim.signal, cell, start_sample, stop, out, fd))
    # configure_retry: the accelerator answers at once; a resend (a loaded machine) would
    # move the windows by a frame. idle_timeout: well above the longest pause of a cell (3 s),
    # so that a gateway that has caught up with the stream does not end it during the pause.
    node = GatewayNode(bus, configs, idle_timeout=IDLE_TIMEOUT, stale_after=1.0, configure_retry=1.0)
    error = ""
    started = time.monotonic()
    thread.start()
    try:
        node.run(max_seconds=timeout)
    except BusSilent as exc:  # every end-of-stream frame lost: the idle timeout ends the run
        error = "" if out.get("instants") else f"gateway: {exc}"
    except Exception as exc:  # the gateway must never crash: reported as a failed cell
        error = f"gateway: {exc!r}"
    finally:
        stop.set()
        thread.join(timeout=10.0)
        wall = time.monotonic() - started
        node.stats.e2e = node.e2e_totals().as_dict()
        node.stats.frame_errors = {k.value: v for k, v in node.decoder.frame_errors.items()}
        bus.shutdown()
        bus_accel.shutdown()
    error = error or out.get("error", "")
    rows = node.rows()
    return _evaluate(cell, rows, clean, sim, bus, node, out, wall, error)


def _evaluate(cell, rows, clean, sim, bus, node, out, wall, error) -> CellResult:
    nan = bool(len(rows)) and not all(np.all(np.isfinite(rows[c])) for c in
                                      ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma"))
    valid = (rows["status"] & NODE_INVALID_MASK) == 0
    t = rows["time_s"]
    # The clean run's estimate at the same stream time (the loop's times equal the
    # offline ones; after a backward resync they continue, within a decimated period).
    idx = np.clip(np.searchsorted(clean["time_s"], t - 1e-9), 0, len(clean) - 1)
    df = np.abs(rows["freq_hz"] / clean["freq_hz"][idx] - 1.0)
    dz = np.abs(rows["damping"] - clean["damping"][idx])
    after = valid & (t >= FAULT_END + RECOVERY_MEMORIES * MEMORY)
    bad = valid & ((df > FREQ_TOL) | (dz > DAMPING_TOL))
    bad_t = t[bad & (t >= FAULT_START)]
    recovered_at = float(bad_t.max()) if bad_t.size else None
    tail = valid & (t >= t[-1] - MEMORY) if len(t) else valid
    truth_f, truth_z = float(sim.truth_freq[-1, 0]), float(sim.truth_damping[-1, 0])
    truth_df = abs(float(np.mean(rows["freq_hz"][tail])) / truth_f - 1) if tail.any() else math.inf
    truth_dz = abs(float(np.mean(rows["damping"][tail])) - truth_z) if tail.any() else math.inf
    in_fault = (t >= FAULT_START) & (t < FAULT_END)
    db = load_database()
    published_invalid = 0
    for msg in bus.tx.offered_log:  # everything the gateway sent
        if msg.arbitration_id == 0x301:
            published_invalid += 0 if int(db.decode_message(0x301, bytes(msg.data))["Status"]) & 1 else 1
    injected = {k: v for k, v in bus.stats["rx"].items() if v}
    injected.update({f"tx_{k}": v for k, v in bus.stats["tx"].items() if v})
    return CellResult(
        cell=cell, rows=rows, clean=clean, injected=injected, e2e=node.stats.e2e,
        expected_e2e=expected_e2e(bus.log["rx"]), stats=node.stats,
        frame_errors=node.stats.frame_errors, accel_outputs=out.get("outputs", 0),
        instants=out.get("instants", 0), wall_s=wall,
        recovered_at=recovered_at,
        max_df=float(df[after].max()) if after.any() else math.inf,
        max_dz=float(dz[after].max()) if after.any() else math.inf,
        truth_df=truth_df, truth_dz=truth_dz, nan=nan,
        invalid_in_fault=int(np.sum(~valid & in_fault)),
        bridged_rows=int(np.sum((rows["status"] & STATUS_BITS["bridged"]) != 0)),
        published_invalid=published_invalid, error=error,
        received=[d.msg for d in bus.log["rx"]], sent=list(bus.tx.offered_log))


# ----------------------------------------------------------------------------- the table
def markdown(results: list[CellResult]) -> str:
    head = ("| cell | injected | E2E (gateway) | E2E = model | gateway | recovered | "
            "max Δf / Δζ vs clean after 2 memories | mean vs truth (last memory) | wall | result |")
    lines = [head, "|" + "---|" * 10]
    for r in results:
        inj = ", ".join(f"{k} {v}" for k, v in r.injected.items() if k not in ("offered", "delivered", "tx_offered", "tx_delivered")) or "-"
        e2e = ", ".join(f"{k} {r.e2e.get(k, 0)}" for k in ("ok", "repeated", "ok_some_lost", "lost",
                                                             "wrong_sequence", "wrong_crc", "no_new_data")
                        if r.e2e.get(k, 0))
        s = r.stats
        gw = ", ".join(f"{k} {getattr(s, k)}" for k in ("samples_bridged", "late_samples", "resyncs",
                                                         "stale_events", "error_frames", "transitions_lost",
                                                         "tune_requests", "retunes")
                       if getattr(s, k))
        rec = "-" if r.recovered_at is None else f"t ≤ {r.recovered_at:.1f} s"
        lines.append(
            f"| {r.cell.name} | {inj} | {e2e} | {'yes' if r.e2e_match else 'NO'} | {gw or '-'} | {rec} | "
            f"{100 * r.max_df:.3f} % / {100 * r.max_dz:.3f} pp | {100 * r.truth_df:.2f} % / "
            f"{100 * r.truth_dz:.2f} pp | {r.wall_s:.1f} s | "
            f"{'pass' if r.passed else 'FAIL ' + r.error} |")
    return "\n".join(lines)
