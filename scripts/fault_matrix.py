#!/usr/bin/env python3
"""Run the fault-injection matrix of the HIL loop and print it as a markdown table.

    .venv/bin/python scripts/fault_matrix.py [--seed N] [--fd] [CELL ...]

Cells and criteria: firmware_sim/fault_matrix.py (tests/test_faults.py asserts them).
Exits 1 if a cell fails. About 40 s for the whole matrix.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from firmware_sim import fault_matrix as fm  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cells", nargs="*", help="cell names (default: all)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fd", action="store_true",
                   help="the accelerator sends FilteredSampleFD frames (13 outputs each); the faults hit those")
    args = p.parse_args()
    cells = [c for c in fm.cells() if not args.cells or c.name in args.cells]
    if not cells:
        p.error(f"no such cell; choose from: {', '.join(c.name for c in fm.cells())}")
    results = []
    for cell in cells:
        print(f"running {cell.name} ...", file=sys.stderr, flush=True)
        results.append(fm.run_cell(cell, seed=args.seed, fd=args.fd))
    frames = "FilteredSampleFD frames" if args.fd else "FilteredSample frames"
    print(f"Rig {fm.SCENARIO}: 10 Hz, 2 %; {frames}; memory {fm.MEMORY:g} s; faults from {fm.FAULT_START:g} to "
          f"{fm.FAULT_END:g} s of stream time; tolerance {100 * fm.FREQ_TOL:g} % / "
          f"{100 * fm.DAMPING_TOL:g} pp vs the clean run from {fm.FAULT_END + fm.RECOVERY_MEMORIES * fm.MEMORY:g} s.\n")
    print(fm.markdown(results))
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
