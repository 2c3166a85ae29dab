"""``modal-gateway flutter``: a flutter monitor over a tracked run and its airspeed record.

``flutter RESULTS.csv --airspeed AIRSPEED.csv --out FLUTTER.csv`` finds the test points of
the run (each dwell of at least ``--dwell`` s at constant airspeed, taken at its end), and
after each one predicts the flutter speed from the points so far only, as a monitor would:

* ``zw``: the Zimmerman-Weissenburger flutter margin of the mode pair (``--pair I,J``, the
  results' ``mode`` indices) against dynamic pressure, a weighted quadratic extrapolated to 0;
* ``damping``: the classical extrapolation of each mode's damping against airspeed, the lower
  of the two predicted speeds.

FLUTTER.csv has the header ``time_s,airspeed_m_s,method,margin,margin_sigma,flutter_speed_m_s,
flutter_speed_lo_m_s,flutter_speed_hi_m_s,level``: one row per method and test point, the
interval 95 % (``inf`` where the band's upper edge never reaches 0), empty fields where no
prediction exists (fewer than three points, or a fit that does not reach 0: never a made-up
number). ``level``: ``warning`` when the predicted speed's lower bound is within 5 % of the
current airspeed, or the margin's 3-sigma lower bound reaches 0; ``advisory`` within 10 %;
else ``none``. The margin is in (rad/s)^4 (zw) or a damping ratio (damping).

Results of several channels (``track --channel A --channel B``: the pair tracked on each
sensor, a ``channel`` column) make one monitor with a sensor per channel: each test point
takes, per mode, the estimate with the smallest damping variance among the channels (the
better-placed sensor for each mode, with its own covariance).

AIRSPEED.csv has a header naming ``time_s`` and ``airspeed_m_s`` (or ``dynamic_pressure_pa``,
converted with ``--density``); a simulation's truth file (``simulate flutter-steps``) is one.
"""

from __future__ import annotations

import sys

from ..errors import UsageError
from ..flutter import DEFAULT_DENSITY, METHODS, monitor, read_airspeed, write_updates
from . import _checks
from .track import check_outputs


def register(sub) -> None:
    p = sub.add_parser("flutter", help="predict the flutter speed from a tracked run and its airspeed",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("results", metavar="RESULTS.csv", help="track's (or run's) results file")
    p.add_argument("--airspeed", required=True, metavar="AIRSPEED.csv",
                   help="time_s and airspeed_m_s (or dynamic_pressure_pa) columns")
    p.add_argument("--pair", default="0,1", metavar="I,J", help="the two modes of the pair (default 0,1)")
    p.add_argument("--method", choices=("zw", "damping", "both"), default="both",
                   help="zw: flutter margin; damping: damping extrapolation; both (default)")
    p.add_argument("--density", type=float, default=DEFAULT_DENSITY, metavar="KG_M3",
                   help=f"air density for dynamic pressure (default {DEFAULT_DENSITY:g})")
    p.add_argument("--dwell", type=float, default=20.0, metavar="S",
                   help="shortest dwell at constant airspeed that makes a test point (default 20 s)")
    p.add_argument("--out", required=True, metavar="FLUTTER.csv", help="the monitor's rows (- for stdout)")
    p.add_argument("--plot", metavar="FLUTTER.png", help="also draw frequency, damping and the margin against "
                                                         "airspeed, with the extrapolation")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..flutter import prediction_text
    from ..results import read_channels, read_results

    _checks.positive(args.density, "--density")
    _checks.positive(args.dwell, "--dwell")
    pair = _checks.mode_pair(args.pair, "--pair")
    out, plot = check_outputs(args, [args.results, args.airspeed])
    try:
        rows = read_results(args.results)
        channels = read_channels(args.results)
    except OSError as exc:
        raise UsageError(f"{args.results}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise UsageError(str(exc).splitlines()[0]) from None
    t_air, v_air = read_airspeed(args.airspeed, args.density)
    methods = METHODS if args.method == "both" else (args.method,)
    run_ = monitor(rows, t_air, v_air, pair, args.dwell, methods, args.density, channels)
    points, updates, skipped = run_.points, run_.updates, run_.stats.skipped
    if len(points) < 3:
        raise UsageError(f"{len(points)} test points (dwells of at least {args.dwell:g} s at constant airspeed"
                         + (f", {skipped} without a valid estimate of both modes" if skipped else "")
                         + "): at least 3 are needed to extrapolate")
    staged_plot = None
    if plot is not None:  # drawn before anything is committed
        from ..plot import render_flutter_plot

        staged_plot = render_flutter_plot(points, updates, plot, args.density,
                                          title=f"{args.results}: modes {pair[0]} and {pair[1]}")
    write_updates(out, updates, staged_plot)
    report = sys.stderr if out.kind == "stdout" else sys.stdout
    print(f"{len(points)} test points" + (f" ({skipped} dwells skipped: no valid estimate of both modes)"
                                          if skipped else ""), file=report)
    for time_s in sorted({u.time_s for u in updates}):  # one line per test point, as it was updated
        these = [u for u in updates if u.time_s == time_s]
        line = f"  {these[0].airspeed_m_s:g} m/s (t = {time_s:g} s):"
        zw = next((u for u in these if u.method == "zw" and u.margin is not None), None)
        if zw is not None:
            rel = f" ({100 * zw.margin_sigma / abs(zw.margin):.0f} %)" if zw.margin else ""
            line += f" margin {zw.margin:.4g} +- {zw.margin_sigma:.2g}{rel};"
        line += ";".join(f" {u.method} {prediction_text(u)} [{u.level}]" for u in these)
        print(line, file=report)
    for method in methods:
        last = [u for u in updates if u.method == method][-1]
        first_warning = next((u for u in updates if u.method == method and u.level == "warning"), None)
        if last.speed is None:
            line = f"{method}: no prediction at {last.airspeed_m_s:g} m/s"
        else:
            line = f"{method}: flutter speed {prediction_text(last)} after the point at {last.airspeed_m_s:g} m/s"
        line += (f"; first warning at {first_warning.airspeed_m_s:g} m/s (t = {first_warning.time_s:g} s)"
                 if first_warning else "; no warning")
        print(line, file=report)
    print(f"wrote {len(updates)} rows to {out}", file=report)
    return 0
