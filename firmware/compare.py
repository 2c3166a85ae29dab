"""Compare the test output of the firmware image or of the host check with the host kernel.

The output (format in run_vectors.c) carries every estimate as the bit pattern of the real type.
The reference is the Python package's own cffi builds of csrc/ (``gateway.kernel.Tracker``) run
over the same float32 samples (``vectors.npz`` from make_vectors.py):

=======================  =================  =================================================
output                   reference          tolerance
=======================  =================  =================================================
firmware (M4, float)     host float build   FLOAT on every estimate, identical status words
firmware (M4, float)     host double build  FLOAT on the estimates both call valid, same status
host-float (C, float)    host float build   bit-exact (same compiler and libm)
host-double (C, double)  host double build  bit-exact
=======================  =================  =================================================

Why the firmware is not bit-exact with the host float build: newlib and glibc round a few
percent of the arguments of expf, cosf, sinf, logf and atan2f differently (both within one ulp).
Those differences in the filter taps and the forgetting factor are amplified by the recursive
estimator to the level at which float and double differ. ``--identical A B`` checks the
diagnostic pair built with refmath.c (the same math functions on both sides): byte-identical.

Usage: compare.py --vectors build/vectors.npz [KIND OUTPUT ...] [--identical A B]
with KIND one of firmware, host-float, host-double. Prints one table row per case and
comparison; exits 1 when any comparison fails.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass, field

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, os.pardir))  # the project root

from gateway.config import INVALID_MASK, TrackerConfig, describe_status  # noqa: E402
from gateway.estimates import ESTIMATE_DTYPE  # noqa: E402
from gateway.kernel import Tracker  # noqa: E402

FIELDS = ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "wavelet_freq_hz")


@dataclass(frozen=True)
class Tolerance:
    """``|a - b| <= rel * max(|a|, |b|) + abs`` per field, on all rows or on valid ones;
    ``allowances``: plus the row's own allowances (:func:`row_bound`)."""

    rel: dict[str, float]
    abs: dict[str, float] = field(default_factory=dict)
    valid_only: bool = False
    allowances: bool = True

    def bound(self, name: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.rel.get(name, 0.0) * np.maximum(np.abs(a), np.abs(b)) + self.abs.get(name, 0.0)


EXACT = Tolerance(rel={}, allowances=False)
#: Two single-precision results (two float builds, or float against double). Frequencies agree
#: to ~1e-6 relative; the damping ratio, ln|pole| over the frequency, to a few 1e-6 absolute
#: (it crosses zero, so relative differences mean nothing); the one-sigma bounds, from a
#: central-difference Jacobian, to a few 1e-4 relative.
FLOAT = Tolerance(
    rel={"freq_hz": 1e-5, "wavelet_freq_hz": 1e-5, "freq_sigma_hz": 1e-3, "damping_sigma": 2e-3},
    abs={"damping": 1e-5, "damping_sigma": 1e-7},
)
FLOAT_VALID = Tolerance(rel=FLOAT.rel, abs=FLOAT.abs, valid_only=True)

#: Where the estimate lags a drifting mode, the frequency's sigma is set by the lag
#: (mgw_mode.c: MGW_LAG_ONSET |lag| - (MGW_LAG_ONSET - 1) sigma), and the lag is a difference
#: of two frequency estimates (the two guides). Its float error is a frequency's, not a
#: sigma's: the frequency's float tolerance (relative to the frequency) times the onset's slope
#: of 2. Measured over twelve recordings of the channel vectors: at most 8.5e-6 of the
#: frequency (the reorder cell; 2.5e-5 in the rig-ramp ones, under compare_channel.LOOSE's own
#: bound), so 2e-5 covers it with a margin of 2.4; without it a recording failed now and then,
#: as the live fault matrix's frame order varies between runs.
LAG_SIGMA_PER_HZ = 2.0 * FLOAT.rel["freq_hz"]
#: Where a fit is poorly determined (a 1 s memory, the first seconds after a re-acquisition
#: has discounted the statistics) rounding is amplified as much as the noise is: a thousandth
#: of the estimate's own sigma on the frequency and the damping (as tests/hil_common.py allows
#: the loop against the offline tracker). The riv-reacquire case measured 2.1e-5 of the
#: frequency where its sigma was 16-19 % of it, and 1.03e-5 in damping where its sigma was 2.6e-2.
OWN_SIGMA = 1e-3


def row_bound(tol: Tolerance, name: str, got: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``tol``'s bound of ``name`` on rows ``got``, ``ref`` (ESTIMATE_DTYPE), with the lag's
    allowance on the frequency's sigma and OWN_SIGMA on the frequency and the damping."""
    a, b = got[name], ref[name]
    bound = tol.bound(name, a, b)
    if not tol.allowances:
        return bound
    if name == "freq_sigma_hz":
        return bound + LAG_SIGMA_PER_HZ * np.maximum(np.abs(got["freq_hz"]), np.abs(ref["freq_hz"]))
    if name in ("freq_hz", "damping"):
        sigma = "freq_sigma_hz" if name == "freq_hz" else "damping_sigma"
        return bound + OWN_SIGMA * np.maximum(np.abs(got[sigma]), np.abs(ref[sigma]))
    return bound

#: KIND -> (bits of the real type in that output, [(reference precision, tolerance)]).
CHECKS = {
    "firmware": (32, [("float", FLOAT), ("double", FLOAT_VALID)]),
    "host-float": (32, [("float", EXACT)]),
    "host-double": (64, [("double", EXACT)]),
}


@dataclass
class CaseOutput:
    name: str
    decimation: int
    taps: int
    estimates: np.ndarray  # ESTIMATE_DTYPE
    retunes: int = -1


@dataclass
class Output:
    real_bits: int = 0
    sizes: dict[str, int] = field(default_factory=dict)
    samples: int = 0
    checksum: int = 0
    cases: dict[str, CaseOutput] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    failed: int = -1  # DONE line; -1 when the run did not finish


def _real(text: str, bits: int) -> float:
    raw = np.array([int(text, 16)], dtype=np.uint32 if bits == 32 else np.uint64)
    return float(raw.view(np.float32 if bits == 32 else np.float64)[0])


def parse(text: str) -> Output:
    """Read the lines of one test run (see run_vectors.c)."""
    out, rows, current = Output(), [], None
    for line in text.splitlines():
        words = line.split()
        if not words:
            continue
        tag = words[0]
        if tag == "MGW-FW":
            if words[1] != "1":
                raise ValueError(f"unknown output format {words[1]}")
            out.real_bits = int(words[2])
        elif tag == "SIZES":
            keys = ("tracker", "mode", "max_taps", "max_hist")
            out.sizes = dict(zip(keys, map(int, words[1:5])))
        elif tag == "INPUT":
            out.samples, out.checksum = int(words[1]), int(words[2], 16)
        elif tag == "CASE":
            current = CaseOutput(words[1], int(words[2]), int(words[3]), np.zeros(0, ESTIMATE_DTYPE))
            out.cases[current.name] = current
            rows = []
        elif tag == "E":
            index = int(words[1], 16)
            reals = [_real(w, out.real_bits) for w in words[2:7]]
            rows.append((index, *reals, int(words[7], 16)))
        elif tag == "END":
            current.estimates = np.array(rows, dtype=ESTIMATE_DTYPE)
            current.retunes = int(words[3])
        elif tag == "ERROR":
            out.errors.append(" ".join(words[1:]))
        elif tag == "DONE":
            out.failed = int(words[1])
        elif tag == "FAULT":
            out.errors.append(line)
    return out


def input_checksum(x: np.ndarray) -> int:
    """FNV-1a 32 over the little-endian bytes of the float32 samples (as run_vectors.c)."""
    h = 2166136261
    for byte in np.ascontiguousarray(x, dtype="<f4").tobytes():
        h = ((h ^ byte) * 16777619) & 0xFFFFFFFF
    return h


def load_vectors(path: str) -> tuple[np.ndarray, dict[str, TrackerConfig]]:
    data = np.load(path)
    settings = json.loads(str(data["configs"]))
    return data["x"], {name: TrackerConfig(**kw) for name, kw in settings.items()}


_HOST_CACHE: dict[tuple, np.ndarray] = {}


def host_estimates(cfg: TrackerConfig, x: np.ndarray, precision: str) -> np.ndarray:
    """The Python package's kernel build over the float32 samples."""
    key = (cfg, precision, x.tobytes())
    if key not in _HOST_CACHE:
        real = np.float32 if precision == "float" else np.float64
        _HOST_CACHE[key] = Tracker(cfg, precision=precision).process(x.astype(real))
    return _HOST_CACHE[key]


@dataclass
class Comparison:
    case: str
    reference: str
    rows: int
    status_mismatches: int
    max_rel: dict[str, float]
    max_abs: dict[str, float]
    failures: list[str]

    @property
    def ok(self) -> bool:
        return not self.failures


def compare_case(got: np.ndarray, ref: np.ndarray, tol: Tolerance, case: str, reference: str) -> Comparison:
    failures = []
    if len(got) != len(ref) or not np.array_equal(got["index"], ref["index"]):
        failures.append(f"estimate indices differ ({len(got)} vs {len(ref)} estimates)")
        n = min(len(got), len(ref))
        got, ref = got[:n], ref[:n]
    # The UNSTABLE bit is the sign of the damping: where float and double both put it within
    # the damping tolerance of zero, a different sign is rounding, not a different result.
    unstable = 0x0008
    near_zero = (np.minimum(np.abs(got["damping"]), np.abs(ref["damping"]))
                 <= row_bound(tol, "damping", got, ref))
    ignore = np.where(near_zero, unstable, 0).astype(got["status"].dtype)
    mismatch = np.flatnonzero((got["status"] | ignore) != (ref["status"] | ignore))
    if mismatch.size:
        i = mismatch[0]
        failures.append(
            f"{mismatch.size} statuses differ, first at estimate {i}: "
            f"{describe_status(int(got['status'][i]))} vs {describe_status(int(ref['status'][i]))}"
        )
    rows = np.ones(len(got), dtype=bool)
    if tol.valid_only:
        rows = ((got["status"] | ref["status"]) & INVALID_MASK) == 0
    max_rel, max_abs = {}, {}
    for name in FIELDS:
        a, b = got[name][rows], ref[name][rows]
        diff = np.abs(a - b)
        scale = np.maximum(np.abs(a), np.abs(b))
        max_abs[name] = float(diff.max()) if diff.size else 0.0
        rel = np.divide(diff, scale, out=np.zeros_like(diff), where=scale > 0)
        max_rel[name] = float(rel.max()) if rel.size else 0.0
        bad = np.flatnonzero(~(diff <= row_bound(tol, name, got[rows], ref[rows])))
        if bad.size:
            failures.append(f"{name}: {bad.size} rows out of tolerance, max rel {max_rel[name]:.3g}")
    return Comparison(case, reference, int(rows.sum()), int(mismatch.size), max_rel, max_abs, failures)


def check_output(kind: str, out: Output, x: np.ndarray, cfgs: dict[str, TrackerConfig]) -> list[Comparison]:
    """All comparisons of one output; raises ValueError when the run itself is unusable."""
    bits, refs = CHECKS[kind]
    if out.failed != 0 or out.errors:
        raise ValueError(f"{kind}: run failed (DONE {out.failed}, errors: {out.errors})")
    if out.real_bits != bits:
        raise ValueError(f"{kind}: expected {bits}-bit reals, the output has {out.real_bits}")
    if out.samples != len(x) or out.checksum != input_checksum(x):
        raise ValueError(f"{kind}: the run used other input samples than {len(x)} of vectors.npz")
    if set(out.cases) != set(cfgs):
        raise ValueError(f"{kind}: cases {sorted(out.cases)} differ from {sorted(cfgs)}")
    results = []
    for name, cfg in cfgs.items():
        for precision, tol in refs:
            ref = host_estimates(cfg, x, precision)
            results.append(compare_case(out.cases[name].estimates, ref, tol, name, f"host {precision}"))
    return results


def format_table(kind: str, out: Output, results: list[Comparison]) -> str:
    """One row per case and reference: relative differences, damping absolute (it crosses 0)."""
    head = (f"{kind}: {out.real_bits}-bit reals, {out.samples} samples, "
            f"sizeof(mgw_tracker) {out.sizes.get('tracker')} B, sizeof(mgw_mode) {out.sizes.get('mode')} B")
    lines = [head, f"  {'case':<5} {'vs':<12} {'rows':>5} {'retunes':>7} {'st.diff':>7} "
             f"{'freq rel':>9} {'damp abs':>9} {'f_sig rel':>9} {'d_sig rel':>9} {'fw rel':>9}"]
    for r in results:
        case = out.cases[r.case]
        diffs = [r.max_rel["freq_hz"], r.max_abs["damping"], r.max_rel["freq_sigma_hz"],
                 r.max_rel["damping_sigma"], r.max_rel["wavelet_freq_hz"]]
        verdict = "ok" if r.ok else "FAIL: " + "; ".join(r.failures)
        lines.append(f"  {r.case:<5} {r.reference:<12} {r.rows:>5} {case.retunes:>7} "
                     f"{r.status_mismatches:>7} " + " ".join(f"{d:9.2e}" for d in diffs) + f"  {verdict}")
    lines.append("  (maximum differences; rows: estimates compared, st.diff: status words that differ)")
    return "\n".join(lines)


def identical(text_a: str, text_b: str) -> tuple[bool, str]:
    """Whether two runs printed the same lines (SIZES aside: struct padding may differ)."""
    a, b = parse(text_a), parse(text_b)
    if a.failed != 0 or b.failed != 0 or a.errors or b.errors:
        return False, f"a run failed (DONE {a.failed} / {b.failed}, errors {a.errors + b.errors})"
    lines_a = [line for line in text_a.splitlines() if not line.startswith("SIZES")]
    lines_b = [line for line in text_b.splitlines() if not line.startswith("SIZES")]
    for i, (la, lb) in enumerate(zip(lines_a, lines_b)):
        if la != lb:
            return False, f"line {i + 1} differs: {la!r} vs {lb!r}"
    if len(lines_a) != len(lines_b):
        return False, f"{len(lines_a)} vs {len(lines_b)} lines"
    estimates = sum(len(c.estimates) for c in a.cases.values())
    return True, f"{estimates} estimates of {len(a.cases)} cases byte-identical"


def stale_extension() -> str | None:
    """Why the gateway kernel extensions cannot serve as the reference, or None.

    They are compiled from csrc/ when the package is installed; after an edit of csrc/ they
    describe the old kernel until the package is rebuilt.
    """
    from gateway import _mgw_kernel, _mgw_kernel_f32

    csrc = os.path.join(HERE, os.pardir, "csrc")
    sources = [os.path.join(csrc, n) for n in os.listdir(csrc) if n.endswith((".c", ".h"))]
    newest = max(os.path.getmtime(p) for p in sources)
    for mod in (_mgw_kernel, _mgw_kernel_f32):
        if os.path.getmtime(mod.__file__) < newest:
            return (f"{os.path.basename(mod.__file__)} is older than csrc/: rebuild the package "
                    "(pip install -e . or make venv) before comparing with it")
    return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vectors", required=True, help="vectors.npz written by make_vectors.py")
    parser.add_argument("--identical", nargs=2, metavar=("A", "B"), action="append", default=[],
                        help="two outputs that must print the same estimates, bit for bit")
    parser.add_argument("pairs", nargs="*", metavar="KIND OUTPUT")
    args = parser.parse_args(argv)
    if len(args.pairs) % 2 or any(k not in CHECKS for k in args.pairs[::2]):
        parser.error(f"expected KIND OUTPUT pairs, KIND in {', '.join(CHECKS)}")
    x, cfgs = load_vectors(args.vectors)
    ok = True
    if args.pairs:
        stale = stale_extension()
        if stale:
            print(f"FAIL {stale}")
            return 1
    for kind, path in zip(args.pairs[::2], args.pairs[1::2]):
        with open(path) as f:
            out = parse(f.read())
        try:
            results = check_output(kind, out, x, cfgs)
        except ValueError as exc:
            print(f"FAIL {exc}")
            ok = False
            continue
        print(format_table(kind, out, results))
        ok = ok and all(r.ok for r in results)
    for path_a, path_b in args.identical:
        with open(path_a) as fa, open(path_b) as fb:
            same, detail = identical(fa.read(), fb.read())
        print(f"{os.path.basename(path_a)} vs {os.path.basename(path_b)}: "
              + ("identical, " if same else "FAIL: ") + detail)
        ok = ok and same
    print("comparison: " + ("PASS" if ok else "FAIL"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
