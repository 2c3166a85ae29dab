"""The C kernel (double build) and the numpy reference agree to 1e-9 relative on the same input.

Settings and lengths are chosen to exercise warm-up, every decimation phase (blocks of 1, 7,
13 and odd lengths), retunes (stepped natural frequency), both estimators, no adaptation, and
the degenerate paths (zero, constant, sinusoid, non-finite and huge input).
"""

import numpy as np
import pytest

from gateway.config import TrackerConfig, describe_status
from gateway.kernel import Tracker
from gateway.reference import ReferenceTracker

from conftest import mode_response, stepped_response

FIELDS = ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "wavelet_freq_hz")
BLOCKS = (1, 7, 13, 777, 4096)


def run_blocks(tracker, x):
    out, i, k = [], 0, 0
    while i < len(x):
        n = BLOCKS[k % len(BLOCKS)]
        out.append(tracker.process(x[i : i + n]))
        i += n
        k += 1
    return np.concatenate(out)


def assert_agree(a, b):
    assert len(a) == len(b) and len(a) > 0
    np.testing.assert_array_equal(a["index"], b["index"])
    mismatch = np.flatnonzero(a["status"] != b["status"])
    assert mismatch.size == 0, (
        f"status differs at {mismatch[:5]}: {[describe_status(int(a['status'][i])) for i in mismatch[:3]]}"
        f" vs {[describe_status(int(b['status'][i])) for i in mismatch[:3]]}"
    )
    for name in FIELDS:
        x, y = a[name], b[name]
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(y)), name
        # Relative, with an absolute floor for damping ratios that cross zero (ln |p| -> 0).
        tol = 1e-9 * np.maximum(np.abs(x), np.abs(y)) + (1e-12 if name.startswith("damping") else 0.0)
        bad = np.flatnonzero(np.abs(x - y) > tol)
        assert bad.size == 0, f"{name} differs at {bad[:5]}: {x[bad[:3]]} vs {y[bad[:3]]}"


CASES = {
    "riv-adapt": dict(f0=10.5, memory=3.0),
    "ls-adapt": dict(f0=10.5, memory=3.0, estimator="ls"),
    "riv-fixed": dict(f0=10.5, memory=5.0, adapt=False),
    "riv-narrow": dict(f0=11.0, memory=2.0, cycles=5.0, samples_per_period=4.0, tolerance=0.05),
    "riv-wide-fast": dict(f0=9.0, memory=1.0, cycles=2.0, samples_per_period=12.0, min_retune=0.2),
    # a history beyond csrc/mgw_config.h's default MGW_MAX_HIST (256), within the host's 512
    "riv-long-history": dict(f0=10.5, memory=5.0, cycles=40.0, adapt=False),
}


def test_reference_has_the_extensions_limits():
    """The reference's MAX_TAPS / MAX_HIST are the ones both extensions were built with
    (gateway/_build.py's HOST_LIMITS), and the long-history case needs more than the C default."""
    from gateway import _mgw_kernel, _mgw_kernel_f32, reference
    from gateway.kernel import ModeEstimator

    for mod in (_mgw_kernel, _mgw_kernel_f32):
        assert (mod.lib.MGW_MAX_TAPS, mod.lib.MGW_MAX_HIST) == (reference.MAX_TAPS, reference.MAX_HIST)
    cfg = TrackerConfig(fs=1000.0, **CASES["riv-long-history"])
    assert 256 < reference.history_needed(reference.RIV, ModeEstimator(cfg).ma_order(cfg.f0)) <= reference.MAX_HIST


@pytest.mark.parametrize("name", sorted(CASES))
def test_agree_on_stepped_mode(name):
    x = stepped_response()
    cfg = TrackerConfig(fs=1000.0, **CASES[name])
    c, ref = Tracker(cfg), ReferenceTracker(cfg)
    a = run_blocks(c, x)
    b = ref.process(x)
    assert_agree(a, b)
    if cfg.adapt:
        assert c.retunes >= 1 and c.retunes == ref.retunes  # the retune path ran
    assert np.any(a["status"] & 0x0001)  # warm-up ran


