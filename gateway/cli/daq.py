"""``modal-gateway daq``: track modes in a DAQ's signal received live on a CAN bus.

The signal is decoded with your own DBC (cantools) and filtered in software by the C kernel
(the full tracker, one per --mode); results go to the CSV (the columns of ``track``) and, as
ModalResultA/B frames, back onto the bus (or --publish-bus, or nowhere with --no-publish).
One frame of the signal's message is one sample; with --counter, lost frames become NaN
samples, which the kernel flags (status bad_input). Stops after --max-seconds, after
--idle-timeout seconds without a frame carrying the signal, on SIGINT (Ctrl-C) or SIGTERM,
or when the bus fails and cannot be reopened within --reconnect-timeout; the results so far
are written in every case. Exit 0 if samples were processed (2 after a lost bus), 2 if none
arrived.

With ``--flutter-pair I,J --airspeed-signal NAME`` it also runs the flutter monitor on modes
I and J and the airspeed signal of your DBC (m/s; its own message), prints each update,
publishes FlutterWarning and FlutterMargin after each test point with the results, and
writes the updates with ``--flutter-out``.
"""

from __future__ import annotations

import sys

from ..daq import add_source_options, check_rate, tracker_from_args
from ..errors import UsageError
from ..sinks import CsvSink
from ..stopping import stop_on_signals
from . import _checks, _live_flutter
from ._outputs import add_live_output_options, live_target, written
from .track import add_tracker_options, modes_of, pair_auto


