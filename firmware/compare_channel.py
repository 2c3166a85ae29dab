"""Compare the gateway-channel outputs (run_channel.c) of the M4 image, the host builds and the
Python gateway node over the recorded frame sequences (make_channel_vectors.py).

=============================  =======================  =========================================
comparison                     option                   rule
=============================  =======================  =========================================
M4 float (refmath) vs host     ``--identical A B``      every line byte for byte (SIZES aside:
float (refmath)                                         struct padding differs): rows, frames,
                                                        counters
host double vs Python node     ``--python OUT``         bit for bit: every row (time, mode, the
(gateway.node.GatewayNode)                              five reals, status), every frame sent
                                                        (ID and data, in order), the channels'
                                                        counters and E2E totals, the node's
                                                        wrong-CRC counts
M4 float (newlib or refmath)   ``--tolerance A REF``    see below
vs host double
=============================  =======================  =========================================

Float against double (``--tolerance``), per sequence and mode. The channel's decisions depend
on the estimates (a retune starts when the frequency leaves the filter's tolerance band, the
TuneRequest carries the rounded frequency, transitions end on the estimator's counts), so
float and double may take a decision at different instants, and from there on the two runs
differ in rows, frames and counters; the recorded TuneAcks answer the double node's requests.
So:

* the counters that only the received frames decide must be equal: frames, rejected frames,
  gaps, samples bridged, late samples, resyncs, stale events, the E2E totals and the node's
  wrong-CRC counts;
* the rows are compared as a sequence of (index, time_index, status) up to the first row where
  they differ (the divergence point, ``div``; the UNSTABLE bit is ignored where both dampings
  are within the damping tolerance of zero, as compare.py does); before it, the reals of the
  rows both call valid are within tolerance: compare.FLOAT_VALID (the kernel comparison's) for
  the fault-matrix cells, ``LOOSE`` for the rig-ramp sequences (see there), the frequency's
  sigma in both with ``LAG_SIGMA_PER_HZ`` of the frequency on top (see there);
* the frames sent before the divergence point are the same sequence of IDs, with the same
  VALID and RETUNING bits in each ModalResultB Status byte (the TuneRequests' frequency, the
  estimate on the 1e-4 Hz grid, and the values in the ModalResult frames are float results);
* a sequence without a retune decision (no TuneRequest or RescanRequest in either run) must
  not diverge.
The table reports, per sequence, the rows and frames compared and where the runs diverged.

Usage: compare_channel.py --vectors build/channel_vectors.npz [--identical A B]...
       [--python DOUBLE_OUT] [--tolerance FLOAT_OUT DOUBLE_OUT]...
Exits 1 when any comparison fails.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass, field

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, os.pardir))  # the project root
sys.path.insert(0, HERE)

import compare  # noqa: E402  (the kernel comparison: tolerances, the stale-extension check)
import make_channel_vectors as mcv  # noqa: E402
from gateway.channel import E2E_FIELDS, STAT_FIELDS  # noqa: E402
from gateway.config import NODE_INVALID_MASK  # noqa: E402
from gateway.protocol import message_specs  # noqa: E402

#: Counters that depend only on the received frames (not on the estimates).
INPUT_STATS = ("frames", "rejected_frames", "samples_bridged", "gaps", "late_samples", "resyncs",
               "stale_events")
REALS = ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "wavelet_freq_hz")
TUNE_REQUEST = message_specs()["TuneRequest"].message.frame_id
MODAL_RESULT_B = message_specs()["ModalResultB"].message.frame_id
UNSTABLE = 0x0008
#: ModalResultB Status bits that follow from the status word (VALID, RETUNING); the CLAMPED
#: bits follow from the values at the field limits (a damping just below zero is clamped in
#: one build, not in the other) and are not compared.
RESULT_DECISION_BITS = 0x03
#: The fault-matrix cells: one mode tracked in its band, as in the kernel comparison.
STRICT = compare.FLOAT_VALID
#: The rig-ramp sequences: mode 1's filter starts at 25 Hz and follows the 10 Hz mode from
#: out of its band (badly conditioned: float and double differ by up to 7e-5 in frequency,
#: 1.2e-2 relative in its sigma), and after a retune the two runs' filters may sit one
#: 1e-4 Hz step of the TuneRequest apart. About 3x the largest differences measured.
LOOSE = compare.Tolerance(
    rel={"freq_hz": 2e-4, "wavelet_freq_hz": 1e-6, "freq_sigma_hz": 5e-2, "damping_sigma": 1e-2},
    abs={"damping": 5e-4, "damping_sigma": 1e-6, "wavelet_freq_hz": 1.5e-4}, valid_only=True)


#: The lag's allowance on the frequency's sigma (compare.LAG_SIGMA_PER_HZ: the reasons there).
LAG_SIGMA_PER_HZ = compare.LAG_SIGMA_PER_HZ


def sigma_bound(tol: compare.Tolerance, field: str, x: np.ndarray, y: np.ndarray,
                fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
    """``tol``'s bound of ``field``, with the lag's allowance on the frequency's sigma
    (``fx``, ``fy``: the rows' frequencies)."""
    bound = tol.bound(field, x, y)
    if field == "freq_sigma_hz":
        bound = bound + LAG_SIGMA_PER_HZ * np.maximum(np.abs(fx), np.abs(fy))
    return bound


def tolerance_for(name: str) -> compare.Tolerance:
    return STRICT if name.startswith("fault:") else LOOSE


@dataclass
class Seq:
    name: str
    modes: int
    events: int
    checksum: int
    rows: list = field(default_factory=list)  # (mode, index, time_index, 5 reals, status)
    frames: list = field(default_factory=list)  # (mode, can_id, bytes, rows before it)
    stats: dict = field(default_factory=dict)  # mode -> {name: value}
    e2e: dict = field(default_factory=dict)
    node: tuple = ()
    done: bool = False


@dataclass
class Output:
    real_bits: int = 0
    sizes: list = field(default_factory=list)
    seqs: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)
    failed: int = -1


