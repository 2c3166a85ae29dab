"""``modal-gateway simulate``: write a simulated test record and its exact modal truth.

``simulate NAME --out FILE.csv`` writes the measured response to ``FILE.csv`` (header
``response``, one sample per line) and the truth beside it to ``FILE.truth.csv`` (header
``time_s,freq_hz_0,damping_0,freq_hz_1,damping_1,...`` followed by the scenario's extra
per-sample columns, e.g. ``airspeed_m_s``). Floats are written with 17 significant digits,
so they read back bit-exact. Both files are written to temporary files in the target
directory and renamed into place, so a failure leaves no partial file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from firmware_sim.plants import OUTPUTS, SCENARIOS, Simulation, simulate

from ..errors import UsageError

FLOAT_FORMAT = "%.17g"


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="simulate a test structure and write its response and modal truth",
        description="Simulate a test structure excited by white noise and write the "
        "measured response (FILE.csv) and the exact natural frequency and damping of "
        "every mode at every sample (FILE.truth.csv).",
    )
    parser.add_argument("name", metavar="NAME", help="scenario: " + ", ".join(SCENARIOS))
    parser.add_argument("--out", required=True, type=Path, metavar="FILE.csv",
                        help="response file; the truth goes to FILE.truth.csv beside it")
    parser.add_argument("--fs", type=float, metavar="HZ",
                        help="sampling rate (default: the scenario's)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="record length in seconds (default: the scenario's)")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="random seed (default 0)")
    parser.add_argument("--noise", type=float, metavar="FRAC",
                        help="sensor noise rms as a fraction of the response rms "
                        "(default 0.05)")
    parser.add_argument("--output", metavar="QUANTITY",
                        help="measured quantity: " + " or ".join(OUTPUTS)
                        + " (default displacement)")
    parser.set_defaults(func=run)


def truth_path(out: Path) -> Path:
    """``FILE.csv`` -> ``FILE.truth.csv`` (``FILE`` -> ``FILE.truth.csv``)."""
    base = out.name[: -len(".csv")] if out.name.endswith(".csv") else out.name
    return out.with_name(base + ".truth.csv")


def truth_table(sim: Simulation) -> tuple[list[str], np.ndarray]:
    """Header names and columns of the truth file."""
    names, columns = ["time_s"], [sim.time()]
    for mode in range(sim.n_modes):
        names += [f"freq_hz_{mode}", f"damping_{mode}"]
        columns += [sim.truth_freq[:, mode], sim.truth_damping[:, mode]]
    for key, values in sim.extra.items():
        names.append(key)
        columns.append(values)
    return names, np.column_stack(columns)


def _write_atomically(tables: dict[Path, tuple[list[str], np.ndarray]]) -> None:
    """Write every ``path: (header, data)`` to a temporary file, then rename all into place."""
    staged: list[tuple[str, Path]] = []
    try:
        for path, (header, data) in tables.items():
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            staged.append((tmp, path))
            with os.fdopen(fd, "w", newline="\n") as fh:
                np.savetxt(fh, data, fmt=FLOAT_FORMAT, delimiter=",",
                           header=",".join(header), comments="")
        for tmp, path in staged:
            os.replace(tmp, path)
    finally:
        for tmp, _ in staged:
            if os.path.exists(tmp):
                os.unlink(tmp)


def run(args) -> int:
    out: Path = args.out
    if out.is_dir():
        raise UsageError(f"--out {out} is a directory, not a file")
    if not out.parent.is_dir():
        raise UsageError(f"--out {out}: directory {out.parent} does not exist")
    kw = {name: value for name, value in (("noise", args.noise), ("output", args.output))
          if value is not None}
    sim = simulate(args.name, fs=args.fs, duration=args.duration, seed=args.seed, **kw)
    truth = truth_path(out)
    try:
        _write_atomically({out: (["response"], sim.signal[:, None]), truth: truth_table(sim)})
    except OSError as exc:
        raise UsageError(f"cannot write {exc.filename or out}: {exc.strerror or exc}") from None
    summary = (f"{sim.name}: fs {sim.fs:g} Hz, {sim.signal.size} samples, "
               f"{sim.n_modes} mode{'s' if sim.n_modes != 1 else ''}")
    if "flutter_speed_m_s" in sim.meta:
        summary += (f", flutter speed {sim.meta['flutter_speed_m_s']:.2f} m/s at "
                    f"{sim.meta['flutter_frequency_hz']:.2f} Hz")
    print(f"{summary} -> {out}, {truth}")
    return 0
