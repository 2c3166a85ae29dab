"""Cortex-M4 instructions per input sample of mgw_tracker_process and mgw_pair_process,
counted by QEMU.

Runs the instruction-count image (main_icount.c) on QEMU's mps2-an386 with the TCG plugin
icount_plugin.c. The plugin counts every guest instruction QEMU executes from the first
instruction of ``mgw_tracker_process`` or ``mgw_pair_process`` to its return, callees (libm,
memcpy) included, and nothing of the harness that calls it, for every call: an exact count of
executed instructions, not an estimate, and not cycles (an M4 takes 1 to 14+ cycles per
instruction: loads, branches, VDIV/VSQRT; flash wait states on a real part).

Per case of the test vectors (rig-step, 30 s at 1 kHz, float32) a tracker, and a pair estimator
(row ``pair``, mgw_pair_config_default) on a two-mode signal the image synthesises (30 000
samples at 200 Hz: 5 Hz at 15 % and 9.2 Hz at 1 % damping, white excitation and sensor noise);
each with one call per input sample as an ADC interrupt would make it, and one call with the
whole block. The columns (``-`` where they do not apply: the pair has no filter, no retune):

* ``per sample``   mean over the one-sample calls of the run, warm-up and retunes included;
* ``no est``       mean of the calls that produce no estimate (D - 1 of every D: ring push);
* ``estimate``     mean of the calls at a decimated instant with one filter (FIR + estimator);
* ``2 filters``    the same during a retune, while the old and the new filter both run;
* ``design``       mean of the calls that also designed a new filter (start of a retune);
* ``max``          the largest single call (the worst case an interrupt must fit);
* ``block``        the whole block in one call, per sample (less call overhead per sample).

A probe (a fixed asm sequence of 26 instructions per call, including an IT-block instruction
whose condition fails) is counted the same way first and must come out exact.

Usage: icount_report.py [--qemu qemu-system-arm] [--nm arm-none-eabi-nm] --plugin PLUGIN.so
                        [--out DIR] [--timeout S] IMAGE.elf
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys

QEMU_FLAGS = ["-M", "mps2-an386", "-cpu", "cortex-m4", "-display", "none", "-monitor", "none",
              "-serial", "none"]
MEASURED = "mgw_tracker_process"
PAIR_MEASURED = "mgw_pair_process"
PROBE = "icount_probe"
HARNESS = "icount_feed"
PAIR_HARNESS = "icount_feed_pair"
MARK = "icount_mark"
#: The ICOUNT line's format version (main_icount.c).
FORMAT = 2


def symbols(nm: str, image: str) -> dict[str, tuple[int, int]]:
    """Address (Thumb bit clear) and size of every sized symbol of the image."""
    run = subprocess.run([nm, "-S", "--defined-only", image], check=True, capture_output=True,
                         text=True)
    table = {}
    for line in run.stdout.splitlines():
        words = line.split()
        if len(words) == 4:
            table[words[3]] = (int(words[0], 16) & ~1, int(words[1], 16))
    for name in (MEASURED, PAIR_MEASURED, PROBE, HARNESS, PAIR_HARNESS, MARK):
        if name not in table:
            raise SystemExit(f"icount: no symbol {name} in {image}")
    return table


def run_qemu(args, syms) -> tuple[list[list[int]], list[str]]:
    """The plugin's counts, grouped by the image's separators, and the image's output lines."""
    os.makedirs(args.out, exist_ok=True)
    base = os.path.join(args.out, os.path.splitext(os.path.basename(args.image))[0])
    fw_out, counts_out = base + ".out", base + ".counts"
    plugin = ",".join([
        f"file={os.path.abspath(args.plugin)}",
        *(f"entry={syms[name][0]:#x}" for name in (MEASURED, PAIR_MEASURED, PROBE)),
        *(f"harness={syms[name][0]:#x}:{syms[name][0] + syms[name][1]:#x}"
          for name in (HARNESS, PAIR_HARNESS)),
        f"mark={syms[MARK][0]:#x}",
        f"out={os.path.abspath(counts_out)}",
    ])
    cmd = [args.qemu, *QEMU_FLAGS, "-chardev", f"file,id=semihost,path={fw_out}",
           "-semihosting-config", "enable=on,target=native,chardev=semihost",
           "-plugin", plugin, "-kernel", args.image]
    run = subprocess.run(cmd, timeout=args.timeout, capture_output=True, text=True)
    lines = []
    if os.path.exists(fw_out):
        with open(fw_out) as f:
            lines = f.read().splitlines()
    if run.returncode != 0:
        sys.stderr.write(run.stderr + "".join(f"{line}\n" for line in lines))
        raise SystemExit(f"icount: QEMU exited with {run.returncode}")
    groups, current, ended = [], [], False
    with open(counts_out) as f:
        for line in f:
            word = line.split()[0]
            if word == "mark":
                groups.append(current)
                current = []
            elif word == "end":
                ended = True
            elif word == "open":
                raise SystemExit(f"icount: a call did not return to {HARNESS} or {PAIR_HARNESS}")
            else:
                current.append(int(word))
    if not ended or current:
        raise SystemExit(f"icount: {counts_out} is incomplete")
    return groups, lines


