"""Output options shared by the live commands (``run``, ``daq``); the policy is gateway.output."""

from __future__ import annotations

from .. import output
from ..errors import UsageError
from ..sinks import CsvSink


def add_live_output_options(p) -> None:
    """--out and --rotate of the live commands (run, daq)."""
    p.add_argument("--out", required=True, metavar="OUT.csv",
                   help="results CSV: it appears with the first estimate and grows as they come "
                        "(flushed at least once a second); - for standard output")
    p.add_argument("--rotate", metavar="SIZE|AGE",
                   help="write numbered parts OUT.0001.csv, OUT.0002.csv, ... each with the header, "
                        "a new one when the current one reaches SIZE (e.g. 100MB) or AGE (e.g. 6h)")


def live_target(args, inputs=()):
    """(target, rotation) of ``--out`` / ``--rotate``, checked before any work."""
    target = output.resolve(args.out, "--out", inputs=inputs)
    rotation = output.parse_rotate(args.rotate)
    if rotation is not None and not target.is_file:
        raise UsageError(f"--rotate needs a file for --out, not {target}")
    return target, rotation


def written(sink: CsvSink) -> str:
    """Where the rows are, for the messages."""
    paths = sink.paths
    if not paths:
        return "nothing was written"
    return f"the {sink.rows} rows are in " + (paths[0] if len(paths) == 1 else f"{paths[0]} .. {paths[-1]}")
