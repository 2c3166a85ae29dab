"""``modal-gateway bench``: throughput of the C kernel against its peers, side by side in one run.

All engines see the same simulated 1-DOF response. Reported: input samples per second per
mode, best of several repeats, and each ratio to the C kernel. padasip's RLS covers only the
estimator step (fed the filter output and its regressors); it is shown twice: run on every
input sample, as a generic pipeline would, and credited with the kernel's decimation (one
update per D inputs). ``scipy.signal.lfilter`` filters every input sample with the same taps
(no decimation, no estimator); ``scipy.signal.upfirdn(taps, x, down=D)`` evaluates the same
filter only at the decimated instants, as the kernel's filter does: the fair peer of the
kernel's filtering (the kernel adds the estimator, the bounds and the adaptation).

The "modes x channels" row runs ``track``'s pipeline (one tracker per mode and channel, in
chunks) over M modes of the same settings on C copies of the signal and reports input samples
per second per mode and channel: how the cost scales from one tracker to M x C on one core.
"""

from __future__ import annotations

import time

import numpy as np

from ..config import TrackerConfig
from ..errors import UsageError
from ..kernel import Tracker
from ..reference import ReferenceTracker
from . import _checks


def register(sub) -> None:
    p = sub.add_parser("bench", help="throughput of the C kernel vs numpy, padasip and lfilter",
                       description=__doc__)
    p.add_argument("--fs", type=float, default=1000.0, help="sampling rate (default 1000 Hz)")
    p.add_argument("--mode", type=float, default=10.0, help="mode frequency (default 10 Hz)")
    p.add_argument("--seconds", type=float, default=2000.0,
                   help="length of the C kernel's input in seconds of signal (default 2000)")
    p.add_argument("--repeats", type=int, default=5, help="repeats; the best is kept (default 5)")
    p.add_argument("--modes-channels", default="3x4", metavar="MxC",
                   help="modes and channels of the scaling row (default 3x4)")
    p.set_defaults(func=run)


def _signal(n: int, fs: float, f: float, seed: int = 0) -> np.ndarray:
    from firmware_sim.plants import simulate

    base = simulate("rig", fs=fs, duration=min(n / fs, 120.0), seed=seed, f0=f).signal
    reps = -(-n // len(base))
    return np.tile(base, reps)[:n]


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure(fs: float, f0: float, seconds: float, repeats: int,
            modes_channels: tuple[int, int] = (3, 4)) -> list[tuple[str, float, str]]:
    """(engine, input samples/s, what it covers) for each engine."""
    import padasip
    import scipy.signal

    cfg = TrackerConfig(fs=fs, f0=f0)
    n_c = int(seconds * fs)
    x = _signal(n_c, fs, f0)
    rows = []

    def c_kernel():
        Tracker(cfg).process(x)

    rows.append(("C kernel (full tracker)", n_c / _best(c_kernel, repeats), "filter+RIV+bounds+adapt"))

    from ..pipeline import track

    m, c = modes_channels
    n_mc = max(1, n_c // (m * c))  # the same total work as the single tracker's run
    x_mc = x[:n_mc]

    def modes_channels_run():
        for _ in range(c):
            track(x_mc, [cfg] * m)

    rows.append((f"C kernel, {m} modes x {c} ch", n_mc * m * c / _best(modes_channels_run, repeats),
                 f"track's pipeline, {m * c} trackers, per mode and channel"))

    x_ref = x[: min(n_c, int(60 * fs))]
    rows.append(("numpy reference", len(x_ref) / _best(lambda: ReferenceTracker(cfg).process(x_ref),
                                                        max(1, repeats // 2)), "filter+RIV+bounds+adapt"))

    tracker = Tracker(cfg)
    taps = tracker.taps
    d = tracker.decimation
    y = scipy.signal.lfilter(taps, [1.0], x_ref)[::d]
    regressors = np.column_stack([y[1:-1], y[:-2]])
    target = y[2:]

    def rls():
        f = padasip.filters.FilterRLS(n=2, mu=cfg.forgetting, w="zeros")
        f.run(target, regressors)

    updates_per_s = len(target) / _best(rls, max(1, repeats // 2))
    rows.append(("padasip FilterRLS", updates_per_s,
                 "RLS step only, one update per input sample (a generic pipeline)"))
    rows.append(("padasip FilterRLS, decimated", updates_per_s * d,
                 f"RLS step only, one update per {d} inputs (as the kernel decimates)"))

    rows.append(("scipy.signal.lfilter", n_c / _best(lambda: scipy.signal.lfilter(taps, [1.0], x), repeats),
                 f"same {len(taps)} taps, every sample"))
    rows.append(("scipy.signal.upfirdn", n_c / _best(lambda: scipy.signal.upfirdn(taps, x, down=d), repeats),
                 f"same {len(taps)} taps, evaluated at every {d}th sample only (the filter alone)"))

    # --mode auto: the cost of finding the modes, once per record, per sample of what it reads
    from firmware_sim.scan_bank import scan

    from ..acquire import acquire
    from ..scan import ScanRequest

    x_acq = x[: min(n_c, int(120 * fs))]
    seconds_acq = len(x_acq) / fs
    rows.append(("acquisition (track --mode auto)",
                 len(x_acq) / _best(lambda: acquire(x_acq, fs, seconds=seconds_acq), max(1, repeats // 2)),
                 f"subspace fit of the first {seconds_acq:g} s, once per record"))
    request = ScanRequest.checked(fs, seconds_acq, None)
    rows.append(("scan bank (run --mode auto)",
                 len(x_acq) / _best(lambda: scan(x_acq, fs, request.frequencies), 1),
                 f"the emulated accelerator's {len(request.frequencies)} bins over {seconds_acq:g} s, once"))
    return rows


#: Bytes held per input sample of the C kernel's run (the signal and the numpy engines' copies).
BYTES_PER_INPUT = 64


def run(args) -> int:
    _checks.positive(args.fs, "--fs")
    _checks.positive(args.mode, "--mode")
    if not args.mode < args.fs / 2:
        raise UsageError(f"--mode {args.mode:g} Hz is not below the Nyquist frequency {args.fs / 2:g} Hz")
    _checks.positive(args.seconds, "--seconds")
    _checks.fits_in_memory(args.seconds * args.fs, BYTES_PER_INPUT, f"--seconds {args.seconds:g} at --fs {args.fs:g}")
    _checks.at_least(args.repeats, "--repeats", 1)
    try:
        m, c = (int(v) for v in args.modes_channels.lower().split("x"))
    except ValueError:
        raise UsageError(f"--modes-channels {args.modes_channels!r}: expected MxC, for example 3x4") from None
    _checks.at_least(m, "--modes-channels' modes", 1)
    _checks.at_least(c, "--modes-channels' channels", 1)
    rows = measure(args.fs, args.mode, args.seconds, args.repeats, (m, c))
    c_rate = rows[0][1]
    print(f"bench: fs = {args.fs:g} Hz, mode {args.mode:g} Hz, one mode, one core, best of {args.repeats}")
    print(f"{'engine':28s} {'input samples/s':>16s} {'C kernel is':>14s}  covers")
    for name, rate, covers in rows:
        ratio = c_rate / rate
        print(f"{name:28s} {rate:16.4g} {ratio:13.1f}x  {covers}")
    return 0
