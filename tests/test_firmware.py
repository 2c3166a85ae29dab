"""The kernel built freestanding for a Cortex-M4F reproduces the host results (issue 4), and
so does the gateway channel (mgw_channel) on recorded frame sequences (issue 10).

firmware/Makefile builds the test images with arm-none-eabi-gcc and newlib, QEMU runs them as
an mps2-an386 board (Cortex-M4 with FPU), and firmware/compare.py compares the printed estimates
with the Python package's float and double builds of csrc/; firmware/compare_channel.py compares
the channel image's rows and frames with the host float build (byte for byte), the host double
build (tolerances) and the Python gateway node (bit for bit). Skipped, with the reason, when the
cross toolchain or QEMU is not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi
qemu-system-arm).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIRMWARE = os.path.join(ROOT, "firmware")
sys.path.insert(0, FIRMWARE)

import compare  # noqa: E402  (firmware/compare.py)
import compare_channel  # noqa: E402  (firmware/compare_channel.py)

APT = "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"


def missing_tools() -> list[str]:
    missing = [tool for tool in ("make", "gcc", "arm-none-eabi-gcc", "qemu-system-arm")
               if shutil.which(tool) is None]
    if "arm-none-eabi-gcc" not in missing:
        # The compiler alone is not enough: the image links newlib-nano (libnewlib-arm-none-eabi).
        found = subprocess.run(["arm-none-eabi-gcc", "-mthumb", "-mcpu=cortex-m4", "-mfloat-abi=hard",
                                "-mfpu=fpv4-sp-d16", "-print-file-name=libc_nano.a"],
                               capture_output=True, text=True).stdout.strip()
        if not os.path.isabs(found):
            missing.append("newlib for arm-none-eabi")
    return missing


MISSING = missing_tools()
pytestmark = pytest.mark.skipif(bool(MISSING), reason=f"needs {', '.join(MISSING)} ({APT})")

OUTPUTS = ("fw.out", "fw_small.out", "fw_refmath.out", "host_refmath.out")
CHANNEL_OUTPUTS = ("fw_channel.out", "fw_channel_refmath.out", "channel_host_refmath.out",
                   "channel_host_double.out")
MONITOR_OUTPUTS = ("fw_monitor.out", "monitor_vectors.npz")
SCAN_OUTPUTS = ("fw_scan.out", "scan_vectors.npz", "fw_acquire.out", "acquire_host_double.out")


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> str:
    """Build every image and run it under QEMU (a non-zero exit status fails the make)."""
    out = str(tmp_path_factory.mktemp("firmware"))
    targets = [os.path.join(out, name) for name in (*OUTPUTS, *CHANNEL_OUTPUTS, *MONITOR_OUTPUTS, *SCAN_OUTPUTS)]
    run = subprocess.run(["make", "-C", FIRMWARE, "-j2", f"BUILD={out}", f"PY={sys.executable}", *targets],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"firmware build or QEMU run failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
    return out


def read(build: str, name: str) -> str:
    with open(os.path.join(build, name)) as f:
        return f.read()


def test_image_runs_every_case_and_retunes(build):
    out = compare.parse(read(build, "fw.out"))
    x, cfgs = compare.load_vectors(os.path.join(build, "vectors.npz"))
    assert out.failed == 0 and not out.errors
    assert out.real_bits == 32  # the float build
    assert out.samples == len(x) and out.checksum == compare.input_checksum(x)
    assert set(out.cases) == set(cfgs)
    for name, case in out.cases.items():
        assert len(case.estimates) == len(x) // case.decimation, name
        assert case.retunes >= 1, f"{name}: the frequency step did not cause a retune"
    assert out.sizes["max_taps"] == 4096 and out.sizes["max_hist"] == 256  # the defaults


def test_firmware_matches_host_float_and_double(build):
    stale = compare.stale_extension()
    assert stale is None, stale
    x, cfgs = compare.load_vectors(os.path.join(build, "vectors.npz"))
    results = compare.check_output("firmware", compare.parse(read(build, "fw.out")), x, cfgs)
    assert {r.reference for r in results} == {"host float", "host double"}
    failures = [f"{r.case} vs {r.reference}: {'; '.join(r.failures)}" for r in results if not r.ok]
    assert not failures, "\n".join(failures)
    for r in results:
        # Same decisions (warm-up, excitation, retunes, the re-acquisition's scan) at the same
        # estimate on both machines, the same filter centres.
        assert r.status_mismatches == 0 and r.max_rel["wavelet_freq_hz"] < 1e-5
        # The 3 s memory cases' estimates within 1e-5 everywhere; the re-acquisition case's
        # 1 s memory has rows whose sigma is 16-19 % of the frequency (compare.OWN_SIGMA)
        assert r.case == "riv-reacquire" or r.max_rel["freq_hz"] < 1e-5
    assert results and any(r.case == "riv-reacquire" for r in results)


def test_the_m4_reacquires_by_the_scan_as_the_host(build):
    """riv-reacquire starts its filter at 13.5 Hz on the 10 Hz rig: the first retune is the
    re-acquisition's scan of the raw input, which puts the filter within 2 % of the mode at
    once (the guide alone, pulled towards 13.5 Hz, lands part of the way); the M4 does it at the
    same estimate and to the same centre as the host float build."""
    out = compare.parse(read(build, "fw.out")).cases["riv-reacquire"].estimates
    x, cfgs = compare.load_vectors(os.path.join(build, "vectors.npz"))
    host = compare.host_estimates(cfgs["riv-reacquire"], x, "float")
    first = int(np.flatnonzero(np.diff(out["wavelet_freq_hz"]) != 0)[0]) + 1
    assert first == int(np.flatnonzero(np.diff(host["wavelet_freq_hz"]) != 0)[0]) + 1
    assert out["index"][first] < 2000  # within the first 2 s (fs = 1 kHz)
    assert abs(out["wavelet_freq_hz"][first] / 10.0 - 1) < 0.02
    assert out["wavelet_freq_hz"][first] == pytest.approx(host["wavelet_freq_hz"][first], rel=1e-5)


def test_firmware_sized_limits_give_the_same_estimates(build):
    small = compare.parse(read(build, "fw_small.out"))
    assert (small.sizes["max_taps"], small.sizes["max_hist"]) == (1024, 128)
    assert small.sizes["tracker"] < compare.parse(read(build, "fw.out")).sizes["tracker"] / 3
    same, detail = compare.identical(read(build, "fw_small.out"), read(build, "fw.out"))
    assert same, detail


def test_bit_exact_with_the_same_libm(build):
    """With expf/cosf/sinf/logf/atan2f made identical (refmath.c), the M4 output is the x86 output."""
    same, detail = compare.identical(read(build, "fw_refmath.out"), read(build, "host_refmath.out"))
    assert same, detail


# ----------------------------------------------------------------------------- the channel
@pytest.fixture(scope="module")
def channel_vectors(build):
    return compare_channel.mcv.load(os.path.join(build, "channel_vectors.npz"))


def channel_output(build, name, vectors, bits):
    out = compare_channel.parse(read(build, name))
    problems = compare_channel.check_run(out, [v[0] for v in vectors], name, bits)
    assert not problems, "\n".join(problems)
    return out


def test_channel_vectors_cover_the_fault_matrix_and_retunes(build, channel_vectors):
    from firmware_sim import fault_matrix as fm

    names = [m["name"] for m, _, _ in channel_vectors]
    assert {f"fault:{c.name}".replace(" ", "_") for c in fm.cells()} <= set(names)
    assert {"retune", "retune-fd", "retune-fd-lost-active", "retune-lost-pending", "retune-lost-history",
            "bus-off"} <= set(names)
    out = channel_output(build, "fw_channel.out", channel_vectors, 32)
    stats = {name: s.stats for name, s in out.seqs.items()}
    assert sum(st["retunes"] for st in stats["retune"].values()) >= 1
    # FD frames: transitions complete, also with a frame of active outputs lost in one
    for name in ("retune-fd", "retune-fd-lost-active"):
        assert sum(st["retunes"] for st in stats[name].values()) >= 2, name
        assert sum(st["transitions_lost"] for st in stats[name].values()) == 0, name
    assert sum(st["gaps"] for st in stats["retune-fd-lost-active"].values()) == 1
    # a re-acquisition without its history: the late swap on the new filter's outputs
    assert sum(st["retunes"] for st in stats["retune-lost-history"].values()) == \
        sum(st["retunes"] for st in stats["retune"].values())
    assert sum(st["transitions_lost"] for st in stats["retune-lost-history"].values()) == 0
    # the lost pending output (one of the re-acquisition's history) is predicted: no loss
    bridged = {name: sum(st["samples_bridged"] for st in stats[name].values()) for name in ("retune", "retune-lost-pending")}
    assert bridged["retune-lost-pending"] >= bridged["retune"] + 1
    assert sum(st["transitions_lost"] for st in stats["retune-lost-pending"].values()) == 0
    assert sum(st["stale_events"] for st in stats["bus-off"].values()) == 2
    assert sum(st["stale_events"] for st in stats["fault:stale_3_s"].values()) >= 1
    assert sum(st["resyncs"] for st in stats["fault:burst_100_(resync)"].values()) >= 1


def test_channel_image_is_byte_identical_to_the_host_float_build(build, channel_vectors):
    """Same math functions on both sides (refmath.c): every row, frame and counter the same."""
    for name in ("fw_channel_refmath.out", "channel_host_refmath.out"):
        channel_output(build, name, channel_vectors, 32)
    same, detail = compare_channel.identical(read(build, "fw_channel_refmath.out"),
                                             read(build, "channel_host_refmath.out"))
    assert same, detail


def test_channel_host_double_build_is_the_python_node_bit_for_bit(build, channel_vectors):
    stale = compare.stale_extension()
    assert stale is None, stale
    out = channel_output(build, "channel_host_double.out", channel_vectors, 64)
    failures = [f"{name}: {problem}" for name, _, problem in compare_channel.compare_python(out, channel_vectors)
                if problem]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("image", ["fw_channel.out", "fw_channel_refmath.out"])
def test_channel_image_matches_the_double_build_within_tolerances(build, channel_vectors, image):
    got = channel_output(build, image, channel_vectors, 32)
    ref = channel_output(build, "channel_host_double.out", channel_vectors, 64)
    failures = [f"{name}: {problem}" for name, _, problem in compare_channel.compare_tolerance(got, ref) if problem]
    assert not failures, "\n".join(failures)


def test_channel_tolerance_still_catches_a_frequency_sigma_off_by_two_percent(build, channel_vectors):
    """The lag's allowance on the frequency's sigma (compare_channel.LAG_SIGMA_PER_HZ) is a
    fraction of a percent of a sigma: a valid row of the clean cell with its sigma 2 % off fails."""
    import copy

    ref = channel_output(build, "channel_host_double.out", channel_vectors, 64)
    got = copy.deepcopy(ref)
    rows = got.seqs["fault:clean"].rows
    k = next(i for i, r in enumerate(rows) if r[-1] & compare_channel.NODE_INVALID_MASK == 0 and i > len(rows) // 2)
    col = 3 + compare_channel.REALS.index("freq_sigma_hz")
    rows[k] = rows[k][:col] + (rows[k][col] * 1.02,) + rows[k][col + 1:]
    problems = {name: problem for name, _, problem in compare_channel.compare_tolerance(got, ref)}
    assert "freq_sigma_hz out of tolerance in 1 rows" in problems.pop("fault:clean")
    assert not any(problems.values()), problems


def test_qemu_counts_the_m4_instructions_of_the_kernel_exactly(build):
    """`make -C firmware icount`: QEMU's own count of every instruction a call of
    mgw_tracker_process (rows riv, ls) or of the pair estimator mgw_pair_process (row pair, on a
    two-mode signal the image synthesises) executes. The oracle is a fixed asm probe of known
    length (26 instructions, one of them in an IT block), which must count exactly on every
    call; the image's estimate counts, per sample and in one block, must agree with each other."""
    run = subprocess.run(["make", "-C", FIRMWARE, f"BUILD={build}", f"PY={sys.executable}", "icount"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"icount failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
    names = ("riv", "ls", "pair")
    rows = {w[0]: w for w in (line.split() for line in run.stdout.splitlines()) if w and w[0] in names}
    assert set(rows) == set(names)
    # the pair has no FIR and no retune: taps, 2 filters and design do not apply
    assert rows["pair"][2] == rows["pair"][6] == rows["pair"][7] == "-"
    for w in rows.values():
        per_sample, block = float(w[3]), float(w[9])
        # a decimated instant costs more than the samples between them, and a block call
        # spreads the per-call overhead over many samples
        assert 0 < float(w[4]) < float(w[5])
        assert 0 < block < per_sample
    assert "probe: 16 calls of 26 instructions counted exactly" in run.stdout


# ----------------------------------------------------------------------------- the flutter monitor
def test_flutter_monitor_on_the_m4_matches_the_double_build(build):
    """csrc/mgw_flutter_monitor.c in the float build on the M4 (main_monitor_fw.c) over a
    flight test's pair estimates: the double build's updates (make_monitor_vectors.py, the
    Python binding) at the same events, within float tolerances (firmware/compare_monitor.py)."""
    import numpy as np

    import compare_monitor  # noqa: E402  (firmware/compare_monitor.py)

    expected = np.load(os.path.join(build, "monitor_vectors.npz"))["expected"]
    got, done = compare_monitor.parse(read(build, "fw_monitor.out"))
    assert done is not None and done[0] == 6 and done[3] == 0  # six test points, nothing refused
    assert len(expected) == 12 and {int(m) for m in expected[:, 1]} == {0, 1}
    assert any(np.isfinite(expected[:, 7]))  # some predictions, to compare
    problems = compare_monitor.compare(expected, got)
    assert not problems, "\n".join(problems)


# ----------------------------------------------------------------------------- the scan decision
def test_scan_decision_on_the_m4_matches_the_double_build(build):
    """csrc/mgw_scan.c in the float build on the M4 (main_scan_fw.c) over the emulated
    accelerator's scans of chain-harmonic and chain and synthetic bins: the double build's peaks
    (make_scan_vectors.py, the Python binding), bin for bin, lines as lines, frequencies and
    contrasts within float tolerances (firmware/compare_scan.py)."""
    import numpy as np

    import compare_scan  # noqa: E402  (firmware/compare_scan.py)

    vec = np.load(os.path.join(build, "scan_vectors.npz"))
    expected = vec["expected"]
    cases, peaks, done = compare_scan.parse(read(build, "fw_scan.out"))
    assert done == len(vec["bins"]) == 15
    # chain-harmonic seed 0: five modes and its two machine lines; chain seed 1: five modes
    assert [int(np.sum((expected[:, 0] == c) & (expected[:, 2] == line))) for c in (0, 1) for line in (0, 1)] == \
        [5, 2, 5, 0]
    problems = compare_scan.compare(expected, len(vec["bins"]), cases, peaks)
    assert not problems, "\n".join(problems)


def test_the_node_acquires_on_the_m4_as_the_host_double_build(build):
    """The gateway node with cfg.acquire (csrc/mgw_scanner.c, csrc/mgw_gateway.c) in the float
    build on the M4 (main_acquire_fw.c) over the two recorded scans and a synthetic one as
    ScanBin frames packed by the Python Encoder (out of order, ten twice, one corrupt): every
    bin taken once, the repeats and the corrupt frame counted, the chain's five modes
    configured each time, with the TuneRequests that carry them, as the host double build
    within a grid step (firmware/compare_scan.py); cycles capped where a TuneRequest ends; the
    pair estimator's two modes from the scan, the same peaks as the host's."""
    import numpy as np

    import compare_scan  # noqa: E402  (firmware/compare_scan.py)

    m4, host = read(build, "fw_acquire.out"), read(build, "acquire_host_double.out")
    bits, counts, modes, _, done, pairs = compare_scan.parse_acquire(m4)
    assert bits == 32 and done == 0
    # (rc, modes, requests, bins, repeats, rejected): 418 bins each, the five modes; then the
    # two close modes near 330 Hz whose cycles a TuneRequest caps
    assert counts == {0: (0, 5, 1, 418, 10, 1), 1: (0, 5, 1, 418, 10, 1), 2: (0, 2, 1, 33, 10, 1)}
    assert all(c > 5.0 for x in (0, 1) for _, c in modes[x][1:3])  # the chain's close pair, narrowed
    # in float 65.535 is above the field's maximum: the cap is the step below, and it is sent
    assert [c for _, c in modes[2]] == [np.float32(65.534)] * 2
    assert [c for _, c in compare_scan.parse_acquire(host)[2][2]] == [65.535, 65.535]
    # the pair from the scan (cfg.pair_from_scan): two of the modes kept, lower first; on the
    # chain its two strongest, 3.5 and 11.2 Hz (the choice itself against numpy:
    # tests/test_gateway_acquire_pair.py), and the close pair's two
    for x, want in ((0, (0, 1)), (1, (0, 1)), (2, (0, 1))):
        f_lo, f_hi, _, _ = pairs[x]
        assert [abs(f - modes[x][m][0]) < 1.5e-4 for f, m in zip((f_lo, f_hi), want)] == [True, True], (x, pairs[x])
    problems, n = compare_scan.compare_acquire(m4, host)
    assert n == 12 and not problems, "\n".join(problems)