def parse(text: str) -> Output:
    out, seq = Output(), None
    for line in text.splitlines():
        w = line.split()
        if not w:
            continue
        tag = w[0]
        if tag == "R":
            reals = [compare._real(x, out.real_bits) for x in w[4:9]]
            seq.rows.append((int(w[1]), _signed(int(w[2], 16)), _signed(int(w[3], 16)), *reals, int(w[9], 16)))
        elif tag == "F":
            seq.frames.append((int(w[1]), int(w[2], 16), bytes.fromhex(w[4]) if len(w) > 4 else b"",
                               len(seq.rows)))
        elif tag == "MGW-CH":
            if w[1] != "1":
                raise ValueError(f"unknown output format {w[1]}")
            out.real_bits = int(w[2])
        elif tag == "SIZES":
            out.sizes = [int(x) for x in w[1:]]
        elif tag == "SEQ":
            seq = Seq(w[1], int(w[2]), int(w[3]), int(w[4], 16))
            out.seqs[seq.name] = seq
        elif tag == "ST":
            seq.stats[int(w[1])] = dict(zip(STAT_FIELDS, map(int, w[2:])))
        elif tag == "E2E":
            seq.e2e[int(w[1])] = dict(zip(E2E_FIELDS, map(int, w[2:])))
        elif tag == "NODE":
            seq.node = tuple(map(int, w[1:]))
        elif tag == "END":
            seq.done = True
        elif tag == "ERROR":
            out.errors.append(" ".join(w[1:]))
        elif tag == "DONE":
            out.failed = int(w[1])
        elif tag == "FAULT":
            out.errors.append(line)
    return out


def _signed(v: int) -> int:
    return v - (1 << 64) if v >= 1 << 63 else v


def check_run(out: Output, meta: list, label: str, bits: int | None = None) -> list[str]:
    """Whether the run finished and replayed exactly the recorded sequences."""
    problems = []
    if out.failed != 0 or out.errors:
        problems.append(f"{label}: run failed (DONE {out.failed}, errors {out.errors})")
    if bits is not None and out.real_bits != bits:
        problems.append(f"{label}: expected {bits}-bit reals, got {out.real_bits}")
    names = [m["name"] for m in meta]
    if list(out.seqs) != names:
        problems.append(f"{label}: sequences {list(out.seqs)} differ from the vectors' {names}")
    for m in meta:
        s = out.seqs.get(m["name"])
        if s is None:
            continue
        if s.events != m["events"] or s.checksum != m["checksum"] or not s.done:
            problems.append(f"{label}: {m['name']}: other events than channel_vectors.npz "
                            f"({s.events} events, checksum {s.checksum:08x}, want {m['checksum']:08x})")
    return problems


# ----------------------------------------------------------------------------- identical
def identical(text_a: str, text_b: str) -> tuple[bool, str]:
    a, b = parse(text_a), parse(text_b)
    if a.failed != 0 or b.failed != 0 or a.errors or b.errors:
        return False, f"a run failed (DONE {a.failed} / {b.failed}, errors {a.errors + b.errors})"
    lines_a = [x for x in text_a.splitlines() if not x.startswith("SIZES")]
    lines_b = [x for x in text_b.splitlines() if not x.startswith("SIZES")]
    for i, (la, lb) in enumerate(zip(lines_a, lines_b)):
        if la != lb:
            return False, f"line {i + 1} differs: {la!r} vs {lb!r}"
    if len(lines_a) != len(lines_b):
        return False, f"{len(lines_a)} vs {len(lines_b)} lines"
    rows = sum(len(s.rows) for s in a.seqs.values())
    frames = sum(len(s.frames) for s in a.seqs.values())
    return True, f"{len(a.seqs)} sequences, {rows} rows and {frames} frames byte-identical"


