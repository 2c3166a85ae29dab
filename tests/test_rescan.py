"""The re-acquisition scan (csrc/mgw_rescan.c, issue 12): where a mode that left its filter's
band went, found from the raw input the tracker holds, and the swap at once.

Oracles: the simulated structure's own frequency (plants), the scenario's truth file, and for
the C against the numpy reference, the reference's bits."""

import math

import numpy as np
import pytest

from firmware_sim.plants import simulate
from gateway import reference
from gateway.config import STATUS_BITS, TrackerConfig
from gateway.kernel import Tracker, _lib

RETUNED, RETUNING = STATUS_BITS["retuned"], STATUS_BITS["retuning"]
FS, CYCLES, MEMORY = 5000.0, 3.0, 0.25
MAX_TAPS = reference.MAX_TAPS


def _ring(lib, ffi, x):
    ring = ffi.new("mgw_ring *")
    lib.mgw_ring_reset(ring)
    x = np.ascontiguousarray(x, dtype=np.float64)
    assert lib.mgw_ring_append(ring, ffi.cast("const mgw_real *", ffi.from_buffer(x)), len(x)) == 0
    return ring


def _scan(x, fw, target, fmin=10.0, fmax=120.0):
    """The C scan and the reference's over the same raw input, as a tracker at fw would run it."""
    mod = _lib("double")
    ffi, lib = mod.ffi, mod.lib
    decim = TrackerConfig(fs=FS, f0=fw).decimation
    td = decim / FS
    lo = target * reference.RESCAN_BACK if target > fw else target / reference.RESCAN_SPAN
    wanted = int(math.ceil(reference.RESCAN_MEMORIES * MEMORY / td))
    n = lib.mgw_rescan_instants(FS, CYCLES, decim, min(lo, fw), wanted)
    assert n == reference.rescan_instants(FS, CYCLES, decim, min(lo, fw), wanted) >= 3
    scratch = ffi.new("mgw_wavelet *")
    f_c = lib.mgw_rescan(_ring(lib, ffi, x), scratch, FS, CYCLES, decim, wanted, td, fw, target, fmin, fmax)
    ring = np.concatenate([np.zeros(MAX_TAPS), x])[-MAX_TAPS:]
    f_ref = reference.rescan(ring, FS, CYCLES, decim, wanted, td, fw, target, fmin, fmax)
    return f_c, f_ref


@pytest.mark.parametrize("f_mode, fw, target", [(40.0, 28.0, 33.0), (40.0, 28.0, 35.0), (22.0, 32.0, 26.0)])
def test_the_scan_finds_the_mode_beyond_the_pulled_guide(f_mode, fw, target):
    """A stationary mode (2 %, 5 % sensor noise) some 30-45 % from the old centre; the guide,
    pulled towards the old centre, is 12-18 % short of it; the scan lands within 3 %, the
    same bits as the numpy reference."""
    sim = simulate("rig", fs=FS, duration=2.0, seed=3, f0=f_mode)
    f_c, f_ref = _scan(sim.signal, fw, target)
    assert f_c == f_ref
    assert abs(f_c / f_mode - 1) < 0.03, f_c
    assert abs(target / f_mode - 1) > 0.1  # the guide alone would have landed far off


@pytest.mark.parametrize("f_mode, fw, target", [(26.0, 30.0, 36.0), (26.0, 26.0, 21.0), (26.0, 26.0, 31.5)])
def test_a_mode_that_has_not_left_is_reported_at_the_old_centre(f_mode, fw, target):
    """The mode is at or next to the old centre and the guide went off (by chance, as on a
    stationary rig): the power over the scan's range is largest at its end next to the old
    centre, or the old centre's filter sees more than any: the scan returns the old centre,
    which makes the tracker cancel the re-acquisition."""
    sim = simulate("rig", fs=FS, duration=2.0, seed=1, f0=f_mode)
    f_c, f_ref = _scan(sim.signal, fw, target)
    assert f_c == f_ref == fw


