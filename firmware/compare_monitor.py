"""Compare the flutter monitor test image's output (main_monitor_fw.c) with the double build.

    python compare_monitor.py --vectors build/monitor_vectors.npz build/fw_monitor.out

The M4 runs the monitor in float on the same float inputs as the double build
(make_monitor_vectors.py): every update must come at the same event with the same method,
and its numbers agree within float tolerances: times and airspeeds 1e-6, margins and sigmas
1e-5, predicted speeds 1e-4 (relative; measured: below 1e-6); NaN where the double build has none, inf where it has
inf. Levels are equal unless the double build's value is within 1e-3 of the rule's threshold.
Exit 0 when everything agrees.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

TOL = dict(time=1e-6, airspeed=1e-6, margin=1e-5, sigma=1e-5, speed=1e-4, lo=1e-4, hi=1e-4)
FIELDS = ("time", "airspeed", "margin", "sigma", "speed", "lo", "hi")


def _real(text: str, bits: int) -> float:
    raw = np.array([int(text, 16)], dtype=np.uint32 if bits == 32 else np.uint64)
    return float(raw.view(np.float32 if bits == 32 else np.float64)[0])


def parse(text: str):
    bits, updates, done = None, [], None
    for line in text.splitlines():
        w = line.split()
        if not w:
            continue
        if w[0] == "MONITOR":
            bits = int(w[1])
        elif w[0] == "UPDATE":
            updates.append((int(w[1]), int(w[2]), int(w[3]), int(w[4]), *(_real(x, bits) for x in w[5:12])))
        elif w[0] == "DONE":
            done = tuple(int(x) for x in w[1:])
    return updates, done


def borderline(method_margin: float, sigma: float, lo: float, airspeed: float) -> bool:
    """Whether the double build's update lies within 1e-3 of a level threshold."""
    near = lambda a, b: abs(a - b) <= 1e-3 * max(abs(a), abs(b), 1e-300)  # noqa: E731
    if not math.isnan(method_margin) and not math.isnan(sigma) and near(method_margin, 3 * sigma):
        return True
    return not math.isnan(lo) and (near(lo, 1.05 * airspeed) or near(lo, 1.10 * airspeed))


def compare(expected: np.ndarray, got: list) -> list[str]:
    problems = []
    if len(got) != len(expected):
        return [f"{len(got)} updates, the double build {len(expected)}"]
    for k, (e, g) in enumerate(zip(expected, got)):
        event, method, level = int(e[0]), int(e[1]), int(e[2])
        if (g[0], g[1]) != (event, method):
            problems.append(f"update {k}: event {g[0]} method {g[1]}, the double build event {event} method {method}")
            continue
        values = dict(zip(FIELDS, e[3:]))
        for name, want, have in zip(FIELDS, e[3:], g[4:]):
            if math.isnan(want) or math.isinf(want):
                ok = (math.isnan(want) and math.isnan(have)) or want == have
            else:
                ok = math.isfinite(have) and abs(have - want) <= TOL[name] * max(abs(want), 1e-30)
            if not ok:
                problems.append(f"update {k} ({'zw' if method == 0 else 'damping'} at {values['airspeed']:.2f} m/s): "
                                f"{name} {have!r}, the double build {want!r}")
        if g[2] != level and not borderline(values["margin"], values["sigma"], values["lo"], values["airspeed"]):
            problems.append(f"update {k}: level {g[2]}, the double build {level}")
    return problems


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vectors", required=True)
    p.add_argument("output")
    args = p.parse_args()
    expected = np.load(args.vectors)["expected"]
    with open(args.output) as fh:
        got, done = parse(fh.read())
    problems = compare(expected, got) if done is not None else ["the run did not finish (no DONE line)"]
    print(f"flutter monitor on the M4 (float) vs the double build: {len(got)} updates, "
          f"{len(expected)} expected; test points, skipped, late, rejected: {done}")
    if len(got) == len(expected):
        worst = []
        for i, name in enumerate(FIELDS):
            want, have = expected[:, 3 + i], np.array([g[4 + i] for g in got])
            fin = np.isfinite(want) & np.isfinite(have)
            rel = np.abs(have[fin] - want[fin]) / np.maximum(np.abs(want[fin]), 1e-30)
            worst.append(f"{name} {rel.max() if rel.size else 0.0:.1e}")
        print("  largest relative differences: " + ", ".join(worst))
    for line in problems[:20]:
        print("  " + line)
    print("monitor comparison: " + ("PASS" if not problems else f"FAIL ({len(problems)} differences)"))
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