# ----------------------------------------------------------------------------- Python node
def python_node(configs, inputs):
    node, sent = mcv.replay(configs, inputs)
    return node, [(m.arbitration_id, bytes(m.data)) for m in sent]


def compare_python(out: Output, vectors) -> list[tuple[str, str]]:
    """(sequence, problem or '') per sequence: the host double build against the Python node."""
    results = []
    for meta, configs, inputs in vectors:
        s = out.seqs[meta["name"]]
        node, sent = python_node(configs, inputs)
        ref = node.rows()
        problems = []
        fs = configs[0].fs
        got = np.array([(r[2] / fs, r[0], *r[3:8], r[8]) for r in s.rows], dtype=ref.dtype)
        if len(got) != len(ref):
            problems.append(f"{len(got)} rows vs the node's {len(ref)}")
        n = min(len(got), len(ref))
        for col in ref.dtype.names:
            a, b = got[col][:n], ref[col][:n]
            if a.dtype.kind == "f":
                a, b = a.view(np.uint64), b.view(np.uint64)
            bad = np.flatnonzero(a != b)
            if bad.size:
                problems.append(f"{col}: {bad.size} rows differ, first at row {bad[0]}")
        frames = [(f[1], f[2]) for f in s.frames]
        if frames != sent:
            k = next((i for i, (x, y) in enumerate(zip(frames, sent)) if x != y), min(len(frames), len(sent)))
            problems.append(f"frames differ from frame {k} ({len(frames)} vs the node's {len(sent)})")
        for m, ch in enumerate(node.channels):
            if s.stats.get(m) != ch.stats():
                problems.append(f"mode {m}: counters {s.stats.get(m)} vs the node's {ch.stats()}")
            node_e2e = vars(ch.e2e())
            if s.e2e.get(m) != node_e2e:
                problems.append(f"mode {m}: E2E {s.e2e.get(m)} vs the node's {node_e2e}")
        crc = (int(node.gw.crc_fd.counters.wrong_crc), int(node.gw.crc_ack.counters.wrong_crc))
        if s.node != crc:
            problems.append(f"node wrong-CRC counts {s.node} vs {crc}")
        results.append((meta["name"], f"{len(ref)} rows, {len(sent)} frames", "; ".join(problems)))
    return results


# ----------------------------------------------------------------------------- tolerance
def _rows_array(rows):
    dt = [("mode", "i4"), ("index", "i8"), ("time_index", "i8")] + [(n, "f8") for n in REALS] + [("status", "u4")]
    return np.array(rows, dtype=dt) if rows else np.zeros(0, dt)


_DB = []


def _result_status(data: bytes) -> int:
    """The Status signal of a ModalResultB frame (the DBC's layout, through cantools)."""
    if not _DB:
        from gateway.protocol.codec import load_database

        _DB.append(load_database())
    return int(_DB[0].decode_message(MODAL_RESULT_B, data, decode_choices=False)["Status"])


