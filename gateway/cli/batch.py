"""``modal-gateway batch``: many recordings re-processed at once, on this machine or a Dask cluster.

``batch INPUTS... --fs HZ --mode F0 ... --out-dir DIR`` tracks every input as ``track`` does
(one-column CSV or .npy) or, with ``--dbc`` and ``--signal``, as ``replay`` does (any log
python-can reads), and writes ``DIR/<input name>.results.csv`` for each, byte for byte what
the single command writes, plus ``DIR/summary.csv``: per input its result (done, skipped,
failed), rows, samples, seconds, the one-line error of a failed one, and per mode the last
valid frequency and damping with the counts of valid and invalid rows. INPUTS are files or
globs (quote them for the shell). A failed input does not stop the others (exit 1 at the end);
a rerun skips the inputs whose results are complete (a results file appears under its final
name only when whole), so an interrupted batch resumes where it stopped. DIR remembers the
settings (``batch.json``) and refuses another configuration's rerun.

Local runs use a pool of ``--workers`` processes (default: every core); ``--scheduler
ADDRESS`` runs the same tasks on an existing Dask distributed cluster instead (its workers
need this package installed).

``--mode auto`` finds each input's modes in its own first seconds, as ``track --mode auto``
(and ``replay``) do; the summary then has columns for as many modes as the input with the
most, empty where an input has fewer.
"""

from __future__ import annotations

import glob
import os
import sys
import time

from .. import output
from ..batch import SUMMARY_FILE, Source, Task, check_settings, run_task, settings_record, summary_fields, \
    summary_header
from ..errors import UsageError
from . import _checks
from .track import add_tracker_options, auto_finder, tracker_configs


def register(sub) -> None:
    p = sub.add_parser("batch", help="track many recordings at once (process pool or Dask cluster)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="files or globs: CSV/.npy signals, or CAN logs")
    p.add_argument("--fs", type=float, required=True, metavar="HZ", help="sampling rate")
    add_tracker_options(p, auto=True)
    p.add_argument("--engine", choices=("c", "numpy"), default="c", help="c kernel (default) or numpy reference")
    p.add_argument("--dbc", metavar="FILE", help="the inputs are CAN logs: your DBC (with --signal)")
    p.add_argument("--signal", metavar="NAME", help="signal to track in the logs")
    p.add_argument("--message", metavar="NAME", help="message of the signal (needed if several have it)")
    p.add_argument("--counter", metavar="NAME", help="counter signal of the same message")
    p.add_argument("--channel", action="append", metavar="CH",
                   help="signals: a column (header name or 0-based index) of multi-column inputs, repeat "
                        "for several (as track); logs: use only frames of this CAN channel")
    p.add_argument("--out-dir", required=True, metavar="DIR", help="where the results and summary.csv go")
    p.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask distributed scheduler instead")
    p.set_defaults(func=run)


def expand(patterns: list[str]) -> list[str]:
    """The inputs the patterns name, in order, each once; a pattern naming nothing is an error."""
    out, seen = [], set()
    for pat in patterns:
        matches = sorted(glob.glob(pat)) if glob.has_magic(pat) else [pat]
        if not matches:
            raise UsageError(f"{pat}: no file matches")
        for m in matches:
            if not os.path.isfile(m):
                raise UsageError(f"{m}: not a file")
            key = os.path.realpath(m)
            if key not in seen:
                seen.add(key)
                out.append(m)
    return out


def results_name(path: str) -> str:
    base = os.path.basename(path)
    for suffix in (".gz", ".csv", ".npy", ".asc", ".blf", ".log", ".trc", ".mf4"):
        if base.lower().endswith(suffix):
            base = base[: -len(suffix)]
            if suffix != ".gz":
                break
    return base + ".results.csv"


class _Progress:
    """Files and samples done, redrawn on a terminal about once a second (silent otherwise)."""

    def __init__(self, total: int, stream=None):
        self.total, self.stream = total, stream if stream is not None else sys.stderr
        self.files = self.samples = 0
        self.shown = 0.0
        self.start = time.monotonic()

    def __call__(self, outcome) -> None:
        self.files += 1
        self.samples += outcome.samples
        now = time.monotonic()
        if self.stream.isatty() and (now - self.shown > 1.0 or self.files == self.total):
            self.shown = now
            rate = self.samples / max(now - self.start, 1e-9)
            end = "\n" if self.files == self.total else ""
            self.stream.write(f"\rbatch: {self.files}/{self.total} files, {self.samples:,} samples "
                              f"({rate:,.0f} samples/s){end}")
            self.stream.flush()


def _run_local(tasks, workers, on_done):
    from concurrent.futures import ProcessPoolExecutor, as_completed
    import multiprocessing

    if workers == 1:
        for t in tasks:
            on_done(run_task(t))
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        for fut in as_completed([pool.submit(run_task, t) for t in tasks]):
            on_done(fut.result())


def _run_dask(tasks, address, on_done):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UsageError("--scheduler needs Dask distributed (pip install 'dask[distributed]')") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"--scheduler {address}: cannot connect ({str(exc).splitlines()[0]})") from None
    try:
        futures = client.map(run_task, tasks, pure=False)
        for fut in as_completed(futures):
            on_done(fut.result())
    finally:
        client.close()


