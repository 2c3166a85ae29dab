"""Many inputs, one results file each: the work of ``modal-gateway batch``.

Each :class:`Task` is one input (a signal ``track`` reads, or a python-can log that ``replay``
reads with the user's DBC) and its results file; :func:`run_task` does exactly what ``track``
or ``replay`` does to it (the same library functions: :func:`gateway.pipeline.track_input`,
:func:`gateway.daq.replay_log`) and writes the results through a temporary file renamed into
place, so a results file under its final name is always complete. It never raises: a failure
is its summary row's one-line error. Tasks are independent, so they run in a local process
pool or on a Dask cluster alike (gateway/cli/batch.py).

A directory of results remembers the settings that made it (``batch.json``): a rerun with the
same settings skips the inputs whose results exist (resumable); other settings are refused
instead of mixing results of two configurations.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .config import INVALID_MASK
from .errors import UsageError
from .results import ROW_DTYPE

#: The settings record of a results directory.
SETTINGS_FILE = "batch.json"
SUMMARY_FILE = "summary.csv"


@dataclass(frozen=True)
class Source:
    """Where the signal is in a CAN log (``replay``'s options); None for plain signals."""

    dbc: str
    signal: str
    message: str | None = None
    counter: str | None = None
    channel: str | None = None


@dataclass(frozen=True)
class Task:
    input: str
    output: str
    configs: tuple  # TrackerConfig per mode, or a gateway.pipeline.ModeFinder (--mode auto)
    engine: str = "c"
    source: Source | None = None
    channels: tuple = ()  # columns of a multi-column signal (track's --channel)


@dataclass
class Outcome:
    """One summary row."""

    input: str
    output: str
    result: str  # done, skipped, failed
    modes: int = 0  # modes tracked (with --mode auto, those found in this input)
    rows: int = 0
    samples: int = 0
    seconds: float = 0.0
    error: str = ""
    last: list = field(default_factory=list)  # per mode: (f, zeta) of the last valid row, or None
    valid: list = field(default_factory=list)  # per mode: valid rows
    invalid: list = field(default_factory=list)  # per mode: rows not valid


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:300]


def _summarise(out: Outcome, rows: np.ndarray, n_modes: int | None, channel: np.ndarray | None = None,
               n_channels: int = 1) -> Outcome:
    """Per channel and mode (channel-major): the last valid (f, zeta) and the row counts.
    ``n_modes`` None: as many as the rows hold (the modes --mode auto found)."""
    out.rows = int(len(rows))
    if n_modes is None:
        n_modes = int(rows["mode"].max()) + 1 if len(rows) else 0
    out.modes = n_modes
    for c in range(n_channels):
        for m in range(n_modes):
            sel = rows["mode"] == m
            if channel is not None:
                sel &= channel == c
            mine = rows[sel]
            ok = (mine["status"] & INVALID_MASK) == 0
            out.valid.append(int(ok.sum()))
            out.invalid.append(int((~ok).sum()))
            out.last.append((float(mine["freq_hz"][ok][-1]), float(mine["damping"][ok][-1])) if ok.any() else None)
    return out


def run_task(task: Task) -> Outcome:
    """Track one input into its results file (see the module doc); never raises."""
    from . import output
    from .sinks import CsvSink

    start = time.monotonic()
    out = Outcome(task.input, task.output, "done")
    auto = not isinstance(task.configs, tuple)
    n_modes = None if auto else len(task.configs)
    if os.path.exists(task.output):  # complete: files appear under their final name only
        out.result = "skipped"
        try:
            rows, channel = _read_with_channels(task.output, task.channels)
            return _summarise(out, rows, n_modes, channel, max(len(task.channels), 1))
        except (OSError, ValueError) as exc:
            out.result, out.error = "failed", f"existing results unreadable: {_one_line(exc)}"
            return out
    try:
        configs = task.configs if auto else list(task.configs)
        target = output.resolve(task.output, "--out-dir", inputs=[task.input])
        if task.source is None:
            from .pipeline import track_input

            done = track_input(task.input, configs, engine=task.engine, channels=list(task.channels) or None)
            rows, out.samples = done.rows, done.samples
            with CsvSink(target, channels=done.channels) as sink:
                sink.write_rows(rows, done.channel)
            _summarise(out, rows, len(done.configs), done.channel, max(len(task.channels), 1))
        else:
            from .daq import SignalTracker, load_dbc, replay_log, resolve_signal

            src = task.source
            db = load_dbc(src.dbc)
            signal = resolve_signal(db, src.signal, src.message, src.counter, dbc_name=os.path.basename(src.dbc))
            if auto:
                tracker = SignalTracker(signal, None, channel=src.channel, strict_channel=True, find_modes=configs,
                                        find_samples=configs.samples, fs=configs.template.fs)
            else:
                tracker = SignalTracker(signal, configs, channel=src.channel, strict_channel=True)
            parts = []
            with CsvSink(target) as sink:
                def keep(block):
                    parts.append(block)
                    sink.write_rows(block)

                replay_log(task.input, tracker, keep, channel=src.channel, counter=src.counter)
            rows = np.concatenate(parts) if parts else np.zeros(0, dtype=ROW_DTYPE)
            out.samples = tracker.stats.samples
            _summarise(out, rows, len(tracker.configs) if tracker.configs is not None else 0)
    except (UsageError, OSError, ValueError, RuntimeError) as exc:
        out.result, out.error = "failed", _one_line(exc)
    except Exception as exc:  # a bug, reported per file: the other files go on
        out.result, out.error = "failed", f"{type(exc).__name__}: {_one_line(exc)}"
    out.seconds = time.monotonic() - start
    return out


