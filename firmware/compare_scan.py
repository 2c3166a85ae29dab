"""Compare the scan decision test image's output (main_scan_fw.c) with the double build.

    python compare_scan.py --vectors build/scan_vectors.npz build/fw_scan.out

The M4 decides in float on the same float bins as the double build (make_scan_vectors.py):
every scan must be read (return code 0), with the same peaks, bin for bin, each a line or a
mode as in the double build, and its frequency within 1e-6 and contrast within 1e-5
(relative). Exit 0 when everything agrees.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from compare_monitor import _real  # a real's bit pattern as report.h prints it

TOL_FREQ, TOL_CONTRAST = 1e-6, 1e-5


def parse(text: str):
    """(cases: {case: (return code, found)}, peaks: [(case, bin, line, freq, contrast)], done)."""
    bits, cases, peaks, done = None, {}, [], None
    for line in text.splitlines():
        w = line.split()
        if not w:
            continue
        if w[0] == "SCAN":
            bits = int(w[1])
        elif w[0] == "CASE":
            cases[int(w[1])] = (int(w[2]) - 100, int(w[3]))
        elif w[0] == "PEAK":
            peaks.append((int(w[1]), int(w[2]), int(w[3]), _real(w[4], bits), _real(w[5], bits)))
        elif w[0] == "DONE":
            done = int(w[1])
    return cases, peaks, done


def compare(expected: np.ndarray, n_cases: int, cases: dict, peaks: list) -> list[str]:
    problems = []
    if sorted(cases) != list(range(n_cases)):
        problems.append(f"cases read: {sorted(cases)}, expected 0..{n_cases - 1}")
    for c, (rc, found) in sorted(cases.items()):
        want = int(np.sum(expected[:, 0] == c)) if len(expected) else 0
        if rc != 0 or found != want:
            problems.append(f"case {c}: return code {rc}, {found} peaks; the double build: 0, {want}")
    got = sorted(peaks)
    want = sorted(tuple(r) for r in expected)
    if [(g[0], g[1], g[2]) for g in got] != [(int(w[0]), int(w[1]), int(w[2])) for w in want]:
        problems.append(f"peaks (case, bin, line): {[(g[0], g[1], g[2]) for g in got]} "
                        f"against {[(int(w[0]), int(w[1]), int(w[2])) for w in want]}")
        return problems
    for g, w in zip(got, want):
        for name, a, b, tol in (("frequency", g[3], w[3], TOL_FREQ), ("contrast", g[4], w[4], TOL_CONTRAST)):
            if not abs(a - b) <= tol * abs(b):
                problems.append(f"case {g[0]} bin {g[1]}: {name} {a!r} against {b!r}")
    return problems


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vectors", required=True)
    p.add_argument("output")
    args = p.parse_args()
    vec = np.load(args.vectors)
    cases, peaks, done = parse(open(args.output).read())
    problems = compare(vec["expected"], len(vec["bins"]), cases, peaks)
    if done is None:
        problems.append("no DONE line: the image did not finish")
    for line in problems:
        print(line)
    print(f"scan decision: {len(cases)} scans, {len(peaks)} peaks, "
          f"{'agree with' if not problems else 'DIFFER from'} the double build")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
