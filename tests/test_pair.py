"""The pair estimator (csrc/mgw_pair.c) against independent oracles: a batch weighted
instrumental-variable solve and numpy's polynomial roots for the parameters and the modes,
mpmath's numerical Jacobian of the roots for the bounds, the plants' exact modal parameters for
accuracy and calibration."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

from firmware_sim.plants import wing
from gateway.cli import main
from gateway.config import INVALID_MASK, STATUS_BITS
from gateway.errors import UsageError
from gateway.pair import PairConfig, PairTracker


def _two_modes(n, fs, modes, seed=0, noise=0.05):
    """Two decoupled modes (f Hz, zeta) driven by white noise, summed, plus white sensor noise:
    exactly an ARMA(4, 4) at any subsampling."""
    rng = np.random.default_rng(seed)
    y = np.zeros(n)
    for f, z in modes:
        w = 2 * math.pi * f
        a = math.exp(-z * w / fs)
        th1, th2 = 2 * a * math.cos(w * math.sqrt(1 - z * z) / fs), -a * a
        e = rng.standard_normal(n)
        x = np.zeros(n)
        for k in range(2, n):
            x[k] = th1 * x[k - 1] + th2 * x[k - 2] + e[k]
        y += x / x.std()
    return y + noise * y.std() * rng.standard_normal(n)


def _batch_iv(y, lam, lag, instruments=12):
    """theta of the exponentially weighted IV over the subsampled series y: with more
    instruments than the four parameters, the least-squares solution of R th = r (numpy's
    lstsq, an SVD: not the kernel's normal equations)."""
    n = len(y)
    t = np.arange(lag + instruments + 1, n)  # the first regression: hist holds lag + K + 1 samples
    phi = np.column_stack([y[t - k] for k in range(1, 5)])
    z = np.column_stack([y[t - lag - k] for k in range(1, instruments + 1)])
    w = lam ** (n - 1 - t)
    return np.linalg.lstsq((z * w[:, None]).T @ phi, (z * w[:, None]).T @ y[t], rcond=None)[0]


def _modes_of(theta, td):
    r = np.roots(np.r_[1.0, -np.asarray(theta)])
    r = r[r.imag > 0]
    s = np.log(r) / td
    out = sorted((abs(si) / (2 * math.pi), -si.real / abs(si)) for si in s)
    return out


@pytest.mark.parametrize("instruments", [4, 12, 16])
def test_recursion_equals_the_batch_weighted_iv_solve_and_the_modes_its_roots(instruments):
    fs = 200.0
    cfg = PairConfig(fs, 5.0, 9.0, memory_s=8.0, instruments=instruments)
    x = _two_modes(8000, fs, [(5.0, 0.15), (9.0, 0.02)], seed=1)
    t = PairTracker(cfg)
    est = t.process(x)
    d = t.decimation
    y = x[d - 1 :: d]  # the samples at the decimated instants
    lam = math.exp(-t._state.td / cfg.memory_s)
    want = _batch_iv(y, lam, cfg.lag, instruments)
    got = np.array(list(t._state.theta))
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    (f0, z0), (f1, z1) = _modes_of(got, t._state.td)
    assert est[0]["freq_hz"][-1] == pytest.approx(f0, rel=1e-10)
    assert est[0]["damping"][-1] == pytest.approx(z0, rel=1e-9)
    assert est[1]["freq_hz"][-1] == pytest.approx(f1, rel=1e-10)
    assert est[1]["damping"][-1] == pytest.approx(z1, rel=1e-9)


def test_bounds_are_the_delta_method_through_the_roots():
    """sigma of (f, zeta) per mode = sqrt(J cov J^T), J the derivative of each mode's (f, zeta)
    with respect to the four AR coefficients, taken by mpmath from the quartic's roots."""
    fs = 200.0
    t = PairTracker(PairConfig(fs, 5.0, 9.0, memory_s=8.0))
    est = t.process(_two_modes(6000, fs, [(5.0, 0.12), (9.0, 0.03)], seed=2))
    theta = [float(v) for v in t._state.theta]
    cov = np.array(list(t._state.cov)).reshape(4, 4)
    td = float(t._state.td)
    mpmath.mp.dps = 40

    def modal(th, which, part):
        roots = mpmath.polyroots([-v for v in th[::-1]] + [1], maxsteps=200, extraprec=200, asc=True)
        up = sorted((r for r in roots if mpmath.im(r) > 0), key=lambda r: abs(mpmath.log(r)))
        s = mpmath.log(up[which]) / td
        return abs(s) / (2 * mpmath.pi) if part == 0 else -mpmath.re(s) / abs(s)

    for m in range(2):
        jac = np.zeros((2, 4))
        for part in range(2):
            for j in range(4):
                def g(v, j=j, part=part):
                    th = [mpmath.mpf(c) for c in theta]
                    th[j] = v
                    return modal(th, m, part)
                jac[part, j] = float(mpmath.diff(g, mpmath.mpf(theta[j])))
        v = jac @ cov @ jac.T
        assert est[m]["freq_sigma_hz"][-1] == pytest.approx(math.sqrt(v[0, 0]), rel=1e-6)
        assert est[m]["damping_sigma"][-1] == pytest.approx(math.sqrt(v[1, 1]), rel=1e-6)


@pytest.mark.parametrize("block", [1, 7, 1000])
def test_blocks_of_any_size_give_the_same_bits(block):
    fs = 200.0
    x = _two_modes(3000, fs, [(4.0, 0.1), (8.0, 0.02)], seed=3)
    whole = PairTracker(PairConfig(fs, 4.0, 8.0, memory_s=5.0)).process(x)
    t = PairTracker(PairConfig(fs, 4.0, 8.0, memory_s=5.0))
    parts = [t.process(x[i : i + block]) for i in range(0, len(x), block)]
    for m in range(2):
        joined = np.concatenate([p[m] for p in parts])
        assert joined.tobytes() == whole[m].tobytes()


def test_float_build_close_to_double():
    fs = 200.0
    x = _two_modes(20000, fs, [(5.0, 0.12), (9.0, 0.02)], seed=4)
    a = PairTracker(PairConfig(fs, 5.0, 9.0), precision="double").process(x)
    b = PairTracker(PairConfig(fs, 5.0, 9.0), precision="float").process(x)
    for m in range(2):
        ok = ((a[m]["status"] | b[m]["status"]) & INVALID_MASK) == 0
        assert ok[-1000:].all()
        np.testing.assert_allclose(b[m]["freq_hz"][ok][-1000:], a[m]["freq_hz"][ok][-1000:], rtol=2e-3)
        np.testing.assert_allclose(b[m]["damping"][ok][-1000:], a[m]["damping"][ok][-1000:], atol=5e-3)


def _wing_at(v, seed, duration=120.0):
    return wing.flutter(fs=200.0, duration=duration, seed=seed, v_start=v, v_end=v, sensor_chord=0.6)


def test_flap_and_pitch_modes_of_the_wing_within_their_bounds():
    """The heavily damped flap mode (11-16 %) and the pitch mode of the binary wing at constant
    airspeeds, 4 seeds: the last estimate within 3 sigma of the exact modal parameters, the flap
    damping unbiased (mean error under 1.5 percentage points, mean absolute error under 2.5)
    and bounds that are not vacuous (flap damping sigma under 4 pp)."""
    errors = []
    for v in (140.0, 175.0):
        for seed in range(1, 5):
            sim = _wing_at(v, seed)
            est = PairTracker(PairConfig(200.0, 5.0, 9.2, memory_s=20.0)).process(sim.signal)
            for m in range(2):
                last = est[m][-1]
                assert not last["status"] & INVALID_MASK
                f, z = sim.truth_freq[-1, m], sim.truth_damping[-1, m]
                assert abs(last["freq_hz"] - f) <= 3 * last["freq_sigma_hz"], (v, seed, m)
                assert abs(last["damping"] - z) <= 3 * last["damping_sigma"], (v, seed, m)
            errors.append(est[0][-1]["damping"] - sim.truth_damping[-1, 0])
            assert est[0][-1]["damping_sigma"] < 0.04
    errors = np.array(errors)
    assert abs(errors.mean()) < 0.015 and np.abs(errors).mean() < 0.025, errors


def test_damping_bounds_are_calibrated_over_seeds():
    """z-scores of the flap and pitch damping at the end of 16 independent runs at 160 m/s:
    spread between 0.6 and 1.6 (a calibrated sigma gives 1) and none beyond 3.5."""
    zs = {0: [], 1: []}
    for seed in range(10, 26):
        sim = _wing_at(160.0, seed, duration=80.0)
        est = PairTracker(PairConfig(200.0, 5.0, 9.2, memory_s=15.0)).process(sim.signal)
        for m in range(2):
            last = est[m][-1]
            zs[m].append((last["damping"] - sim.truth_damping[-1, m]) / last["damping_sigma"])
    for m in range(2):
        z = np.array(zs[m])
        assert 0.6 < np.sqrt(np.mean(z ** 2)) < 1.6, (m, z)
        assert np.abs(z).max() < 3.5, (m, z)


def _flap_errors(instruments, duration, seeds=range(1, 9)):
    """The flap mode's damping and relative frequency errors at the end of batch fits (no
    forgetting) of the wing at 150 m/s seen by a trailing-edge sensor, one per seed."""
    out = []
    for seed in seeds:
        sim = wing.flutter(fs=200.0, duration=duration, seed=seed, v_start=150.0, v_end=150.0, sensor_chord=1.0)
        last = PairTracker(PairConfig(200.0, 5.0, 9.2, memory_s=math.inf, instruments=instruments)).process(
            sim.signal)[0][-1]
        assert not last["status"] & INVALID_MASK
        out.append((last["damping"] - sim.truth_damping[-1, 0], last["freq_hz"] / sim.truth_freq[-1, 0] - 1))
    return np.sqrt(np.mean(np.array(out) ** 2, axis=0))


def test_extended_instruments_make_the_spread_shrink_with_the_record():
    """Against the plant's exact flap mode (13-14 % damping), 8 seeds: with 12 instruments a
    record four times longer gives errors well below (about half) those of the shorter one,
    and smaller errors than four instruments (the exactly determined fit) on the same records."""
    short, long12, long4 = _flap_errors(12, 40.0), _flap_errors(12, 160.0), _flap_errors(4, 160.0)
    assert (long12 < 0.75 * short).all(), (short, long12)
    assert long12[0] < 0.8 * long4[0], (long12, long4)


def test_non_finite_samples_are_flagged_and_zeroed():
    fs = 200.0
    x = _two_modes(4000, fs, [(5.0, 0.1), (9.0, 0.02)], seed=5)
    t = PairTracker(PairConfig(fs, 5.0, 9.0, memory_s=5.0))
    d = t.decimation
    x[2001] = np.nan  # between two decimated instants: the next estimate is flagged
    est = t.process(x)
    k = 2001 // d  # the instant at or after the sample
    flagged = np.flatnonzero(est[0]["status"] & STATUS_BITS["bad_input"])
    assert list(flagged) == [k]
    assert np.isfinite(est[0]["freq_hz"]).all() and np.isfinite(est[1]["damping"]).all()


@pytest.mark.parametrize("kw, what", [
    (dict(f_lo=9.0, f_hi=5.0), "0 < lower < higher"),
    (dict(f_hi=120.0), "0 < lower < higher"),
    (dict(samples_per_period=40.0), "samples per period"),
    (dict(memory_s=0.001), "memory"),
    (dict(lag=99), "lag"),
    (dict(instruments=3), "instruments 3: must be 4"),
    (dict(instruments=17), "instruments 17: must be 4"),
])
def test_impossible_configurations_are_refused(kw, what):
    base = dict(fs=200.0, f_lo=5.0, f_hi=9.0)
    base.update(kw)
    with pytest.raises(UsageError, match=what):
        PairTracker(PairConfig(**base))


def test_track_pair_writes_the_two_modes_first(tmp_path, capsys):
    sim = _wing_at(160.0, 1, duration=60.0)
    sig = tmp_path / "sig.csv"
    np.savetxt(sig, sim.signal)
    out = tmp_path / "res.csv"
    assert main(["track", str(sig), "--fs", "200", "--pair", "5,9.2", "--mode", "9.2", "--out", str(out)]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert sorted(set(rows["mode"].astype(int))) == [0, 1, 2]
    assert (rows["wavelet_freq_hz"][rows["mode"] < 2] == 0).all()  # a pair has no wavelet filter
    assert (rows["wavelet_freq_hz"][rows["mode"] == 2] > 0).all()
    text = capsys.readouterr().out
    assert "mode 0:" in text and "mode 1:" in text and "mode 2:" in text


@pytest.mark.parametrize("argv, message", [
    (["--pair", "5"], "expected two frequencies"),
    (["--pair", "9,5"], "0 < F_LO < F_HI"),
    (["--pair", "5,9.2", "--engine", "numpy"], "C kernel only"),
    ([], "at least one --mode"),
])
def test_track_pair_refuses_bad_options(tmp_path, capsys, argv, message):
    sig = tmp_path / "sig.csv"
    np.savetxt(sig, np.random.default_rng(0).standard_normal(4000))
    out = tmp_path / "res.csv"
    assert main(["track", str(sig), "--fs", "200", *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_infinite_memory_is_the_unweighted_batch_fit():
    """memory inf: no forgetting, every sample weighs the same (a test point's batch fit)."""
    fs = 200.0
    x = _two_modes(6000, fs, [(5.0, 0.12), (9.0, 0.02)], seed=6)
    t = PairTracker(PairConfig(fs, 5.0, 9.0, memory_s=math.inf))
    est = t.process(x)
    d = t.decimation
    np.testing.assert_allclose(list(t._state.theta), _batch_iv(x[d - 1 :: d], 1.0, 4), rtol=1e-9, atol=1e-12)
    assert not (est[0]["status"][-1] | est[1]["status"][-1]) & INVALID_MASK


@pytest.mark.parametrize("instruments, ok", [(3, False), (4, True), (16, True), (17, False)])
def test_the_kernel_itself_refuses_instruments_outside_its_limits(instruments, ok):
    from gateway.kernel import _lib
    mod = _lib("double")
    cfg = mod.ffi.new("mgw_pair_config *")
    mod.lib.mgw_pair_config_default(cfg, 200.0, 5.0, 9.0)
    assert cfg.instruments == 12  # the default
    cfg.instruments = instruments
    rc = mod.lib.mgw_pair_init(mod.ffi.new("mgw_pair *"), cfg)
    assert rc == (mod.lib.MGW_OK if ok else mod.lib.MGW_ERR_TAPS)


def _structured_cov(y, lag, instruments, theta0, taper=0.0):
    """The kernel's parameter covariance without forgetting, written out: the recursive fit's
    a-posteriori residual at every instant (each from the solve of the normal equations up to
    it; before four instants, the start value theta0), their autocovariances to lag q and the
    response's, Omega_ab = sum_j w_j gamma_j
    c_{j+b-a} / n with w_j = 1 - taper |j| / (q + 1), and A Omega A^T, A the final fit's
    (R^T R)^-1 R^T."""
    q, K = lag, instruments
    n0 = q + K + 1  # the first regression
    t = np.arange(n0, len(y))
    phi = np.column_stack([y[t - k] for k in range(1, 5)])
    z = np.column_stack([y[t - q - k] for k in range(1, K + 1)])
    res = np.empty(len(t))
    R, r = np.zeros((K, 4)), np.zeros(K)
    theta = np.array(theta0, dtype=float)
    for i in range(len(t)):
        R += np.outer(z[i], phi[i])
        r += z[i] * y[t[i]]
        m = R.T @ R
        if i >= 3 and abs(np.linalg.det(m)) > 0:
            theta = np.linalg.solve(m, R.T @ r)
        res[i] = y[t[i]] - theta @ phi[i]
    gamma = np.array([res[j:] @ res[: len(res) - j] for j in range(q + 1)])
    c = np.array([y[t] @ y[t - ell] for ell in range(q + K)])  # y[m] y[m-l] from the first regression on
    n = len(t)
    omega = np.array([[sum((1 - taper * abs(j) / (q + 1)) * gamma[abs(j)] * c[abs(j + b - a)] for j in range(-q, q + 1))
                       for b in range(K)] for a in range(K)]) / n
    A = np.linalg.solve(R.T @ R, R.T)
    return A @ omega @ A.T, theta


def test_covariance_is_the_structured_sandwich_without_forgetting():
    """No forgetting, a clean record (the first, lightest taper gives a positive definite
    covariance): the kernel's covariance of the AR(4) coefficients equals the sandwich written
    out in numpy."""
    fs = 200.0
    x = _two_modes(6000, fs, [(5.0, 0.12), (9.0, 0.03)], seed=6)
    t = PairTracker(PairConfig(fs, 5.0, 9.0, memory_s=math.inf))
    theta0 = list(t._state.theta)  # the start frequencies' AR(4)
    est = t.process(x)
    assert not est[0]["status"][-1] & STATUS_BITS["cov_fallback"]
    y = x[t.decimation - 1 :: t.decimation]
    want, theta = _structured_cov(y, 4, 12, theta0, taper=0.25)
    np.testing.assert_allclose(np.array(list(t._state.theta)), theta, rtol=1e-9)
    np.testing.assert_allclose(np.array(list(t._state.cov)).reshape(4, 4), want, rtol=1e-7)


def test_damping_bounds_hold_where_sensor_noise_dominates():
    """The wing at 110 m/s (0.6 V_F) with sensor noise of 30 % of the response's rms, as at a
    flight test's first test points: over 24 runs of 40 s, the z-scores of both modes' damping
    spread between 0.45 and 1.6, a little conservative (the scores' own truncated long-run sum
    is indefinite here, and its lag-0 part alone gave sigmas five to eight times too large:
    z-scores of 0.15-0.4), none beyond 3.5."""
    zs = {0: [], 1: []}
    for seed in range(1, 25):
        sim = wing.flutter(fs=200.0, duration=40.0, seed=seed, v_start=110.0, v_end=110.0, sensor_chord=1.0,
                           noise=0.3)
        est = PairTracker(PairConfig(200.0, 5.0, 9.2, memory_s=math.inf)).process(sim.signal)
        for m in range(2):
            last = est[m][-1]
            assert not last["status"] & INVALID_MASK
            assert np.isfinite(last["damping_sigma"]) and last["damping_sigma"] > 0
            zs[m].append((last["damping"] - sim.truth_damping[-1, m]) / last["damping_sigma"])
    for m in range(2):
        z = np.array(zs[m])
        assert 0.45 < np.sqrt(np.mean(z ** 2)) < 1.6, (m, z)
        assert np.abs(z).max() < 3.5, (m, z)


def test_float_build_keeps_its_fit_at_many_samples_per_period():
    """The normal equations R^T R square the condition number of R, which grows with the samples
    per period (the lagged samples become nearly collinear): they are solved in double in both
    builds, so the float build fits where the double one does (in float they were singular now
    and then at 10 samples per period, and at 16 every estimate held at its start values)."""
    sim = wing.flutter_steps(seed=1, sensor_chord=0.6)
    cfg = PairConfig(200.0, 5.3, 9.3, samples_per_period=10.0)
    a = PairTracker(cfg, precision="double").process(sim.signal)
    b = PairTracker(cfg, precision="float").process(sim.signal)
    for m in range(2):
        bad_a = (a[m]["status"] & INVALID_MASK) != 0
        bad_b = (b[m]["status"] & INVALID_MASK) != 0
        assert bad_b.sum() <= bad_a.sum() + 10, (bad_a.sum(), bad_b.sum())
        assert not bad_b[-1]
        assert b[m]["freq_hz"][-1] == pytest.approx(a[m]["freq_hz"][-1], rel=2e-3)