def run(args) -> int:
    _checks.positive(args.fs, "--fs")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    if (args.dbc is None) != (args.signal is None):
        raise UsageError("--dbc and --signal go together (the inputs are then CAN logs)")
    finder = auto_finder(args, args.fs)  # --mode auto: each input's modes found in it
    configs = finder if finder is not None else tracker_configs(args, args.fs)
    if args.dbc is not None and args.channel and len(args.channel) > 1:
        raise UsageError("--channel: one CAN channel for logs")
    source = None if args.dbc is None else Source(os.path.abspath(args.dbc), args.signal, args.message,
                                                   args.counter, args.channel[0] if args.channel else None)
    channels = tuple(args.channel or ()) if source is None else ()
    if source is not None:
        from ..daq import load_dbc, resolve_signal

        resolve_signal(load_dbc(args.dbc), args.signal, args.message, args.counter,
                       dbc_name=os.path.basename(args.dbc))  # a bad DBC or signal: one error up front
    inputs = expand(args.inputs)
    directory = args.out_dir
    if os.path.exists(directory) and not os.path.isdir(directory):
        raise UsageError(f"--out-dir {directory}: not a directory")
    os.makedirs(directory, exist_ok=True)
    names = {}
    for path in inputs:
        name = results_name(path)
        if name in names:
            raise UsageError(f"{path} and {names[name]} would both write {os.path.join(directory, name)}")
        names[name] = path
    summary_target = output.resolve(os.path.join(directory, SUMMARY_FILE), "--out-dir", inputs=inputs)
    # a batch killed mid-file leaves only its hidden temporary file (.NAME.XXXX.part): remove
    # those of this batch's results, never a file under a final name
    for name in names:
        for stale in glob.glob(os.path.join(glob.escape(directory), f".{glob.escape(name)}.*.part")):
            os.remove(stale)
    record = settings_record(configs, args.engine, source)
    record["channels"] = list(channels)
    check_settings(directory, record)
    modes = finder if finder is not None else tuple(configs)
    tasks = [Task(path, os.path.join(directory, results_name(path)), modes, args.engine, source, channels)
             for path in inputs]
    progress = _Progress(len(tasks))
    outcomes = {}

    def done(outcome):
        outcomes[outcome.input] = outcome
        progress(outcome)

    if args.scheduler:
        _run_dask(tasks, args.scheduler, done)
    else:
        _run_local(tasks, args.workers or os.cpu_count() or 1, done)
    n = len(configs) if finder is None else max([o.modes for o in outcomes.values()] + [0])
    n_channels = max(len(channels), 1)
    with output.AtomicFile(summary_target) as fh:
        fh.write(",".join(summary_header(n, n_channels)) + "\n")
        for t in tasks:
            fh.write(",".join(summary_fields(outcomes[t.input], n, n_channels)) + "\n")
    counts = {k: sum(1 for o in outcomes.values() if o.result == k) for k in ("done", "skipped", "failed")}
    print(f"{len(tasks)} inputs: {counts['done']} done, {counts['skipped']} skipped (already complete), "
          f"{counts['failed']} failed; summary in {os.path.join(directory, SUMMARY_FILE)}")
    for o in outcomes.values():
        if o.result == "failed":
            print(f"failed: {o.input}: {o.error}", file=sys.stderr)
    return 1 if counts["failed"] else 0
