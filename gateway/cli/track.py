"""``modal-gateway track``: offline tracking of a recorded response (same kernel as the gateway)."""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from .. import output
from ..config import INVALID_MASK, TrackerConfig, why_no_valid_estimate
from ..errors import NO_VALID_ESTIMATE, UsageError
from ..pipeline import ENGINES, track_input
from ..sinks import CsvSink
from . import _checks


def mode_value(text: str):
    """A --mode value: a frequency in Hz, or ``auto``."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither a frequency in Hz nor auto") from None


def add_tracker_options(p, pair: bool = False, auto: bool = False, pair_after: bool = False) -> None:
    """Estimator options shared by ``track``, ``run``, ``daq`` and ``replay`` (``pair``: also
    ``--pair``, and ``--mode`` becomes optional; ``auto``: the options of ``--mode auto`` and
    ``--pair auto``; ``pair_after``: the pair's modes come after the others, as in ``run``)."""
    p.add_argument("--mode", type=mode_value, action="append", required=not pair, metavar="F0",
                   help="initial centre frequency of a mode to track, Hz (repeat for several modes)"
                        + ("; or auto: find the modes in the first seconds of the signal" if auto else ""))
    if auto:
        p.add_argument("--modes", type=int, metavar="N",
                       help="with --mode auto: track at most the N strongest modes found")
        p.add_argument("--band", metavar="LO:HI",
                       help="with --mode auto: look for modes between LO and HI Hz only")
        p.add_argument("--acquire-seconds", type=float, metavar="S",
                       help="with --mode auto: the length of signal searched (default 120 s, or the "
                            "whole record if shorter); nothing is tracked before it is in")
    if pair:
        p.add_argument("--pair", metavar="F_LO,F_HI",
                       help="two close modes tracked together, one of them possibly heavily damped "
                            "(a flutter pair): their expected frequencies, Hz. An AR(4) fit on the "
                            "subsampled raw response (no wavelet filter) gives both; they become "
                            + ("the two modes after the --mode ones" if pair_after else
                               "modes 0 and 1, before the --mode ones")
                            + ". Uses --memory; the decimation gives 5 samples per period of F_HI"
                            + ("" if not auto else
                               "; or auto (with --mode auto): the two strongest of the modes the "
                               "accelerator's scan keeps, which its filters track too" if pair_after else
                               "; or auto: the two strongest modes the acquisition finds (its --band, "
                               "--modes, --acquire-seconds), with --mode auto the others tracked by "
                               "wavelet filters"))
    p.add_argument("--memory", type=float, default=20.0, metavar="SECONDS",
                   help="estimator memory: time constant of the forgetting (default 20 s)")
    p.add_argument("--cycles", type=float, default=None, metavar="N",
                   help="wavelet bandwidth in Morlet cycles (default 3; with --mode auto each mode "
                        "gets at least 3 and as many more as keep the other lines found out of its filter)")
    p.add_argument("--tolerance", type=float, default=0.02, metavar="FRAC",
                   help="retune when the estimate leaves fw by more than FRAC*fw and by more than "
                        "its noise (default 0.02)")
    p.add_argument("--min-retune", type=float, default=None, metavar="SECONDS",
                   help="minimum time between two retunes (default half the memory); a mode that "
                        "jumps out of its filter's band is re-acquired without waiting")
    p.add_argument("--samples-per-period", type=float, default=8.0, metavar="N",
                   help="decimated samples per period at F0 (default 8)")
    p.add_argument("--estimator", choices=("riv", "ls"), default="riv",
                   help="riv: instrumental variables, unbiased (default); ls: the paper's least squares")
    p.add_argument("--no-adapt", action="store_true", help="keep the wavelet filters at F0")
    p.add_argument("--no-rescan", action="store_true",
                   help="re-acquire a mode that left its filter's band at the guide's frequency, "
                        "without a scan of the raw input for it (run: without asking the "
                        "accelerator's scan)")


#: TrackerConfig's names for its fields, as the options the user typed.
OPTION_NAMES = (("mode frequency", "--mode"), ("minimum retune interval", "--min-retune"),
                ("samples per period", "--samples-per-period"), ("memory", "--memory"),
                ("cycles", "--cycles"), ("tolerance", "--tolerance"), ("fs", "--fs"))


def tracker_configs(args, fs: float, modes=None) -> list[TrackerConfig]:
    """One checked configuration per --mode (or per frequency of ``modes``); errors name the
    options."""
    if modes is None and "auto" in args.mode:
        raise UsageError("--mode auto finds the modes in raw samples (track, replay, daq, batch) or in an accelerator's scan (run): give this "
                         "command the frequencies, for example from `track --mode auto` on a recording")
    try:
        return [
            TrackerConfig(
                fs=fs, f0=f0, cycles=TrackerConfig.cycles if args.cycles is None else args.cycles,
                memory=args.memory, tolerance=args.tolerance,
                min_retune=args.min_retune, samples_per_period=args.samples_per_period,
                estimator=args.estimator, adapt=not args.no_adapt,
                rescan=not getattr(args, "no_rescan", False),
            )
            for f0 in (args.mode if modes is None else modes)
        ]
    except UsageError as exc:
        text = str(exc)
        for field_name, option in OPTION_NAMES:
            if text.startswith(field_name + " "):
                text = option + text[len(field_name):]
                break
        text = text.replace(" memory ", " --memory ")
        raise UsageError(text) from None


def pair_auto(args) -> bool:
    """--pair auto: the pair's frequencies found in the signal."""
    return str(getattr(args, "pair", None) or "").strip().lower() == "auto"


def pair_configs(args, fs: float) -> list:
    """The --pair option as gateway.pair.PairConfig (none without it, and none yet with --pair
    auto: the acquisition finds it); errors name the option."""
    if getattr(args, "pair", None) is None or pair_auto(args):
        return []
    from ..pair import PairConfig

    try:
        lo, hi = (float(v) for v in args.pair.split(","))
    except ValueError:
        raise UsageError(f"--pair {args.pair!r}: expected two frequencies F_LO,F_HI in Hz, for example 5.1,9.2") from None
    if not (0 < lo < hi and hi < fs / 2):
        raise UsageError(f"--pair {args.pair}: need 0 < F_LO < F_HI below the Nyquist frequency {fs / 2:g} Hz")
    _checks.positive(args.memory, "--memory")
    return [PairConfig(fs=fs, f_lo=lo, f_hi=hi, memory_s=args.memory)]


def modes_of(args, fs: float, report) -> tuple:
    """(the --mode configurations, or with --mode auto the function that finds them; the
    --pair configurations): at least one of --mode and --pair, checked."""
    pairs = pair_configs(args, fs)
    if pair_auto(args) and args.mode and "auto" not in args.mode:
        raise UsageError("--pair auto finds the pair in the signal: give it with --mode auto (the other modes "
                         "found tracked too) or alone, not with --mode frequencies")
    if not args.mode and not pairs and not pair_auto(args):
        raise UsageError("give at least one --mode F0 or a --pair F_LO,F_HI")
    configs = mode_finder(args, fs, report)
    if configs is None:
        configs = tracker_configs(args, fs) if args.mode else []
    return configs, pairs


def auto_finder(args, fs: float):
    """With --mode auto: its options, checked, as a gateway.pipeline.ModeFinder; None without
    it (after checking that its options are not given alone)."""
    from ..pipeline import ModeFinder

    auto_modes, auto_pair = "auto" in (args.mode or []), pair_auto(args)
    if not auto_modes and not auto_pair:
        if any(getattr(args, name, None) is not None for name in ("modes", "band", "acquire_seconds")):
            raise UsageError("--modes, --band and --acquire-seconds go with --mode auto")
        return None
    if auto_modes and len(args.mode) > 1:
        raise UsageError("--mode auto finds every mode itself: give it alone, without frequencies")
    band = None
    if args.band is not None:
        try:
            lo, hi = (float(v) for v in args.band.split(":"))
        except ValueError:
            raise UsageError(f"--band {args.band!r}: expected LO:HI in Hz, for example 2:40") from None
        band = (lo, hi)
    if args.modes is not None:
        _checks.at_least(args.modes, "--modes", 1)
    if args.acquire_seconds is not None:
        _checks.positive(args.acquire_seconds, "--acquire-seconds")
    # the other options checked now, on a stand-in frequency; each mode found gets its own
    template = tracker_configs(args, fs, modes=[fs / 4])[0]
    if auto_pair:
        _checks.positive(args.memory, "--memory")
    return ModeFinder(template, 120.0 if args.acquire_seconds is None else args.acquire_seconds, args.modes, band,
                      separate=args.cycles is None, pair_memory=args.memory if auto_pair else None,
                      track_others=auto_modes)


def mode_finder(args, fs: float, report):
    """With --mode auto or --pair auto: a function of the first samples (``.samples`` of them
    are wanted; fewer at the end of a short record) that finds the modes, prints what it found
    to ``report`` and returns their configurations (with --pair auto: them and the pair's, a
    tuple). None without either."""
    finder = auto_finder(args, fs)
    if finder is None:
        return None

    def configs_for(signal):
        configs, pairs, lines = finder.find(signal)
        for line in lines:
            print(line, file=report, flush=True)
        return (configs, pairs) if finder.pair_memory is not None else configs

    configs_for.samples = finder.samples
    return configs_for


def register(sub) -> None:
    p = sub.add_parser("track", help="track modes in a recorded signal (CSV, .npy or stdin)",
                       description=__doc__)
    p.add_argument("input", metavar="INPUT", help="one-column CSV (optional header), .npy, or - for stdin")
    p.add_argument("--fs", type=float, required=True, metavar="HZ", help="sampling rate")
    add_tracker_options(p, pair=True, auto=True)
    p.add_argument("--channel", action="append", metavar="NAME|INDEX",
                   help="a column of a multi-column input (its header name or 0-based index); repeat "
                        "for several, each tracked with the same modes (the results then get a "
                        "channel column)")
    p.add_argument("--engine", choices=ENGINES, default="c", help="c kernel (default) or numpy reference")
    p.add_argument("--out", required=True, metavar="OUT.csv", help="results CSV (- for standard output)")
    p.add_argument("--plot", metavar="OUT.png", help="also draw frequency and damping with 3-sigma bands")
    p.add_argument("--truth", metavar="TRUTH.csv", help="truth file to overlay on the plot")
    p.set_defaults(func=run)


class _Progress:
    """A one-line progress report on a terminal (silent otherwise)."""

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty()

    def __call__(self, done: int, total: int) -> None:
        if self.enabled:
            self.stream.write(f"\rtracking: {100.0 * done / total:5.1f} % ({done}/{total} samples)")
            if done >= total:
                self.stream.write("\n")
            self.stream.flush()


def check_outputs(args, inputs) -> tuple:
    """(results target, plot target or None), checked before any work (gateway.output)."""
    out = output.resolve(args.out, "--out", inputs=inputs)
    plot = None
    if getattr(args, "plot", None) is not None:
        from ..plot import plot_target

        plot = plot_target(args.plot, "--plot", inputs=inputs)
        if plot.path == out.path:
            raise UsageError(f"--plot {args.plot} is the same file as --out")
    return out, plot


def summary_lines(results, fs: float) -> tuple[list[str], bool]:
    """One line per mode: its last valid estimate, or why it has none; and whether every
    mode has a valid estimate."""
    lines, all_valid = [], True
    for k, r in enumerate(results):
        est = r.estimates
        ok = (est["status"] & INVALID_MASK) == 0 if len(est) else np.zeros(0, bool)
        if ok.any():
            last = est[ok][-1]
            lines.append(f"mode {k}: f = {last['freq_hz']:.4f} Hz +- {3 * last['freq_sigma_hz']:.4f} (3 sigma), "
                         f"damping = {100 * last['damping']:.3f} % +- {300 * last['damping_sigma']:.3f}, "
                         f"{r.retunes} retunes")
        else:
            all_valid = False
            lines.append(f"mode {k}: no valid estimate ({why_no_valid_estimate(est['status'])})")
    return lines, all_valid


def run(args) -> int:
    _checks.positive(args.fs, "--fs")
    out, plot = check_outputs(args, [args.input, args.truth])
    truth = None
    if args.truth:
        from ..truth import read_truth

        truth = read_truth(args.truth)
    report = sys.stderr if out.kind == "stdout" else sys.stdout
    configs, pairs = modes_of(args, args.fs, report)
    if plot is not None and args.channel and len(args.channel) > 1:
        raise UsageError("--plot draws one channel: give one --channel, or leave out --plot")
    done = track_input(args.input, configs, engine=args.engine, progress=_Progress(), channels=args.channel,
                       pairs=pairs)
    rows = done.rows
    sink = CsvSink(out, channels=done.channels)
    staged_plot = None
    try:
        sink.write_rows(rows, done.channel)
        if plot is not None:
            from ..plot import render_plot

            f0s = [f for c in done.pairs for f in (c.f_lo, c.f_hi)] + [c.f0 for c in done.configs]
            staged_plot = render_plot(rows, plot, truth=truth, modes_f0=f0s,
                                      title=f"{os.path.basename(args.input)}: {args.estimator}, "
                                            f"memory {args.memory:g} s")
    except BaseException:
        sink.abort()
        raise
    sink.commit()
    if staged_plot is not None:
        staged_plot.commit()
    # With the results on standard output, the summary goes to stderr.
    all_valid = True
    for k, results in enumerate(done.results):
        lines, valid = summary_lines(results, args.fs)
        all_valid = all_valid and valid
        for line in lines:
            print(line if done.channels is None else f"channel {done.channels[k]}: {line}", file=report)
    print(f"wrote {len(rows)} rows to {out}", file=report)
    return 0 if all_valid else NO_VALID_ESTIMATE
