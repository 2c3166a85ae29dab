"""``modal-gateway replay``: track modes in a DAQ's signal from a recorded CAN log, as fast as possible.

The same decoding and tracking as ``daq`` (your DBC through cantools, the C kernel's full
tracker per --mode), from any log python-can reads (the format comes from the suffix: .asc,
.blf, .log, .csv, .trc, .mf4, ..., also .gz compressed). One frame of the signal's message is
one sample; the frame timestamps are not used (a note is printed if they disagree with --fs).
Writes the results CSV (the columns of ``track``); nothing is written if the log cannot be read.
"""

from __future__ import annotations

import sys

from .. import output
from ..daq import add_source_options, check_rate, tracker_from_args
from ..sinks import CsvSink
from .track import add_tracker_options, modes_of


def register(sub) -> None:
    p = sub.add_parser("replay", help="track modes in a DAQ signal from a CAN log file (your DBC)",
                       description=__doc__)
    p.add_argument("log", metavar="LOG", help="python-can log file (.asc, .blf, .log, .csv, .trc, ...)")
    add_source_options(p)
    add_tracker_options(p, pair=True, auto=True)
    p.add_argument("--out", required=True, metavar="OUT.csv", help="results CSV (- for standard output)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..daq import RowSink, last_estimates, replay_log, summary

    check_rate(args)
    out = output.resolve(args.out, "--out", inputs=[args.log, args.dbc])
    report = sys.stderr if out.kind == "stdout" else sys.stdout
    configs, pairs = modes_of(args, args.fs, report)
    tracker = tracker_from_args(args, configs, strict_channel=True, pairs=pairs)
    with CsvSink(out) as sink:
        rows = RowSink(sink)
        replay_log(args.log, tracker, rows, channel=args.channel, counter=args.counter)
    for line in summary(tracker) + last_estimates(rows.last):
        print(line, file=report)
    print(f"wrote {rows.rows} rows to {out}", file=report)
    return 0
