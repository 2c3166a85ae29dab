"""``modal-gateway simulate``: write a simulated test record and its exact modal truth.

``simulate NAME --out FILE.csv`` writes the measured response to ``FILE.csv`` (header
``response``, one sample per line) and the truth beside it to ``FILE.truth.csv`` (header
``time_s,freq_hz_0,damping_0,freq_hz_1,damping_1,...`` followed by the scenario's extra
per-sample columns, e.g. ``airspeed_m_s``). Floats are written with 17 significant digits,
so they read back bit-exact. Both files are written to temporary files in the target
directory and renamed into place, so a failure leaves no partial file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from firmware_sim.plants import OUTPUTS, SCENARIOS, Simulation, simulate

from .. import output
from ..errors import UsageError
from . import _checks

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
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a numeric parameter of the scenario's model, for example "
                             "sensor_chord=0.6 or pitch_stiffness_factor=0.5 for the wing "
                             "scenarios (repeatable; an unknown name lists the ones it takes)")
    parser.set_defaults(func=run)


def _params(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--param {item!r}: expected NAME=VALUE with a number, for example sensor_chord=0.6") from None
    return out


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
    staged = []
    try:
        for path, (header, data) in tables.items():
            f = output.AtomicFile(output.resolve(str(path), "--out", allow_stream=False))
            staged.append(f)
            np.savetxt(f.fh, data, fmt=FLOAT_FORMAT, delimiter=",", header=",".join(header), comments="")
    except BaseException:
        for f in staged:
            f.abort()
        raise
    for f in staged:
        f.commit()


#: Bytes held per simulated sample, generously: the response, every mode's truth, the
#: integrator's states and the text being written.
BYTES_PER_SAMPLE = 256


def _scenario_default(name: str, param: str):
    import inspect

    factory = SCENARIOS.get(name)
    if factory is None:
        return None
    p = inspect.signature(factory).parameters.get(param)
    return None if p is None or p.default is inspect.Parameter.empty else p.default


def run(args) -> int:
    _checks.positive(args.fs, "--fs")
    _checks.positive(args.duration, "--duration")
    _checks.nonnegative(args.noise, "--noise")
    if args.name not in SCENARIOS:
        raise UsageError(f"unknown scenario {args.name!r}; valid names: {', '.join(SCENARIOS)}")
    fs = args.fs if args.fs is not None else _scenario_default(args.name, "fs")
    duration = args.duration if args.duration is not None else _scenario_default(args.name, "duration")
    if fs is not None and duration is not None:
        _checks.fits_in_memory(fs * duration, BYTES_PER_SAMPLE, f"--duration {duration:g} s at {fs:g} Hz")
    target = output.resolve(str(args.out), "--out", allow_stream=False)
    out = Path(target.path)
    output.resolve(str(truth_path(Path(args.out))), "--out (its truth file)", allow_stream=False)
    kw = {name: value for name, value in (("noise", args.noise), ("output", args.output))
          if value is not None}
    kw.update(_params(args.param))
    sim = simulate(args.name, fs=args.fs, duration=args.duration, seed=args.seed, **kw)
    truth = truth_path(out)
    names = ["response", *sim.sensors]  # a second sensor: one more column (track --channel)
    data = np.column_stack([sim.signal, *sim.sensors.values()])
    _write_atomically({out: (names, data), truth: truth_table(sim)})
    summary = (f"{sim.name}: fs {sim.fs:g} Hz, {sim.signal.size} samples, "
               f"{sim.n_modes} mode{'s' if sim.n_modes != 1 else ''}")
    if "flutter_speed_m_s" in sim.meta:
        summary += (f", flutter speed {sim.meta['flutter_speed_m_s']:.2f} m/s at "
                    f"{sim.meta['flutter_frequency_hz']:.2f} Hz")
    print(f"{summary} -> {out}, {truth}")
    return 0