def test_a_mode_beyond_the_range_keeps_the_guide():
    """The mode lies beyond the range's far end (70 % beyond the guide): the power rises to
    the far end, above the old centre's; no peak to interpolate, the guide's target is kept
    (the follow-up retunes then go on)."""
    sim = simulate("rig", fs=FS, duration=2.0, seed=1, f0=62.0)
    f_c, f_ref = _scan(sim.signal, 30.0, 36.0)
    assert f_c == f_ref == 36.0


def test_the_scan_agrees_with_the_reference_on_noise():
    """White noise (peaks anywhere or none, refinements accepted or refused): the same bits."""
    rng = np.random.default_rng(5)
    for k in range(6):
        x = rng.standard_normal(MAX_TAPS + 100)
        f_c, f_ref = _scan(x, 30.0, 36.0 if k % 2 else 25.0)
        assert f_c == f_ref


def _recentring(sim, est):
    """Per dwell of rig-jumps: the time from the jump, in memories, from which on the filter
    centre stays within 5 % of the truth to the next jump (inf: never), as the README's table
    counts it (a 3-cycle filter attenuates a mode 5 % off by under 1 %)."""
    t = est["index"] / sim.fs
    truth = sim.truth_freq[est["index"], 0]
    off = np.abs(est["wavelet_freq_hz"] - truth) / truth
    edges = list(sim.meta["jump_times_s"]) + [t[-1] + 1e-9]
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        dwell = np.flatnonzero((t >= a) & (t < b))
        bad = np.flatnonzero(off[dwell] > 0.05)
        start = 0 if not bad.size else bad[-1] + 1
        out.append((t[dwell[start]] - a) / MEMORY if start < dwell.size else np.inf)
    return np.array(out)


def test_a_jump_is_re_acquired_where_the_mode_went_and_swapped_at_once():
    """rig-jumps (30-60 % jumps every 1-2 s), memory 0.25 s, seed 0: with the scan the filter
    is re-centred on the new frequency within two memories of the jump in most dwells (with
    the guide's frequency alone, before the scan, in 39 of 217 dwells over 8 seeds; the
    README's table has today's); re-acquisitions swap at once (a retuned row with no retuning
    row before it), ordinary retunes still collect the new filter's outputs first; the scan
    turned off (the guide's target kept, the outputs collected) re-centres far fewer. Today,
    this seed: 18 of 28 dwells within two memories (6 without the scan), 27 retunes at once
    and 25 ordinary ones."""
    sim = simulate("rig-jumps", duration=40.0, seed=0, schedule_seed=0)
    cfg = TrackerConfig(fs=FS, f0=26.0, memory=MEMORY)
    est = Tracker(cfg).process(sim.signal)
    times = _recentring(sim, est)
    n = len(times)
    assert n >= 20
    assert np.sum(times <= 2.0) >= 0.5 * n, times
    retuned = np.flatnonzero(est["status"] & RETUNED)
    at_once = ~(est["status"][retuned - 1] & RETUNING).astype(bool)
    assert at_once.sum() >= 0.5 * n and (~at_once).sum() >= 1
    ref = reference.ReferenceTracker(cfg)
    ref._start_retune = lambda ring: _guide_only(ref, ring)
    old = _recentring(sim, ref.process(sim.signal))
    assert np.sum(old <= 2.0) < 0.6 * np.sum(times <= 2.0), (np.sum(old <= 2.0), np.sum(times <= 2.0))


def _guide_only(tracker, ring):
    """Before the scan: every retune's filter at the mode's requested target, outputs collected."""
    tracker.filters[1] = reference.wavelet_taps(tracker.config.fs, tracker.mode.fw_pending, tracker.config.cycles)


