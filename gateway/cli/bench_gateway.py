"""``modal-gateway bench-gateway``: frames/s the gateway node consumes, against the CAN bus limit.

The accelerator's traffic is made once up front: a simulated rig, filtered by the
accelerator emulator (``Accelerator.push``) for every --mode, each output encoded as a
FilteredSample frame (``protocol.Encoder``), then an end-of-stream heartbeat. Then
``GatewayNode.handle`` consumes them:

* ``direct``: a loop calls ``handle`` on every frame (decode + E2E + kernel + ModalResult
  publishing to a bus that drops everything): the node's own cost. ``direct + CSV`` also
  writes every estimate to a CsvSink, as ``modal-gateway run --out`` does.
* ``virtual``: a sender thread sends the frames over python-can's virtual bus as fast as it
  can and ``GatewayNode.run`` receives them (and publishes onto that bus) until the end of
  stream; both share one interpreter, so the figure includes the bus and the sender.
* ``virtual, pre-queued``: the same with every frame queued before the node starts (the node
  and the bus without the sender thread).
* with ``--rate FPS``, ``paced``: the sender sends at FPS frames/s into a receive queue of
  --rx-queue frames and drops what does not fit, as a real CAN controller would; the E2E
  counters then show whether the node keeps up. The sender keeps to its schedule within
  1 ms (bursts of up to 1 ms of frames). ``--find-rate`` bisects the highest such rate with
  no loss at all.

Every path must be loss-free (E2E lost 0) and must give one estimate per frame; the command
exits 1 if not. Rates are best of --repeats, compared with 8 000 frames/s (classic CAN at
1 Mbit/s saturated with 8-byte frames is about 7 400 - 9 000 frames/s) and with the target.
Below the target, a cProfile run of the direct path shows where the time goes.
"""

from __future__ import annotations

import cProfile
import gc
import os
import pstats
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass

import can

from ..affinity import one_cpu
from ..channel import FILTERED_BASE
from ..config import TrackerConfig
from ..errors import UsageError
from ..protocol import Encoder
from . import _checks

#: Saturated classic CAN at 1 Mbit/s, 8-byte frames (frames/s).
BUS_LIMIT = 8000.0
#: The issue's target (frames/s).
TARGET = 45000.0
#: The paced sender runs at most this far ahead of its schedule (s).
PACE_SLACK = 0.001
#: A paced run counts only if the sender achieved at least this fraction of its rate.
PACE_MIN_FRACTION = 0.95
#: CAN IDs of ModalResultA and ModalResultB (see the DBC).
RESULT_IDS = Encoder().modal_result_ids  # ModalResultA, ModalResultB (from the DBC)


def register(sub) -> None:
    p = sub.add_parser("bench-gateway", help="frames/s the gateway node sustains (direct and virtual bus)",
                       description=__doc__)
    p.add_argument("--seconds", type=float, default=60.0, help="seconds of simulated signal (default 60)")
    p.add_argument("--fs", type=float, default=1000.0, help="sampling rate (default 1000 Hz)")
    p.add_argument("--mode", type=float, action="append", metavar="F0",
                   help="mode centre frequency, Hz (repeat; default 10 and 20)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--repeats", type=int, default=3, help="repeats per path; the best is kept (default 3)")
    p.add_argument("--no-publish", action="store_true", help="the node publishes no ModalResult frames")
    p.add_argument("--publish-every", type=int, default=1, metavar="N",
                   help="the node publishes every N-th estimate of each mode (default 1: every one)")
    p.add_argument("--no-virtual", action="store_true", help="only the direct path")
    p.add_argument("--rate", type=float, metavar="FPS", help="also send paced at FPS frames/s (may lose frames)")
    p.add_argument("--find-rate", action="store_true",
                   help="also search (bisection) the highest paced rate the node takes with no loss")
    p.add_argument("--rx-queue", type=int, default=2048, metavar="N",
                   help="receive queue of the node for --rate, frames (default 2048)")
    p.add_argument("--spread", action="store_true",
                   help="do not pin the virtual-bus paths to one CPU: the sender thread and the node "
                        "then hand the GIL over across CPUs (see gateway/affinity.py)")
    p.add_argument("--profile", choices=("auto", "on", "off"), default="auto",
                   help="cProfile the direct path: auto = when below the target (default)")
    p.add_argument("--top", type=int, default=15, help="functions listed by the profile (default 15)")
    p.add_argument("--timeout", type=float, default=120.0, help="give up a path after this long (default 120 s)")
    p.set_defaults(func=run)