def _read_with_channels(path: str, channels: tuple) -> tuple:
    """(rows, each row's channel index or None) of an existing results file."""
    from .results import read_results

    rows = read_results(path)
    if len(channels) <= 1:
        return rows, None
    with open(path, encoding="utf-8") as fh:
        names = [line.rstrip("\n").rsplit(",", 1)[1] for line in fh.readlines()[1:]]
    index = {n: k for k, n in enumerate(channels)}
    return rows, np.array([index[n] for n in names], dtype=np.int64)


def settings_record(configs, engine: str, source: Source | None) -> dict:
    """The settings that make a results directory: the modes' configurations, or with --mode
    auto the acquisition's settings and the template the modes found are tracked with."""
    if isinstance(configs, (list, tuple)):
        modes = {"configs": [asdict(c) for c in configs]}
    else:
        template = {k: v for k, v in asdict(configs.template).items() if k != "f0"}
        modes = {"auto": {"seconds": configs.seconds, "n_modes": configs.n_modes,
                          "band": None if configs.band is None else list(configs.band),
                          "separate": configs.separate, "template": template}}
    return {**modes, "engine": engine,
            "source": None if source is None else {k: v for k, v in asdict(source).items() if k != "dbc"}}


def check_settings(directory: str, record: dict) -> None:
    """Refuse a results directory made with other settings; record them in a new one."""
    from . import output

    path = os.path.join(directory, SETTINGS_FILE)
    if os.path.exists(path):
        try:
            with open(path, encoding="utf-8") as fh:
                old = json.load(fh)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--out-dir {directory}: {SETTINGS_FILE} unreadable ({_one_line(exc)})") from None
        if old != json.loads(json.dumps(record)):
            raise UsageError(f"--out-dir {directory} holds results of other settings ({SETTINGS_FILE}); "
                             f"give another directory, or remove it to start afresh")
        return
    with output.AtomicFile(output.resolve(path, "--out-dir")) as fh:
        json.dump(record, fh, indent=1, sort_keys=True)
        fh.write("\n")


def summary_header(n_modes: int, n_channels: int = 1) -> list[str]:
    head = ["input", "results", "result", "rows", "samples", "seconds", "error"]
    for c in range(n_channels):
        for m in range(n_modes):
            key = f"{m}" if n_channels == 1 else f"{c}_{m}"  # channel c (--channel order), mode m
            head += [f"freq_hz_{key}", f"damping_{key}", f"valid_rows_{key}", f"invalid_rows_{key}"]
    return head


def summary_fields(o: Outcome, n_modes: int, n_channels: int = 1) -> list[str]:
    """The summary row of ``o`` under summary_header(n_modes, n_channels); an input with fewer
    modes (--mode auto) leaves the others' fields empty."""
    def text(v):
        return '"' + v.replace('"', '""') + '"' if ("," in v or '"' in v) else v

    from .sinks import CsvSink

    real = CsvSink.FORMATS[2]  # the digits of the results files, so that a skipped input reads the same
    fields = [text(o.input), text(o.output), o.result, str(o.rows), str(o.samples), f"{o.seconds:.3f}", text(o.error)]
    for c in range(n_channels):
        for m in range(n_modes):
            k = c * o.modes + m  # the outcome's own channel-major index
            have = m < o.modes and k < len(o.valid)
            last = o.last[k] if have else None
            fields += ["" if last is None else real % last[0], "" if last is None else real % last[1],
                       str(o.valid[k]) if have else "", str(o.invalid[k]) if have else ""]
    return fields