def real(word: str, bits: int) -> float:
    """A real printed as the bit pattern of mgw_real (report.h)."""
    return struct.unpack(">f" if bits == 32 else ">d", int(word, 16).to_bytes(bits // 8, "big"))[0]


def parse(lines: list[str]) -> tuple[dict, list[dict]]:
    """The probe and the cases, in the order of the image's groups of calls."""
    probe, cases, bits = {}, [], 0
    for line in lines:
        w = line.split()
        if not w:
            continue
        if w[0] == "ICOUNT":
            if int(w[1]) != FORMAT:
                raise SystemExit(f"icount: image output format {w[1]}, expected {FORMAT}")
            bits = int(w[2])
        elif w[0] == "PROBE":
            probe = dict(calls=int(w[1]), insns=int(w[2]))
        elif w[0] == "CASE":
            # taps "-": the pair estimator, which has no filter
            cases.append(dict(name=w[1], function=w[2], d=int(w[3]),
                              taps=None if w[4] == "-" else int(w[4]), design=[], swap=[]))
        elif w[0] == "SIGNAL":
            v = [real(x, bits) for x in w[3:8]]
            cases[-1].update(signal_samples=int(w[2]), fs=v[0], truth=[(v[1], v[2]), (v[3], v[4])])
        elif w[0] == "FIT":
            v = [real(x, bits) for x in w[2:6]]
            cases[-1].update(fit=[(v[0], v[1]), (v[2], v[3])], fit_status=[int(w[6]), int(w[7])])
        elif w[0] == "SAMPLES":
            cases[-1].update(calls=int(w[2]), estimates=int(w[3]), retunes=int(w[4]),
                             unexpected=int(w[5]))
        elif w[0] in ("DESIGN", "SWAP"):
            cases[-1][w[0].lower()].append(int(w[2]))
        elif w[0] == "BLOCK":
            cases[-1].update(samples=int(w[2]), block_estimates=int(w[3]))
        elif w[0] == "ERROR":
            raise SystemExit(f"icount: the image reported {line}")
    return probe, cases


def mean(values: list[int]) -> float:
    return sum(values) / len(values) if values else float("nan")


def classify(c: dict, counts: list[int]) -> dict[str, list[int]]:
    """Counts of the one-sample calls by what the call did."""
    d = c["d"]
    design = set(c["design"])
    if any((i + 1) % d for i in c["design"] + c["swap"]):
        raise SystemExit(f"icount: {c['name']}: a retune event outside a decimated instant")
    # Both filters run at the instants after a design call up to and including its swap.
    dual = set()
    for start in c["design"]:
        stop = min([s for s in c["swap"] if s > start], default=len(counts) - 1)
        dual.update(range(start + 1, stop + 1))
    out = {"none": [], "estimate": [], "dual": [], "design": []}
    for i, n in enumerate(counts):
        if (i + 1) % d:
            out["none"].append(n)
        elif i in design:
            out["design"].append(n)
        elif i in dual:
            out["dual"].append(n)
        else:
            out["estimate"].append(n)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--qemu", default="qemu-system-arm")
    parser.add_argument("--nm", default="arm-none-eabi-nm")
    parser.add_argument("--plugin", required=True, help="icount_plugin.c built as a shared object")
    parser.add_argument("--out", default=".", help="directory for the image output and the counts")
    parser.add_argument("--timeout", type=float, default=120.0)
    parser.add_argument("image")
    args = parser.parse_args(argv)

    groups, lines = run_qemu(args, symbols(args.nm, args.image))
    probe, cases = parse(lines)
    if len(groups) != 1 + 2 * len(cases) or not probe:
        raise SystemExit(f"icount: {len(groups)} groups of calls for {len(cases)} cases")
    if groups[0] != [probe["insns"]] * probe["calls"]:
        raise SystemExit(f"icount: probe counted {groups[0]}, expected {probe['insns']} per call")

    def fmt(v: float, width: int) -> str:
        return f"{v:>{width}.1f}" if v == v else f"{'-':>{width}}"

    functions = " and ".join(dict.fromkeys(c["function"] for c in cases)) or MEASURED
    print(f"Cortex-M4 instructions executed per call of {functions} (QEMU TCG plugin, exact)")
    print(f"  {'case':<5} {'D':>3} {'taps':>5} {'per sample':>10} {'no est':>7} {'estimate':>8} "
          f"{'2 filters':>9} {'design':>7} {'max':>6} {'block':>7}")
    failed = 0
    for k, c in enumerate(cases):
        per_sample, block = groups[1 + 2 * k], groups[2 + 2 * k]
        if (len(per_sample) != c["calls"] or c["calls"] != c["samples"] or len(block) != 1
                or c["unexpected"] or c["estimates"] != c["block_estimates"]):
            print(f"  {c['name']}: inconsistent run: {len(per_sample)} counts for {c['calls']} "
                  f"calls, {c['unexpected']} unexpected, estimates {c['estimates']} (per sample) / "
                  f"{c['block_estimates']} (block)")
            failed += 1
            continue
        cls = classify(c, per_sample)
        taps = "-" if c["taps"] is None else c["taps"]
        print(f"  {c['name']:<5} {c['d']:>3} {taps:>5} {fmt(mean(per_sample), 10)} "
              f"{fmt(mean(cls['none']), 7)} {fmt(mean(cls['estimate']), 8)} "
              f"{fmt(mean(cls['dual']), 9)} {fmt(mean(cls['design']), 7)} {max(per_sample):>6} "
              f"{fmt(block[0] / c['samples'], 7)}")
    n = sorted({c["samples"] for c in cases if "samples" in c})
    n = " or ".join(str(v) for v in n) or "0"
    print(f"  per sample: mean of the {n} one-sample calls; no est, estimate, 2 filters, design:"
          f" mean per call of that kind;\n  max: the largest call; block: one call of {n} samples,"
          f" per sample")
    def modes(m: list[tuple[float, float]]) -> str:
        return ", ".join(f"{f:.3f} Hz {100 * z:.2f} %" for f, z in m)

    for c in cases:
        if "truth" in c and "fit" in c:
            print(f"  {c['name']}: {c['function']} at fs {c['fs']:g} Hz, D {c['d']}; the signal's"
                  f" modes {modes(c['truth'])};\n  its last estimate of the block {modes(c['fit'])}"
                  f" (status {c['fit_status'][0]:#x}, {c['fit_status'][1]:#x})")
    print(f"  probe: {probe['calls']} calls of {probe['insns']} instructions counted exactly;"
          f" harness (argument set-up, call, loop) not counted")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