# ----------------------------------------------------------------------------- frames
class NullBus(can.BusABC):
    """A bus that accepts every frame and delivers none (counts what was sent)."""

    def __init__(self) -> None:
        super().__init__(channel="null")
        self.sent = 0
        self.results = 0  # ModalResultA/B among them

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1
        if msg.arbitration_id in RESULT_IDS:
            self.results += 1

    def _recv_internal(self, timeout):
        return None, False


def make_frames(fs: float, modes: list[float], seconds: float, seed: int = 1, block: int = 1000):
    """(FilteredSample frames, end-of-stream heartbeat) of a simulated rig."""
    from firmware_sim.accelerator import Accelerator
    from firmware_sim.plants import simulate

    sim = simulate("rig", fs=fs, duration=seconds, seed=seed)
    accel = Accelerator(fs, modes)
    enc = Encoder()
    frames = []
    for start in range(0, len(sim.signal), block):
        for e in accel.push(sim.signal[start:start + block]):
            frames.append(enc.filtered_sample(e.mode, e.index, e.value, e.tune_id, e.pending))
    end = enc.status("ACCEL", enc.frames_sent, 0, end_of_stream=True)
    return frames, end


# ----------------------------------------------------------------------------- paths
@dataclass
class PathResult:
    name: str
    frames: int  # FilteredSample frames offered
    seconds: float
    processed: int  # frames the node handled
    estimates: int
    lost: int  # E2E lost
    e2e_errors: int
    frame_errors: int
    published: int
    backlog: int = -1  # node receive queue when the sender finished (-1: not measured)
    dropped: int = 0  # frames the paced sender could not queue
    sender_rate: float = 0.0

    @property
    def rate(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("inf")

    @property
    def bus_rate(self) -> float:
        """Frames/s on the bus: FilteredSample frames in plus ModalResult frames out."""
        return (self.frames + self.published) / self.seconds if self.seconds > 0 else float("inf")

    @property
    def ok(self) -> bool:
        """Zero loss and one estimate per frame (the paced path may drop: it reports that)."""
        if self.dropped:
            return True  # a measured overload, not a defect
        return (self.lost == 0 and self.e2e_errors == 0 and self.frame_errors == 0
                and self.estimates == self.frames and self.processed >= self.frames)


def _node(bus, configs, publish, publish_every=1, sink=None):
    from ..node import GatewayNode

    # Prebuilt frames, no accelerator to configure: no start-up handshake.
    return GatewayNode(bus, configs, publish=publish, idle_timeout=5.0, publish_every=publish_every,
                       sink=sink, configure=False)


def run_direct(frames, end, configs, publish: bool, publish_every: int = 1, csv: bool = False) -> PathResult:
    """The direct path; with ``csv``, every estimate also goes to a CsvSink (as ``run --out``)."""
    import tempfile

    from ..sinks import CsvSink

    bus = NullBus()
    with tempfile.TemporaryDirectory(prefix="bench-gateway-") as tmp:
        sink = CsvSink(os.path.join(tmp, "results.csv"), live=True) if csv else None
        try:
            node = _node(bus, configs, publish, publish_every, sink)
            handle = node.handle
            t0 = time.perf_counter()
            for m in frames:
                handle(m)
            handle(end)
            if sink is not None:
                sink.commit()
            dt = time.perf_counter() - t0
        finally:
            bus.shutdown()
    e2e = node.e2e_totals()
    return PathResult("direct + CSV" if csv else "direct", len(frames), dt, node.stats.frames - 1,
                      node.stats.estimates, e2e.lost, e2e.errors, sum(node.decoder.frame_errors.values()),
                      bus.results)


def _virtual_pair(tag: str, rx_queue: int = 0):
    from ..bus import open_bus

    spec = f"virtual:bench-gateway-{os.getpid()}-{tag}-{time.monotonic_ns()}"
    return open_bus(spec), open_bus(spec, rx_queue_size=rx_queue)


def run_virtual(frames, end, configs, publish: bool, timeout: float, prequeue: bool = False,
                rate: float | None = None, rx_queue: int = 0, publish_every: int = 1,
                pin: bool = True) -> PathResult:
    """Sender thread -> virtual bus -> GatewayNode.run (until the end of stream); with ``pin``
    both threads on one CPU (gateway/affinity.py)."""
    sender_bus, node_bus = _virtual_pair("paced" if rate else ("pre" if prequeue else "live"),
                                         rx_queue if rate else 0)
    node = _node(node_bus, configs, publish, publish_every)
    info = {"dropped": 0, "sent_at": None, "backlog": -1}
    failure: list[BaseException] = []
    stop = threading.Event()

    def send_all():
        try:
            t_start = time.perf_counter()
            for k, m in enumerate(frames):
                if stop.is_set():
                    return
                if rate:
                    # Sleep only when more than PACE_SLACK ahead, then send what is due: at
                    # most PACE_SLACK s of frames in a burst (far less than the receive
                    # queue), and not a thread switch per frame.
                    left = t_start + k / rate - time.perf_counter()
                    if left > PACE_SLACK:
                        time.sleep(left)
                    try:
                        sender_bus.send(m, timeout=0)
                    except can.CanError:
                        info["dropped"] += 1
                else:
                    sender_bus.send(m)
            info["sent_at"] = time.perf_counter()
            queue = getattr(node_bus, "queue", None)
            info["backlog"] = queue.qsize() if queue is not None else -1
            sender_bus.send(end, timeout=timeout)  # the end of stream waits for room
        except BaseException as exc:  # reported by the main thread
            failure.append(exc)

    sender = threading.Thread(target=send_all, name="bench-sender", daemon=True)
    try:
        with one_cpu(pin):
            if prequeue:
                send_all()
                t0 = time.perf_counter()
            else:
                t0 = time.perf_counter()
                sender.start()
            node.run(max_seconds=timeout)
            dt = time.perf_counter() - t0
        stop.set()
        if sender.is_alive():
            sender.join(timeout=5.0)
        published = 0  # what the node sent arrived in the sender's receive queue
        while (m := sender_bus.recv(timeout=0)) is not None:
            published += m.arbitration_id in RESULT_IDS
    finally:
        stop.set()
        sender_bus.shutdown()
        node_bus.shutdown()
    if failure:
        raise UsageError(f"sender failed: {failure[0]}")
    if not node.stats.end_of_stream:
        raise UsageError(f"virtual bus path did not finish within {timeout:g} s")
    st = node.stats
    e2e = st.e2e
    name = f"paced {rate:g}/s" if rate else ("virtual, pre-queued" if prequeue else "virtual")
    sent_at = info["sent_at"]
    sender_rate = len(frames) / (sent_at - t0) if sent_at and not prequeue and sent_at > t0 else 0.0
    return PathResult(name, len(frames), dt, st.frames - 1, st.estimates, e2e.get("lost", 0),
                      e2e.get("errors", 0), sum(st.frame_errors.values()), published,
                      backlog=info["backlog"], dropped=info["dropped"], sender_rate=sender_rate)


def run_bus_alone(frames, end, publish: bool, publish_every: int = 1) -> tuple[float, int]:
    """(seconds, frames sent) of the virtual bus alone doing what ``virtual, pre-queued``
    does: every frame queued first, then received, and two 8-byte frames sent (a ModalResult
    pair) for the 1st, (N+1)th, ... FilteredSample of each mode, with no node work at all: the
    bus's share of the pre-queued path, measured on the same machine in the same run."""
    from ..protocol.frame import Frame

    sender_bus, node_bus = _virtual_pair("alone")
    pair = (Frame.classic(RESULT_IDS[0], bytes(8)), Frame.classic(RESULT_IDS[1], bytes(8)))
    try:
        for m in frames:
            sender_bus.send(m)
        sender_bus.send(end)
        end_id, seen, sent = end.arbitration_id, [0] * 16, 0
        t0 = time.perf_counter()
        while (m := node_bus.recv(timeout=1.0)) is not None and m.arbitration_id != end_id:
            mode = m.arbitration_id - FILTERED_BASE
            if publish and 0 <= mode < 16:
                if seen[mode] % publish_every == 0:
                    node_bus.send(pair[0])
                    node_bus.send(pair[1])
                    sent += 2
                seen[mode] += 1
        dt = time.perf_counter() - t0
    finally:
        sender_bus.shutdown()
        node_bus.shutdown()
    if m is None:
        raise UsageError("virtual bus alone: the end-of-stream frame never arrived")
    return dt, sent


def best(runs: list[PathResult]) -> PathResult:
    bad = [r for r in runs if not r.ok]
    return bad[0] if bad else min(runs, key=lambda r: r.seconds)


# ----------------------------------------------------------------------------- profile
#: Where the direct path's time goes: (label, module path suffix, function name).
BREAKDOWN = (
    ("per frame (GatewayNode.handle)", "gateway/node.py", "handle"),
    ("  of which the C call (mgw_channel_filtered)", "~", "<built-in method gateway._mgw_kernel.mgw_channel_filtered>"),
    ("  of which rows and frames out (GatewayNode._collect)", "gateway/node.py", "_collect"),
    ("frames that are no channel's (Decoder.decode)", "protocol/codec.py", "decode"),
)


def profile_direct(frames, end, configs, publish: bool, top: int, publish_every: int = 1) -> list[str]:
    """cProfile of the direct path: the share of each stage and the top functions."""
    bus = NullBus()
    node = _node(bus, configs, publish, publish_every)
    prof = cProfile.Profile()
    try:
        prof.enable()
        for m in frames:
            node.handle(m)
        node.handle(end)
    finally:
        prof.disable()
        bus.shutdown()
    stats = pstats.Stats(prof)
    raw = stats.stats  # (file, line, name) -> (cc, nc, tottime, cumtime, callers)
    total = sum(v[2] for v in raw.values())
    lines = [f"profile of the direct path ({len(frames)} frames, {total:.2f} s under cProfile, "
             f"{1e6 * total / max(1, len(frames)):.1f} us/frame profiled):"]
    accounted = 0.0
    for label, path, func in BREAKDOWN:
        cum = sum(v[3] for (f, _, n), v in raw.items() if n == func and f.replace(os.sep, "/").endswith(path))
        if not label.startswith(" "):
            accounted += cum
        lines.append(f"  {label:<46s} {100 * cum / total:5.1f} %")
    lines.append(f"  {'node logic, dataclasses, the rest':<46s} {100 * max(0.0, total - accounted) / total:5.1f} %")
    lines.append(f"  top {top} functions by own time:")
    ranked = sorted(raw.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    for (f, line, name), v in ranked:
        where = "/".join(f.replace(os.sep, "/").split("/")[-2:])
        lines.append(f"    {100 * v[2] / total:5.1f} %  {v[1]:8d} calls  {name} ({where}:{line})")
    return lines


# ----------------------------------------------------------------------------- command
def measure(seconds=60.0, fs=1000.0, modes=(10.0, 20.0), seed=1, repeats=3, publish=True,
            virtual=True, rate=None, rx_queue=2048, timeout=120.0, publish_every=1, pin=True):
    """(number of frames, {path: best PathResult}) for the paths asked for."""
    configs = [TrackerConfig(fs=fs, f0=f) for f in modes]
    frames, end = make_frames(fs, list(modes), seconds, seed)
    every = publish_every
    with harness_out_of_gc():
        results = {"direct": best([run_direct(frames, end, configs, publish, every) for _ in range(repeats)]),
                   "direct + CSV": best([run_direct(frames, end, configs, publish, every, csv=True)
                                         for _ in range(repeats)])}
        if virtual:
            results["virtual"] = best([run_virtual(frames, end, configs, publish, timeout, publish_every=every,
                                                   pin=pin)
                                       for _ in range(repeats)])
            results["virtual, pre-queued"] = best([run_virtual(frames, end, configs, publish, timeout, prequeue=True,
                                                               publish_every=every, pin=pin)
                                                   for _ in range(repeats)])
            alone = len(frames) / min(run_bus_alone(frames, end, publish, every)[0] for _ in range(repeats))
        else:
            alone = None
        if rate:
            results["paced"] = run_virtual(frames, end, configs, publish, timeout, rate=rate, rx_queue=rx_queue,
                                           publish_every=every, pin=pin)
    return (frames, end, configs), results, alone


@contextmanager
def harness_out_of_gc():
    """Keep every object alive now (the prebuilt frames above all: a real bus holds them, not
    the gateway's process) out of the cyclic garbage collector's scans for the block. Its
    full collections would otherwise walk tens of thousands of harness frames, pausing the
    node for longer than the receive queue lasts at tens of thousands of frames/s (measured:
    a 300 s stream at 45 000 frames/s lost frames without this, none with it). What the node
    allocates meanwhile is collected as usual; ``modal-gateway run`` keeps its start-up
    objects out of the scans in the same way."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def find_rate(frames, end, configs, publish: bool, timeout: float, rx_queue: int, publish_every: int = 1,
              low: float = 2000.0, high: float = 256000.0, steps: int = 7, pin: bool = True,
              tries: int = 1):
    """Highest paced rate (frames/s) at which the node lost nothing, by bisection between
    ``low`` and ``high`` on a log scale: (rate, [(tried rate, loss-free), ...]). A rate
    counts as loss-free when, in one of ``tries`` runs (as the other paths keep the best of
    their repeats: a stall of the shared machine longer than the receive queue is not the
    node's), the sender kept it (sent all frames at no less than PACE_MIN_FRACTION of it),
    dropped nothing into the receive queue, E2E saw no loss or error and every frame gave an
    estimate. 0.0 if even ``low`` fails."""
    tried = []

    def clean_once(rate: float) -> bool:
        r = run_virtual(frames, end, configs, publish, timeout, rate=rate, rx_queue=rx_queue,
                        publish_every=publish_every, pin=pin)
        return (r.dropped == 0 and r.lost == 0 and r.e2e_errors == 0 and r.frame_errors == 0
                and r.estimates == r.frames and r.sender_rate >= PACE_MIN_FRACTION * rate)

    def clean(rate: float) -> bool:
        ok = any(clean_once(rate) for _ in range(max(1, tries)))
        tried.append((rate, ok))
        return ok

    with harness_out_of_gc():
        if not clean(low):
            return 0.0, tried
        lo, hi = low, high
        for _ in range(steps):
            mid = (lo * hi) ** 0.5
            lo, hi = (mid, hi) if clean(mid) else (lo, mid)
    return lo, tried


def copy_costs(n: int = 20000) -> tuple[float, float]:
    """Seconds per deep copy (what VirtualBus.send makes per receiver) of a can.Message and
    of the gateway's Frame, measured side by side."""
    import copy

    from ..protocol.frame import Frame

    payload = bytes(range(8))
    plain = can.Message(arbitration_id=RESULT_IDS[0], data=payload, is_extended_id=False)
    frame = Frame.classic(RESULT_IDS[0], payload)
    out = []
    for msg in (plain, frame):
        t0 = time.perf_counter()
        for _ in range(n):
            copy.deepcopy(msg)
        out.append((time.perf_counter() - t0) / n)
    return out[0], out[1]


#: Bytes held per input sample: the simulated signal and its prebuilt frames (two modes).
BYTES_PER_INPUT = 512


def run(args) -> int:
    _checks.positive(args.seconds, "--seconds")
    _checks.positive(args.fs, "--fs")
    _checks.fits_in_memory(args.seconds * args.fs, BYTES_PER_INPUT, f"--seconds {args.seconds:g} at --fs {args.fs:g}")
    _checks.at_least(args.repeats, "--repeats", 1)
    _checks.positive(args.rate, "--rate")
    _checks.at_least(args.rx_queue, "--rx-queue", 1)
    _checks.at_least(args.publish_every, "--publish-every", 1)
    _checks.at_least(args.top, "--top", 1)
    _checks.positive(args.timeout, "--timeout")
    modes = args.mode or [10.0, 20.0]
    publish = not args.no_publish
    t0 = time.perf_counter()
    (frames, end, configs), results, alone = measure(args.seconds, args.fs, modes, args.seed, args.repeats, publish,
                                              not args.no_virtual, args.rate, args.rx_queue, args.timeout,
                                              args.publish_every, pin=not args.spread)
    what = "not publishing"
    if publish:
        what = ("publishing ModalResult A+B for every estimate" if args.publish_every == 1 else
                f"publishing ModalResult A+B for every {args.publish_every}th estimate")
    print(f"bench-gateway: {len(frames)} FilteredSample frames ({args.seconds:g} s of a simulated rig at "
          f"{args.fs:g} Hz, modes " + ", ".join(f"{f:g}" for f in modes) + f" Hz), {what}, "
          f"best of {args.repeats}; virtual-bus paths "
          + ("spread over the CPUs" if args.spread else "on one CPU (the sender thread and the node share it)"))
    print(f"  {'path':<22s} {'frames/s':>10s} {'x 8000/s':>9s} {'x target':>9s} {'bus frames/s':>13s}  checks")
    for name, r in results.items():
        checks = (f"E2E lost {r.lost}, errors {r.e2e_errors}, frame errors {r.frame_errors}, "
                  f"estimates {r.estimates}/{r.frames}")
        if r.backlog >= 0 and name == "virtual":
            checks += f", backlog {r.backlog} when the sender ({r.sender_rate:,.0f}/s) finished"
        if name == "paced":
            checks += f", handled {r.processed}, dropped by the sender {r.dropped} (rx queue {args.rx_queue})"
        label = r.name if name == "paced" else name
        print(f"  {label:<22s} {r.rate:10,.0f} {r.rate / BUS_LIMIT:9.2f} {r.rate / TARGET:9.2f} "
              f"{r.bus_rate:13,.0f}  {checks}")
    print("  (frames/s: FilteredSample frames consumed; bus frames/s: those plus the ModalResult "
          "frames published)")
    direct = results["direct"]
    for name in ("direct", "virtual, pre-queued"):
        if name in results:
            r = results[name]
            verdict = "meets" if r.rate >= TARGET else "is below"
            print(f"{name}: {1e6 / r.rate:.1f} us/frame; {verdict} the target of {TARGET:,.0f} frames/s")
    if alone is not None:
        node = results["virtual, pre-queued"].rate
        print(f"virtual bus alone, pre-queued (each frame received, the same ModalResult frames sent, "
              f"no node work): {alone:,.0f} frames/s, {1e6 / alone:.1f} us/frame, {alone / TARGET:.2f}x the "
              f"target; the node on the bus runs at {node / alone:.2f} of it "
              f"(+{1e6 / node - 1e6 / alone:.1f} us/frame)")
    if args.find_rate:
        sustained, tried = find_rate(frames, end, configs, publish, args.timeout, args.rx_queue,
                                     args.publish_every, pin=not args.spread, tries=args.repeats)
        steps = ", ".join(f"{r:,.0f} {'ok' if ok else 'lost'}" for r, ok in tried)
        verdict = "meets" if sustained >= TARGET else "is below"
        print(f"highest loss-free paced rate (sender thread in the same interpreter, "
              f"{'spread' if args.spread else 'one CPU'}, rx queue {args.rx_queue}, loss-free in one of "
              f"{args.repeats} tries): "
              f"{sustained:,.0f} frames/s, {verdict} the target ({steps})")
    if not args.no_virtual:
        plain, frame = copy_costs()
        print(f"virtual bus deep copy per frame and receiver: can.Message {1e6 * plain:.1f} us, "
              f"gateway Frame {1e6 * frame:.1f} us ({plain / frame:.1f}x)")
    if args.profile == "on" or (args.profile == "auto" and direct.rate < TARGET):
        for line in profile_direct(frames, end, configs, publish, args.top, args.publish_every):
            print(line)
    print(f"({time.perf_counter() - t0:.1f} s)")
    failed = [name for name, r in results.items() if not r.ok]
    if failed:
        print(f"modal-gateway bench-gateway: error: loss or missing estimates on: {', '.join(failed)}")
        return 1
    return 0
