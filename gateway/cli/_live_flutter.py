"""The live flutter monitor's options of ``run`` and ``daq``: the C gateway node runs it on a
pair of the tracked modes and the airspeed, publishes FlutterWarning and FlutterMargin after
each test point (docs/protocol.md), prints one line per update and, with ``--flutter-out``,
writes the updates as ``modal-gateway flutter`` does."""

from __future__ import annotations

import sys

from .. import output
from ..errors import UsageError
from ..flutter import DEFAULT_DENSITY, FlutterSettings
from . import _checks


def add_options(p, airspeed_from: str) -> None:
    g = p.add_argument_group("flutter monitor")
    g.add_argument("--flutter-pair", metavar="I,J",
                   help=f"run the flutter monitor on modes I and J (their --mode order) and {airspeed_from}; "
                        f"or pair: on the two modes of --pair, wherever they are numbered")
    g.add_argument("--flutter-dwell", type=float, default=20.0, metavar="S",
                   help="shortest dwell at constant airspeed that makes a test point (default 20 s)")
    g.add_argument("--density", type=float, default=DEFAULT_DENSITY, metavar="KG_M3",
                   help=f"air density for dynamic pressure (default {DEFAULT_DENSITY:g})")
    g.add_argument("--flutter-out", metavar="FLUTTER.csv",
                   help="also write the monitor's updates (modal-gateway flutter's columns)")


def settings(args, n_modes: int, inputs=(), taken=(), pair_modes=None,
             counted: str = "modes are tracked") -> tuple[FlutterSettings | None, output.Target | None]:
    """(the monitor's settings or None, the --flutter-out target or None), checked before any work.
    ``pair_modes``: what ``--flutter-pair pair`` means (the --pair's two mode indices, or
    gateway.flutter.ON_PAIR where the node numbers them), None without a --pair."""
    if args.flutter_pair is None:
        if args.flutter_out is not None:
            raise UsageError("--flutter-out needs --flutter-pair I,J")
        return None, None
    _checks.positive(args.flutter_dwell, "--flutter-dwell")
    _checks.positive(args.density, "--density")
    if args.flutter_pair.strip().lower() == "pair":
        if pair_modes is None:
            raise UsageError("--flutter-pair pair: no --pair is tracked; give --pair, or two mode indices I,J")
        pair = pair_modes
    else:
        pair = _checks.mode_pair(args.flutter_pair, "--flutter-pair")
        if max(pair) >= n_modes:
            raise UsageError(f"--flutter-pair {args.flutter_pair}: {n_modes} {counted} (indices 0 .. {n_modes - 1})")
    target = None
    if args.flutter_out is not None:
        target = output.resolve(args.flutter_out, "--flutter-out", inputs=inputs)
        for other in taken:
            if other is not None and other.path == target.path:
                raise UsageError(f"--flutter-out {args.flutter_out} is the same file as {other.option}")
    return FlutterSettings(pair, args.flutter_dwell, args.density), target


def report(update, stream=None) -> None:
    """One line per update, as it comes."""
    from ..flutter import prediction_text

    stream = sys.stderr if stream is None else stream
    pred = prediction_text(update)
    pred = pred if update.speed is None else "flutter speed " + pred
    print(f"flutter: t = {update.time_s:g} s, test point {update.airspeed_m_s:.1f} m/s, {update.method}: {pred} "
          f"[{update.level}]", file=stream, flush=True)


def summary(airspeeds: int, stats, updates: int, frames: int | None) -> str:
    """The monitor's closing line (``stats``: an ``mgw_flutter_monitor_stats``)."""
    line = f"flutter monitor: {airspeeds} airspeeds, {stats.points} test points"
    notes = [f"{n} {what}" for n, what in ((stats.skipped, "dwells without a valid estimate of both modes"),
                                           (stats.late, "taken late"), (stats.rejected, "inputs refused"),
                                           (stats.dropped, "older points beyond the 32 fitted")) if n]
    if notes:
        line += " (" + ", ".join(notes) + ")"
    line += f", {updates} updates"
    if frames is not None:
        line += f", {frames} frames sent"
    return line


def write(target, updates) -> None:
    if target is not None:
        from ..flutter import write_updates

        write_updates(target, updates)
