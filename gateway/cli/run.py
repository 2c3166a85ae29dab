"""``modal-gateway run``: the gateway node, the C kernel's per-sample part behind a CAN bus.

Reads the accelerator's filtered samples, estimates frequency and damping with bounds, asks
the accelerator to retune (retrying a missing acknowledge), publishes ModalResult frames and
writes the results CSV (the seven columns of ``track``). Exits 0 after the accelerator's
end of stream and prints the E2E counters. With ``--flutter-pair I,J`` it also runs the
flutter monitor on those two modes and the bus's FlightCondition frames (airspeed), and
publishes FlutterWarning and FlutterMargin after each test point. With ``--pair F_LO,F_HI`` it
also runs the pair estimator (two close modes, one possibly heavily damped: a flutter pair)
on the raw samples the DAQ sends the accelerator (RawSample / RawSampleFD, overheard); its two
modes come after the --mode ones (the accelerator numbers its filters 0 .. N-1), e.g.
``--mode 9.4 --pair 5,9.2 --flutter-pair 1,2``.

``--mode auto`` first asks the accelerator for a scan of its first ``--acquire-seconds`` of
raw samples (ScanRequest / ScanBin: a constant-Q filter bank's powers and envelope
statistics, gateway/scan.py), prints the modes and harmonic lines found in it, and then
configures and tracks those modes, each with the cycles that keep the others out of its
filter (as ``track --mode auto``). The accelerator must be waiting for its configuration
with the raw samples at hand (``emulate --input FILE`` or ``--from-bus``, without --mode).
With it, ``--pair auto`` runs the pair estimator on the scan's two strongest modes (or
``--pair F_LO,F_HI`` on those), as the two modes after the scan's, and ``--flutter-pair
pair`` the flutter monitor on them: ``--mode auto --pair auto --flutter-pair pair``. The
pair estimates from the raw samples that come after the scan.
"""

from __future__ import annotations

import gc
import sys

from ..errors import UsageError
from ..sinks import CsvSink
from ..status_line import LiveStatus
from ..stopping import stop_on_signals
from . import _checks, _live_flutter
from ._outputs import add_live_output_options, live_target, written
from .track import add_tracker_options, auto_finder, pair_auto, pair_configs, tracker_configs


