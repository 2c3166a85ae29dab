"""Instructions per input sample of the kernel on the host, counted by valgrind's callgrind.

These are x86-64 instructions of the host build (host_check.c without sanitizers, -O3 as the
Python extension), not Cortex-M4 cycles: they rank the costs and scale with the settings, but
an M4F needs its own measurement (DWT cycle counter on the board) for a cycle budget.

For every program (double and float build) and every case of the vectors, callgrind runs once
per function with ``--toggle-collect=<function>`` (inclusive cost of that function alone):

* ``mgw_tracker_process``  everything per input sample (ring push, filters, estimator, retunes);
* ``mgw_wavelet_apply``     the FIR at the decimated instants (two filters during a retune);
* ``mgw_mode_update``       estimator, modal parameters and adaptation, per decimated instant;
* ``mgw_wavelet_design``    the taps of a new filter, once per retune, inside one sample's call.

Usage: callgrind_report.py [--valgrind valgrind] --vectors build/vectors.npz [--out DIR] PROGRAM ...
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

FUNCTIONS = ("mgw_tracker_process", "mgw_wavelet_apply", "mgw_mode_update", "mgw_wavelet_design")


def instructions(valgrind: str, program: str, case: str, function: str, out_dir: str) -> tuple[int, str]:
    """Inclusive instruction count of ``function`` and the program's output."""
    out_file = os.path.join(out_dir, f"callgrind.{os.path.basename(program)}.{case}.{function}")
    run = subprocess.run(
        [valgrind, "--tool=callgrind", f"--callgrind-out-file={out_file}",
         f"--toggle-collect={function}", program, case],
        check=True, capture_output=True, text=True,
    )
    with open(out_file) as f:
        for line in f:
            if line.startswith("totals:"):
                return int(line.split()[1]), run.stdout
    raise RuntimeError(f"no totals in {out_file}")


def run_stats(stdout: str) -> dict[str, int]:
    """Samples, decimation, taps, estimates and retunes from the program's output."""
    stats = {}
    for line in stdout.splitlines():
        words = line.split()
        if words and words[0] == "INPUT":
            stats["samples"] = int(words[1])
        elif words and words[0] == "CASE":
            stats["decimation"], stats["taps"] = int(words[2]), int(words[3])
        elif words and words[0] == "END":
            stats["estimates"], stats["retunes"] = int(words[2]), int(words[3])
    return stats


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--valgrind", default="valgrind")
    parser.add_argument("--vectors", required=True)
    parser.add_argument("--out", default=".", help="directory for the callgrind output files")
    parser.add_argument("programs", nargs="+")
    args = parser.parse_args(argv)
    cases = list(json.loads(str(np.load(args.vectors)["configs"])))

    print("Host x86-64 instructions (callgrind Ir), not Cortex-M4 cycles")
    print(f"  {'build':<18} {'case':<5} {'D':>3} {'taps':>5} {'per sample':>10} "
          f"{'FIR/instant':>11} {'estim/instant':>13} {'design/retune':>13}")
    for program in args.programs:
        for case in cases:
            counts, stdout = {}, ""
            for function in FUNCTIONS:
                counts[function], stdout = instructions(args.valgrind, program, case, function, args.out)
            s = run_stats(stdout)
            design = counts["mgw_wavelet_design"] / s["retunes"] if s["retunes"] else float("nan")
            print(f"  {os.path.basename(program):<18} {case:<5} {s['decimation']:>3} {s['taps']:>5} "
                  f"{counts['mgw_tracker_process'] / s['samples']:>10.0f} "
                  f"{counts['mgw_wavelet_apply'] / s['estimates']:>11.0f} "
                  f"{counts['mgw_mode_update'] / s['estimates']:>13.0f} {design:>13.0f}")
    print("  per sample: mean over the run, retunes included; the other columns are per call")
    return 0


if __name__ == "__main__":
    sys.exit(main())