def degenerate_inputs():
    rng = np.random.default_rng(5)
    n = 12000
    t = np.arange(n) / 1000.0
    noisy = mode_response(n, 1000.0, 10.0, 0.02, seed=9)
    with_nan = noisy.copy()
    with_nan[[100, 5000, 5001, 9000]] = [np.nan, np.inf, -np.inf, np.nan]
    huge = noisy.copy()
    huge[6000:6010] = 1e70
    return {
        "zeros": np.zeros(n),
        "constant": np.full(n, 3.0),
        "sinusoid": np.sin(2 * np.pi * 10.2 * t),
        "non-finite": with_nan,
        "huge": huge,
        "tiny": noisy * 1e-150,
        "white": rng.standard_normal(n),
    }


@pytest.mark.parametrize("name", sorted(degenerate_inputs()))
@pytest.mark.parametrize("estimator", ["riv", "ls"])
def test_agree_on_degenerate_input(name, estimator):
    x = degenerate_inputs()[name]
    cfg = TrackerConfig(fs=1000.0, f0=10.0, memory=2.0, estimator=estimator)
    a = run_blocks(Tracker(cfg), x)
    b = ReferenceTracker(cfg).process(x)
    assert_agree(a, b)


def test_float_build_close_to_double():
    x = mode_response(60000, 1000.0, 10.0, 0.02, seed=4)
    cfg = TrackerConfig(fs=1000.0, f0=10.0, memory=10.0, adapt=False)
    a = Tracker(cfg).process(x)
    b = Tracker(cfg, precision="float").process(x.astype(np.float32))
    ok = (a["status"] & 0x1FF) == 0
    assert ok.sum() > len(a) // 2
    np.testing.assert_array_equal(a["index"], b["index"])
    # Every field, at the firmware comparison's tolerances (firmware/compare.py: the M4 float
    # build against the host double build differs by 1.4e-6 in frequency, 3.0e-6 in damping,
    # 3.6e-4 in the sigmas). Here today: 2.9e-6, 1.3e-6, 6.5e-5 / 3.9e-5; same status words.
    np.testing.assert_array_equal(a["status"], b["status"])
    assert np.max(np.abs(a["freq_hz"][ok] / b["freq_hz"][ok] - 1)) < 1e-5
    assert np.max(np.abs(a["damping"][ok] - b["damping"][ok])) < 1e-5
    assert np.max(np.abs(a["freq_sigma_hz"][ok] / b["freq_sigma_hz"][ok] - 1)) < 1e-3
    assert np.max(np.abs(a["damping_sigma"][ok] / b["damping_sigma"][ok] - 1)) < 1e-3
    np.testing.assert_allclose(b["wavelet_freq_hz"], a["wavelet_freq_hz"], rtol=1e-6)


def test_agree_through_jumps_reacquisitions_and_follow_ups(monkeypatch):
    """rig-jumps at a short memory: re-acquisitions (with their discount of the statistics)
    and the follow-up retunes after them run, and kernel and reference still agree."""
    from firmware_sim.plants import simulate
    import gateway.reference as reference

    discounts = []
    original = reference.AR2.discount
    monkeypatch.setattr(reference.AR2, "discount", lambda e, keep: (discounts.append(keep), original(e, keep)))
    x = simulate("rig-jumps", duration=8.0, seed=2, schedule_seed=2).signal
    cfg = TrackerConfig(fs=5000.0, f0=26.0, memory=0.25)
    c, ref = Tracker(cfg), ReferenceTracker(cfg)
    assert_agree(run_blocks(c, x), ref.process(x))
    assert len(discounts) >= 2  # re-acquisitions ran
    assert c.retunes == ref.retunes > len(discounts)  # and retunes that were not re-acquisitions
