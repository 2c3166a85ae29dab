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
from ..errors import UsageError
from ..pipeline import min_samples
from ..sinks import CsvSink
from .track import add_tracker_options, tracker_configs


def register(sub) -> None:
    p = sub.add_parser("replay", help="track modes in a DAQ signal from a CAN log file (your DBC)",
                       description=__doc__)
    p.add_argument("log", metavar="LOG", help="python-can log file (.asc, .blf, .log, .csv, .trc, ...)")
    add_source_options(p)
    add_tracker_options(p)
    p.add_argument("--out", required=True, metavar="OUT.csv", help="results CSV (- for standard output)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..daq import RowSink, last_estimates, read_log, summary

    check_rate(args)
    configs = tracker_configs(args, args.fs)
    out = output.resolve(args.out, "--out", inputs=[args.log, args.dbc])
    tracker = tracker_from_args(args, configs, strict_channel=True)
    messages = read_log(args.log)
    with CsvSink(out) as sink:
        rows = RowSink(sink)
        for block in tracker.feed(messages):
            rows(block)
        st = tracker.stats
        if st.message_frames == 0:
            where = ""
            if args.channel is not None:
                seen = ", ".join(sorted(str(c) for c in st.channels)) or "none"
                where = f" on channel {args.channel} (channels it is on: {seen})"
            raise UsageError(f"no frame of {tracker.source.message.name} (0x{tracker.source.key[0]:X}){where} "
                             f"among the {st.frames} frames of {args.log}")
        if st.samples == 0 and st.bad_frames:
            raise UsageError(f"none of the {st.message_frames} frames of {tracker.source.message.name} in "
                             f"{args.log} decoded: " + ", ".join(f"{k} {v}" for k, v in sorted(st.errors.items())))
        need = max(min_samples(c) for c in configs)
        if st.samples < need:
            hint = ""
            if st.duplicates:
                hint = (f"; {st.duplicates} frames were dropped as repeats of --counter {args.counter}: "
                        f"does it count the frames?")
            raise UsageError(f"signal too short: {st.samples} samples in {args.log}, need at least {need} "
                             f"for these modes at fs={args.fs:g} Hz{hint}")
    report = sys.stderr if out.kind == "stdout" else sys.stdout
    for line in summary(tracker) + last_estimates(rows.last):
        print(line, file=report)
    print(f"wrote {rows.rows} rows to {out}", file=report)
    return 0