def register(sub) -> None:
    p = sub.add_parser("daq", help="track modes in a DAQ signal on a CAN bus (your DBC)", description=__doc__)
    p.add_argument("--bus", required=True, metavar="SPEC", help="INTERFACE:CHANNEL, e.g. socketcan:can0")
    add_source_options(p)
    add_tracker_options(p, pair=True, auto=True)
    add_live_output_options(p)
    pub = p.add_mutually_exclusive_group()
    pub.add_argument("--publish-bus", metavar="SPEC", help="send ModalResult frames here instead of --bus")
    pub.add_argument("--no-publish", action="store_true", help="do not send ModalResult frames")
    p.add_argument("--idle-timeout", type=float, default=30.0, metavar="S",
                   help="stop when no frame carrying the signal came for S seconds (default 30)")
    p.add_argument("--max-seconds", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--bitrate", type=int, help="bitrate for interfaces that need one")
    p.add_argument("--reconnect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="when the bus fails (adapter unplugged), keep trying to reopen it this long "
                        "(default 10 s; 0: stop at once)")
    _live_flutter.add_options(p, "the airspeed in --airspeed-signal")
    p.add_argument("--airspeed-signal", metavar="NAME",
                   help="with --flutter-pair: the airspeed signal (m/s) of your DBC")
    p.add_argument("--airspeed-message", metavar="NAME", help="its message (needed if several have it)")
    p.set_defaults(func=run)


def _flutter(args, tracker, target, bus):
    """The live flutter monitor of --flutter-pair, or None; its --flutter-out target."""
    import os

    from ..daq import LiveFlutter, load_dbc, resolve_signal

    if args.flutter_pair is None:
        if args.airspeed_signal is not None or args.airspeed_message is not None:
            raise UsageError("--airspeed-signal goes with --flutter-pair I,J")
    elif args.airspeed_signal is None:
        raise UsageError("--flutter-pair needs --airspeed-signal NAME: the airspeed of your DBC")
    elif not tracker.started and not pair_auto(args):
        raise UsageError("--flutter-pair needs the modes known before the signal comes (--mode F0 ..., "
                         "or --pair auto: modes 0 and 1), not --mode auto alone")
    has_pair = bool(tracker.pair_configs) or pair_auto(args)  # a pair's modes come first: 0 and 1
    settings, out = _live_flutter.settings(args, tracker.n_modes if tracker.started else 2,
                                           inputs=[args.dbc], taken=(target,), pair_modes=(0, 1) if has_pair else None)
    if settings is None:
        return None, None
    source = resolve_signal(load_dbc(args.dbc), args.airspeed_signal, args.airspeed_message,
                            dbc_name=os.path.basename(args.dbc))
    if source.key == tracker.source.key:
        raise UsageError(f"--airspeed-signal {args.airspeed_signal} is in the tracked signal's message "
                         f"{source.message.name}: one frame is one sample of the signal, give the airspeed its own message")
    return LiveFlutter(settings, source, tracker, on_update=_live_flutter.report, bus=bus), out


def run(args) -> int:
    from ..bus import open_bus
    from ..daq import ResultPublisher, RowSink, acquire, check_publish_ids, last_estimates, summary

    check_rate(args)
    _checks.positive(args.idle_timeout, "--idle-timeout")
    _checks.positive(args.max_seconds, "--max-seconds")
    _checks.positive(args.bitrate, "--bitrate")
    _checks.nonnegative(args.reconnect_timeout, "--reconnect-timeout")
    target, rotation = live_target(args, inputs=[args.dbc])
    report = sys.stderr if target.kind == "stdout" else sys.stdout
    configs, pairs = modes_of(args, args.fs, report)
    publish = not args.no_publish
    tracker = tracker_from_args(args, configs, strict_channel=False, publish=publish, pairs=pairs)
    if publish and not args.publish_bus:
        check_publish_ids(tracker.source)
    flutter, flutter_out = _flutter(args, tracker, target, None)  # checked before the bus opens
    bus = open_bus(args.bus, bitrate=args.bitrate)
    buses = [bus]  # the bus, and each one it was reopened as
    out_bus = None
    try:
        if publish and args.publish_bus:
            out_bus = open_bus(args.publish_bus, bitrate=args.bitrate)
        publisher = ResultPublisher(out_bus or bus, tracker) if publish else None
        if flutter is not None and publish:
            flutter.bus = out_bus or bus

        def reopened(new_bus):
            buses.append(new_bus)
            if publisher is not None and out_bus is None:
                publisher.bus = new_bus  # results go back on the bus they come from
                if flutter is not None:
                    flutter.bus = new_bus

        modes = (", ".join([f"pair {c.f_lo:g} + {c.f_hi:g} Hz" for c in tracker.pair_configs]
                           + [f"{c.f0:g} Hz" for c in tracker.configs]) if tracker.started else
                 f"auto (found in the first {configs.samples / args.fs:g} s of the signal; no row before)")
        print(f"daq: {tracker.source.name} on {args.bus} at {tracker.fs:g} Hz, modes {modes}", flush=True,
              file=report)
        with CsvSink(target, live=True, rotation=rotation) as sink:
            rows = RowSink(sink, publisher, flutter)
            with stop_on_signals() as stop:
                result = acquire(bus, tracker, rows, idle_timeout=args.idle_timeout,
                                 max_seconds=args.max_seconds, stop=stop.is_set, tick=sink.poll,
                                 reopen=(lambda: open_bus(args.bus, bitrate=args.bitrate))
                                 if args.reconnect_timeout > 0 else None,
                                 reconnect_timeout=args.reconnect_timeout, on_reopen=reopened,
                                 on_frame=None if flutter is None else flutter.frame)
            if flutter is not None:
                flutter.finish()
                _live_flutter.write(flutter_out, flutter.updates)
            if tracker.stats.samples == 0:
                why = _why(args, tracker, result)
                if result.reason != "idle":
                    why += f" before any frame carrying {tracker.source.name}"
                raise UsageError(f"{why}; nothing written")
    finally:
        buses[-1].shutdown()
        if out_bus is not None:
            out_bus.shutdown()
    print(f"stopped: {_why(args, tracker, result)}; {written(sink)} ({result.seconds:.1f} s)", file=report)
    for line in summary(tracker) + last_estimates(rows.last):
        print(line, file=report)
    if flutter is not None:
        print(_live_flutter.summary(flutter.airspeeds, flutter.monitor.stats, len(flutter.updates),
                                    flutter.frames if flutter.bus is not None else None), file=report)
        if flutter.bad_airspeed:
            print(f"airspeed frames not decoded or not finite and >= 0: {flutter.bad_airspeed}", file=report)
    if publisher is not None:
        line = f"published {publisher.frames} ModalResult frames"
        if publisher.send_errors:
            line += f"; {publisher.send_errors} send errors (last: {publisher.last_error})"
        print(line, file=report)
    print(f"wrote {rows.rows} rows to {target}", file=report)
    if result.reason == "bus_error":
        print(f"modal-gateway daq: error: bus {args.bus} failed: {result.detail}", file=sys.stderr)
        return 2
    return 0


def _why(args, tracker, result) -> str:
    """Why the acquisition stopped, for the messages."""
    if result.reason == "idle":
        return f"no frame carrying {tracker.source.name} for {args.idle_timeout:g} s"
    if result.reason == "max_seconds":
        return f"--max-seconds {args.max_seconds:g} reached"
    if result.reason == "interrupted":
        return "interrupted (SIGINT/SIGTERM)"
    return f"bus {args.bus} failed: {result.detail}"