def register(sub) -> None:
    p = sub.add_parser("run", help="the gateway node behind a CAN bus", description=__doc__)
    p.add_argument("--bus", required=True, metavar="SPEC", help="INTERFACE:CHANNEL, e.g. slcan:/dev/pts/3")
    p.add_argument("--fs", type=float, default=1000.0, metavar="HZ",
                   help="the accelerator's input sampling rate (default 1000 Hz)")
    add_tracker_options(p, pair=True, auto=True, pair_after=True)
    add_live_output_options(p)
    p.add_argument("--no-publish", action="store_true", help="do not send ModalResult frames")
    p.add_argument("--publish-every", type=int, default=1, metavar="N",
                   help="send ModalResult frames for every N-th estimate of each mode, to cut the "
                        "bus load (default 1: every estimate; the CSV always has every estimate)")
    p.add_argument("--idle-timeout", type=float, default=30.0, metavar="SECONDS",
                   help="give up when the bus is silent this long (default 30 s)")
    p.add_argument("--bitrate", type=int, help="bitrate for interfaces that need one")
    p.add_argument("--progress", action="store_true",
                   help="print a status line about once a second to stderr: frames, E2E losses and "
                        "each mode's latest frequency and damping with 3-sigma bounds")
    p.add_argument("--reconnect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="when the bus fails (adapter unplugged), keep trying to reopen it this long")
    _live_flutter.add_options(p, "the bus's FlightCondition frames")
    p.set_defaults(func=run)


#: python-can interfaces whose error frames carry SocketCAN's encoding (linux/can/error.h).
SOCKETCAN_ERROR_FRAMES = ("socketcan", "virtual")


def error_frames_of(interface: str) -> str | None:
    """How the node decodes error frames on ``interface`` (GatewayNode's error_frames)."""
    return "socketcan" if interface in SOCKETCAN_ERROR_FRAMES else None


def _scan_plan(finder, request, idle_timeout: float):
    """--mode auto: the scan the C node runs before its configuration (a fresh ScanId)."""
    from ..scan import ScanPlan, compute_allowance, fresh_scan_id

    return ScanPlan(request, max_modes=finder.n_modes, separate=finder.separate, scan_id=fresh_scan_id(),
                    timeout=request.seconds + compute_allowance(request) + idle_timeout)


def _scan_report(report_to, bins: int, pair_of):
    """--mode auto: what the node found in the scan, printed as ``track`` prints an acquisition
    (``pair_of()``: the node's pair once the scan is in, or None, and with --pair auto the scan's
    two modes it took, else None)."""
    from ..pipeline import pair_lines
    from ..scan import scan_lines

    def on_scan(report, configs):
        lines = scan_lines(report, bins)
        lines.append("  tracked with " + ", ".join(f"{c.f0:.4f} Hz / {c.cycles:.3f}" for c in configs) + " cycles")
        pair, found = pair_of()  # with --pair auto, the scan's modes the C node took for it
        if pair is not None:
            lines += pair_lines(pair, report.modes, len(configs), found)
        for line in lines:
            print(line, file=report_to, flush=True)

    return on_scan


def run(args) -> int:
    import can

    from ..bus import open_bus, parse_spec
    from ..node import BusLost, BusSilent, GatewayNode

    if not args.mode:
        raise UsageError("give the accelerator's modes: --mode F0 ... (a --pair comes after them), or --mode auto")
    if pair_auto(args) and "auto" not in args.mode:
        raise UsageError("--pair auto takes the two strongest modes of the accelerator's scan: give it with "
                         "--mode auto (the node tracks the scan's modes with wavelet filters and the pair after "
                         "them), or give --pair F_LO,F_HI")
    finder = auto_finder(args, args.fs)
    request = None
    if finder is not None:
        from ..scan import ScanRequest

        request = ScanRequest.checked(args.fs, finder.seconds, finder.band)
        configs = []
    else:
        configs = tracker_configs(args, args.fs)
    pairs = pair_configs(args, args.fs)
    if pair_auto(args):
        from ..pair import PairFromScan

        pairs = [PairFromScan(args.fs, memory_s=args.memory)]
    _checks.at_least(args.publish_every, "--publish-every", 1)
    _checks.positive(args.idle_timeout, "--idle-timeout")
    _checks.nonnegative(args.reconnect_timeout, "--reconnect-timeout")
    _checks.positive(args.bitrate, "--bitrate")
    target, rotation = live_target(args)
    report = sys.stderr if target.kind == "stdout" else sys.stdout
    plan = None
    from ..flutter import ON_PAIR

    on_pair = ON_PAIR if pairs else None  # --flutter-pair pair: the node puts the pair after the modes
    if finder is None:
        flutter, flutter_out = _live_flutter.settings(args, len(configs) + 2 * len(pairs), taken=(target,),
                                                      pair_modes=on_pair)
    else:  # the node finds the modes: a pair beyond those found fails once the scan is in
        from ..channel import MAX_MODES

        if pairs and finder.n_modes is not None and finder.n_modes > MAX_MODES - 2:
            raise UsageError(f"--modes {finder.n_modes}: with --pair the node keeps at most {MAX_MODES - 2} "
                             f"modes of the scan (the pair's two channels make {MAX_MODES})")
        if pair_auto(args) and finder.n_modes is not None and finder.n_modes < 2:
            raise UsageError(f"--modes {finder.n_modes}: --pair auto takes two of the modes the scan keeps, "
                             f"give --modes 2 or more")
        # by index, two of the scan's modes (the pair's: --flutter-pair pair)
        flutter, flutter_out = _live_flutter.settings(
            args, finder.n_modes or MAX_MODES - 2 * len(pairs), taken=(target,), pair_modes=on_pair,
            counted="modes of the scan are named by index" + (" (the pair's: --flutter-pair pair)" if pairs else ""))
        plan = _scan_plan(finder, request, args.idle_timeout)
        configs = [finder.template]
    bus = open_bus(args.bus, bitrate=args.bitrate)
    failure = None
    sink = CsvSink(target, live=True, rotation=rotation)
    live = LiveStatus(sys.stderr) if args.progress else None

    def each_second(node):
        sink.poll()  # rows reach the file at least once a second
        if live is not None:
            live(node)

    node = None
    try:
        node = GatewayNode(bus, configs, sink=sink, publish=not args.no_publish,
                           publish_every=args.publish_every,
                           idle_timeout=args.idle_timeout,
                           reopen=lambda: open_bus(args.bus, bitrate=args.bitrate),
                           reconnect_timeout=args.reconnect_timeout,
                           keep_rows=False,  # every row is in the CSV; a run may last for days
                           error_frames=error_frames_of(parse_spec(args.bus)[0]),
                           flutter=flutter, on_flutter=_live_flutter.report,
                           pair=pairs[0] if pairs else None,
                           acquire=plan,
                           on_scan=_scan_report(report, len(request.frequencies), lambda: (node.pair, node.pair_scan_modes))
                           if plan is not None else None)
        # Start-up objects (modules, the DBC database, the node) live as long as the process:
        # out of the cyclic collector's full scans, which then walk only what the run makes.
        gc.collect()
        gc.freeze()
        with stop_on_signals() as stop:
            try:
                stats = node.run(progress=each_second, stop=stop.is_set)
            except (BusLost, BusSilent, can.CanError, OSError) as exc:
                failure = exc  # the results so far are still written
            finally:
                if live is not None:
                    live.close()
                try:
                    node.bus.shutdown()
                except (can.CanError, OSError):
                    pass
    except BaseException:
        sink.abort()  # a live file keeps the rows it has; none: an existing file stays as it was
        if node is None:  # the node refused its configuration: nobody else closes the bus
            try:
                bus.shutdown()
            except (can.CanError, OSError):
                pass
        raise
    _live_flutter.write(flutter_out, node.flutter_updates)  # the updates so far, also after a failure
    if failure is not None:
        sink.abort()
        where = written(sink) if sink.rows else f"nothing was written ({target} unchanged)"
        raise UsageError(f"bus {args.bus}: {failure}; {where}")
    if plan is not None and not node.configs:
        raise UsageError(f"bus {args.bus}: the stream ended before the accelerator's scan was complete; "
                         f"nothing was written ({target} unchanged)")
    sink.commit()
    if stats.stopped:
        print(f"gateway: stopped by {stop.name}; " + written(sink), file=report)
    e2e = ", ".join(f"{k} {v}" for k, v in stats.e2e.items())
    print(f"gateway: {stats.frames} frames, {stats.estimates} estimates, {stats.retunes} retunes, "
          f"{stats.tune_retries} tune retries; E2E: {e2e}", file=report)
    if stats.samples_bridged or stats.late_samples or stats.pending_unused or stats.resyncs:
        print(f"gateway: {stats.samples_bridged} lost instants predicted in {stats.gaps} gaps, "
              f"{stats.resyncs} resyncs; not used: {stats.late_samples} repeated or overtaken outputs, "
              f"{stats.pending_unused} new-filter outputs no transition took", file=report)
    if stats.rescan_requests:
        print(f"gateway: {stats.rescan_requests} re-acquisitions asked of the accelerator's scan: "
              f"{stats.rescans_kept} found the mode at its filter's centre, {stats.rescan_fallbacks} "
              f"unanswered or refused (retuned to the guide's frequency instead), "
              f"{stats.transitions_lost} transitions lost in all", file=report)
    if pairs:
        g = node.gw.stats
        early = f", {g.raw_early} before the scan was in (not estimated from)" if plan is not None else ""
        print(f"pair: {g.raw_samples} raw samples ({g.raw_gaps} gaps, {g.raw_restarts} restarts, "
              f"{g.raw_late} late{early})", file=report)
    if flutter is not None:
        print(_live_flutter.summary(node.gw.stats.airspeeds, node.gw.flutter.stats, len(node.flutter_updates),
                                    node.gw.stats.flutter_frames), file=report)
    if stats.frame_errors:
        print("frame errors: " + ", ".join(f"{k} {v}" for k, v in stats.frame_errors.items()), file=report)
    if stats.error_frames:
        events = ", ".join(f"{k} {v}" for k, v in sorted(stats.controller.items())) or "not decoded"
        print(f"controller: {stats.error_frames} error frames ({events})", file=report)
    return 0