def compare_tolerance(a: Output, ref: Output) -> list[tuple[str, str, str]]:
    """(sequence, detail, problem or '') per sequence and mode: float against double."""
    results = []
    for name, sa in a.seqs.items():
        tol = tolerance_for(name)
        sr = ref.seqs[name]
        problems, details = [], []
        for m in range(sa.modes):
            sta, str_ = sa.stats.get(m, {}), sr.stats.get(m, {})
            for k in INPUT_STATS:
                if sta.get(k) != str_.get(k):
                    problems.append(f"mode {m}: {k} {sta.get(k)} vs {str_.get(k)}")
            if sa.e2e.get(m) != sr.e2e.get(m):
                problems.append(f"mode {m}: E2E {sa.e2e.get(m)} vs {sr.e2e.get(m)}")
            ra = _rows_array([r for r in sa.rows if r[0] == m])
            rr = _rows_array([r for r in sr.rows if r[0] == m])
            n = min(len(ra), len(rr))
            near_zero = (np.minimum(np.abs(ra["damping"][:n]), np.abs(rr["damping"][:n]))
                         <= tol.bound("damping", ra["damping"][:n], rr["damping"][:n]))
            ignore = np.where(near_zero, UNSTABLE, 0).astype(np.uint32)
            same = ((ra["index"][:n] == rr["index"][:n]) & (ra["time_index"][:n] == rr["time_index"][:n])
                    & ((ra["status"][:n] | ignore) == (rr["status"][:n] | ignore)))
            div = int(np.argmin(same)) if not same.all() else n
            diverged = div < max(len(ra), len(rr))
            decided = sum(st.get(k, 0) for st in (sta, str_) for k in ("tune_requests", "rescan_requests")) > 0
            if diverged and not decided:
                problems.append(f"mode {m}: rows differ from row {div} without a retune decision")
            ga, gr = ra[:div], rr[:div]
            valid = ((ga["status"] | gr["status"]) & NODE_INVALID_MASK) == 0
            worst = {}
            for f in REALS:
                x, y = ga[f][valid], gr[f][valid]
                diff = np.abs(x - y)
                bound = sigma_bound(tol, f, x, y, ga["freq_hz"][valid], gr["freq_hz"][valid])
                bad = np.flatnonzero(~(diff <= bound))
                scale = np.maximum(np.abs(x), np.abs(y))
                rel = np.divide(diff, scale, out=np.zeros_like(diff), where=scale > 0)
                worst[f] = float(rel.max()) if rel.size else 0.0
                if bad.size:
                    problems.append(f"mode {m}: {f} out of tolerance in {bad.size} rows before row {div}")
            # the frames sent before the divergence: same IDs, same ModalResultB Status byte
            fa = [f for f in sa.frames if f[0] == m]
            fr = [f for f in sr.frames if f[0] == m]
            row_pos_a = [k for k, r in enumerate(sa.rows) if r[0] == m]
            limit_a = row_pos_a[div] if div < len(row_pos_a) else len(sa.rows) + 1
            row_pos_r = [k for k, r in enumerate(sr.rows) if r[0] == m]
            limit_r = row_pos_r[div] if div < len(row_pos_r) else len(sr.rows) + 1
            fa = [f for f in fa if f[3] <= limit_a]
            fr = [f for f in fr if f[3] <= limit_r]
            k = min(len(fa), len(fr))
            ids_a, ids_r = [f[1] for f in fa[:k]], [f[1] for f in fr[:k]]
            if ids_a != ids_r:
                j = next(i for i, (x, y) in enumerate(zip(ids_a, ids_r)) if x != y)
                problems.append(f"mode {m}: frame IDs differ at frame {j} before the divergence")
            else:
                st = [j for j, (x, y) in enumerate(zip(fa[:k], fr[:k]))
                      if x[1] == MODAL_RESULT_B
                      and (_result_status(x[2]) ^ _result_status(y[2])) & RESULT_DECISION_BITS]
                if st:
                    problems.append(f"mode {m}: {len(st)} ModalResultB Status bytes differ, first at frame {st[0]}")
            details.append(f"m{m} {div}/{len(rr)} rows {k} frames, freq rel {worst['freq_hz']:.1e}"
                           + (" (diverged)" if diverged else ""))
        results.append((name, "; ".join(details), "; ".join(problems)))
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vectors", required=True, help="channel_vectors.npz (make_channel_vectors.py)")
    parser.add_argument("--identical", nargs=2, action="append", default=[], metavar=("A", "B"))
    parser.add_argument("--python", help="host double output: must equal the Python node bit for bit")
    parser.add_argument("--tolerance", nargs=2, action="append", default=[], metavar=("FLOAT", "DOUBLE"))
    args = parser.parse_args(argv)
    vectors = mcv.load(args.vectors)
    meta = [v[0] for v in vectors]
    ok = True
    texts = {}

    def load(path, bits=None):
        if path not in texts:
            with open(path) as f:
                texts[path] = f.read()
        out = parse(texts[path])
        problems = check_run(out, meta, os.path.basename(path), bits)
        for p in problems:
            print(f"FAIL {p}")
        return out, not problems

    for pa, pb in args.identical:
        _, ok_a = load(pa, 32)
        _, ok_b = load(pb, 32)
        same, detail = identical(texts[pa], texts[pb])
        print(f"{os.path.basename(pa)} vs {os.path.basename(pb)}: " + ("identical, " if same else "FAIL: ") + detail)
        ok = ok and ok_a and ok_b and same
    if args.python:
        stale = compare.stale_extension()
        if stale:
            print(f"FAIL {stale}")
            return 1
        out, good = load(args.python, 64)
        ok = ok and good
        if good:
            print(f"{os.path.basename(args.python)} vs the Python gateway node (bit for bit):")
            for name, detail, problem in compare_python(out, vectors):
                print(f"  {name:<28} {detail:<28} " + (f"FAIL: {problem}" if problem else "ok"))
                ok = ok and not problem
    for pa, pr in args.tolerance:
        a, ok_a = load(pa, 32)
        r, ok_r = load(pr, 64)
        ok = ok and ok_a and ok_r
        if ok_a and ok_r:
            print(f"{os.path.basename(pa)} vs {os.path.basename(pr)} (float vs double, tolerances "
                  "until the first differing decision):")
            for name, detail, problem in compare_tolerance(a, r):
                print(f"  {name:<28} {detail}  " + (f"FAIL: {problem}" if problem else "ok"))
                ok = ok and not problem
    print("channel comparison: " + ("PASS" if ok else "FAIL"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