def test_without_the_scan_the_kernel_and_reference_agree_and_differ_from_with_it():
    """rescan=False (``track --no-rescan``, what the gateway node fed by an accelerator does):
    the re-acquisitions go to the guide's frequency; kernel and reference still give the same
    bits, and the rows are not those with the scan."""
    sim = simulate("rig-jumps", duration=8.0, seed=2, schedule_seed=2)
    cfg = TrackerConfig(fs=FS, f0=26.0, memory=MEMORY, rescan=False)
    a = Tracker(cfg).process(sim.signal)
    b = reference.ReferenceTracker(cfg).process(sim.signal)
    assert a.tobytes() == b.tobytes()
    with_scan = Tracker(TrackerConfig(fs=FS, f0=26.0, memory=MEMORY)).process(sim.signal)
    assert len(with_scan) == len(a) and not np.array_equal(with_scan["wavelet_freq_hz"], a["wavelet_freq_hz"])
    retuned = np.flatnonzero(a["status"] & RETUNED)
    assert retuned.size and np.all(a["status"][retuned - 1] & RETUNING)  # every swap after its outputs


def test_no_rescan_option_reaches_the_configuration():
    import argparse

    from gateway.cli import track

    sub = argparse.ArgumentParser().add_subparsers()
    track.register(sub)
    parser = sub.choices["track"]
    base = ["in.csv", "--fs", "5000", "--mode", "26", "--out", "o.csv"]
    assert track.tracker_configs(parser.parse_args(base), 5000.0)[0].rescan is True
    assert track.tracker_configs(parser.parse_args(base + ["--no-rescan"]), 5000.0)[0].rescan is False


def test_run_offers_no_rescan_and_passes_it_to_the_node():
    """run's node asks the accelerator's scan at a re-acquisition; --no-rescan turns it off."""
    import argparse

    from gateway.cli import run, track

    sub = argparse.ArgumentParser().add_subparsers()
    run.register(sub)
    parser = sub.choices["run"]
    args = ["--bus", "virtual:x", "--mode", "10", "--out", "o.csv"]
    assert track.tracker_configs(parser.parse_args(args), 5000.0)[0].rescan is True
    assert track.tracker_configs(parser.parse_args(args + ["--no-rescan"]), 5000.0)[0].rescan is False


def test_the_scan_reads_only_what_the_ring_holds(monkeypatch):
    """A long memory (the scan would want more instants than the ring holds) and jumps both
    ways: every filter the scan runs, the old centre's included (the longest where the scan
    looks upwards), fits the ring at the instants it uses; the kernel agrees with the
    reference bit for bit (an out-of-range read in either would not)."""
    calls, up = [], []
    original_rescan, original_instants, original_back = reference.rescan, reference.rescan_instants, reference._output_back

    def rescan(ring, fs, cycles, decim, wanted, td, fw, target, fmin, fmax):
        up[:] = [target > fw]
        return original_rescan(ring, fs, cycles, decim, wanted, td, fw, target, fmin, fmax)

    def instants(fs, cycles, decim, lo, wanted):
        n = original_instants(fs, cycles, decim, lo, wanted)
        calls.append((up[0], n))
        return n

    def output_back(taps, ring, back):
        assert back + len(taps) <= len(ring) == MAX_TAPS  # the window lies inside the ring
        return original_back(taps, ring, back)

    monkeypatch.setattr(reference, "rescan", rescan)
    monkeypatch.setattr(reference, "rescan_instants", instants)
    monkeypatch.setattr(reference, "_output_back", output_back)
    sim = simulate("rig-jumps", duration=40.0, seed=4, schedule_seed=4)
    cfg = TrackerConfig(fs=FS, f0=26.0, memory=2.0)
    a = Tracker(cfg).process(sim.signal)
    b = reference.ReferenceTracker(cfg).process(sim.signal)
    assert a.tobytes() == b.tobytes()
    wanted = math.ceil(reference.RESCAN_MEMORIES * cfg.memory * FS / cfg.decimation)
    assert any(up and 0 < n < wanted for up, n in calls), calls  # upwards, limited by the ring
