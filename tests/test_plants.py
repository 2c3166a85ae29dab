"""Simulated plants: exact truth, exact discretisation, spectra, and the ``simulate`` CLI."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from scipy.signal import welch

import gateway.cli
from firmware_sim.plants import SCENARIOS, Simulation, _lti, chain, simulate, wing
from gateway.cli import main
from gateway.errors import UsageError

SHORT = {"rig": 5.0, "rig-ramp": 5.0, "rig-step": 5.0, "flutter": 20.0, "flutter-steps": 21.0, "chain": 5.0,
         "chain-harmonic": 5.0, "rig-jumps": 3.0}


def peak_frequency(signal, fs, lo, hi, nperseg):
    """Frequency of the Welch-PSD maximum in ``[lo, hi]`` Hz, and the bin width."""
    f, p = welch(signal, fs=fs, nperseg=nperseg)
    band = (f >= lo) & (f <= hi)
    return f[band][np.argmax(p[band])], f[1] - f[0]


# --- common API ---------------------------------------------------------------------------


@pytest.mark.parametrize("output", ["displacement", "acceleration"])
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_shapes_and_time_grid(name, output):
    sim = simulate(name, duration=SHORT[name], output=output)
    assert isinstance(sim, Simulation) and sim.name == name
    n = int(round(SHORT[name] * sim.fs))
    assert sim.signal.shape == (n,) and sim.signal.dtype == np.float64
    assert sim.truth_freq.shape == sim.truth_damping.shape == (n, sim.n_modes)
    assert all(v.shape == (n,) for v in sim.extra.values())
    np.testing.assert_array_equal(sim.time(), np.arange(n) / sim.fs)
    assert np.all(np.isfinite(sim.signal)) and sim.signal.std() > 0


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_deterministic_by_seed(name):
    a = simulate(name, duration=SHORT[name], seed=3)
    b = simulate(name, duration=SHORT[name], seed=3)
    c = simulate(name, duration=SHORT[name], seed=4)
    np.testing.assert_array_equal(a.signal, b.signal)
    np.testing.assert_array_equal(a.truth_freq, c.truth_freq)
    assert not np.array_equal(a.signal, c.signal)


def test_defaults():
    expected = {"rig": (1000.0, 120.0), "rig-ramp": (1000.0, 120.0), "rig-step": (1000.0, 80.0),
                "chain": (1000.0, 120.0), "flutter": (200.0, 300.0), "flutter-steps": (200.0, 280.0)}
    for name, (fs, duration) in expected.items():
        params = inspect.signature(SCENARIOS[name]).parameters
        assert params["fs"].default == fs and params["duration"].default == duration
        assert params["noise"].default == 0.05 and params["seed"].default == 0
        assert params["output"].default == "displacement"


def test_bad_arguments():
    with pytest.raises(UsageError, match="rig, rig-ramp, rig-step, flutter, flutter-steps, chain"):
        simulate("nope")
    with pytest.raises(UsageError, match="bogus"):
        simulate("rig", bogus=1)
    for kw in ({"fs": -1.0}, {"duration": 0.0}, {"noise": -0.1}, {"fs": float("nan")},
               {"output": "velocity"}, {"seed": -1}, {"fs": "fast"}, {"duration": 1e-4}):
        with pytest.raises(UsageError):
            simulate("rig", **{"duration": 1.0, **kw})
    with pytest.raises(UsageError, match="twice the highest natural frequency"):
        simulate("chain", fs=50.0, duration=1.0)


def test_sensor_noise_level():
    clean = simulate("rig", duration=20.0, noise=0.0)
    noisy = simulate("rig", duration=20.0, noise=0.05)
    residual = noisy.signal - clean.signal
    assert residual.std() == pytest.approx(0.05 * clean.signal.std(), rel=0.05)


# --- exact discretisation -----------------------------------------------------------------


def rig_system(f0=10.0, zeta=0.02, m=1.0):
    k = m * (2 * np.pi * f0) ** 2
    c = 2 * zeta * np.sqrt(k * m)
    A, B = _lti.state_matrices(np.array([[m]]), np.array([[[c]]]), np.array([[[k]]]),
                               np.ones((1, 1)))
    return A[0], B[0], k, c


def test_free_and_step_response_match_analytic():
    f0, zeta, fs = 10.0, 0.02, 1000.0
    A, B, k, _ = rig_system(f0, zeta)
    Ad, Bd = _lti.zoh(A, B, 1 / fs)
    wn = 2 * np.pi * f0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.arange(3000) / fs
    envelope = np.exp(-zeta * wn * t)
    shape = envelope * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))

    free = [np.array([1.0, 0.0])]
    step = [np.zeros(2)]
    for _ in t[1:]:
        free.append(Ad @ free[-1])
        step.append(Ad @ step[-1] + Bd[:, 0])
    np.testing.assert_allclose(np.array(free)[:, 0], shape, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(free)[:, 1], -wn / np.sqrt(1 - zeta**2) * envelope
                               * np.sin(wd * t), rtol=0, atol=1e-9 * wn)
    np.testing.assert_allclose(np.array(step)[:, 0] * k, 1 - shape, rtol=0, atol=1e-9)


def test_excitation_scaled_consistently_with_fs():
    # Displacement variance of m x'' + c x' + k x = f, f white with one-sided PSD G:
    # sigma^2 = G / (4 k c), independent of the sampling rate.
    A, B, k, c = rig_system()
    psd = 2.0
    for fs in (250.0, 1000.0, 4000.0):
        Ad, Bd = _lti.zoh(A, B, 1 / fs)
        var = _lti.stationary_covariance(Ad, Bd, psd * fs / 2)[0, 0]
        assert var == pytest.approx(psd / (4 * k * c), rel=0.01)


def test_quantise_orders_levels_by_first_occurrence():
    levels, which = _lti.quantise([3.0, 1.00004, 1.0, 3.0, 2.0], 3)
    np.testing.assert_array_equal(levels, [3.0, 1.0, 2.0])
    np.testing.assert_array_equal(which, [0, 1, 1, 0, 2])


def test_track_modes_follows_crossing_modes():
    # Two uncoupled oscillators whose frequencies cross: columns must not swap.
    f1 = np.linspace(5.0, 15.0, 201)
    K = np.zeros((201, 2, 2))
    K[:, 0, 0] = (2 * np.pi * f1) ** 2
    K[:, 1, 1] = (2 * np.pi * 10.0) ** 2
    D = 0.02 * np.sqrt(K)
    A, _ = _lti.state_matrices(np.eye(2), D, K, np.zeros((1, 2, 1)))
    freq, _ = _lti.modal_parameters(_lti.track_modes(A))
    np.testing.assert_allclose(freq[:, 0], f1, rtol=1e-9)
    np.testing.assert_allclose(freq[:, 1], 10.0, rtol=1e-9)


# --- rig ----------------------------------------------------------------------------------


def test_rig_truth_and_spectrum():
    sim = simulate("rig", duration=60.0)
    np.testing.assert_allclose(sim.truth_freq, 10.0, rtol=1e-12)
    np.testing.assert_allclose(sim.truth_damping, 0.02, rtol=1e-10)
    np.testing.assert_allclose(sim.extra["stiffness_n_m"], (2 * np.pi * 10.0) ** 2)
    peak, df = peak_frequency(sim.signal, sim.fs, 1.0, 100.0, 8192)
    assert abs(peak - 10.0) <= 2 * df


def test_rig_acceleration_output():
    disp = simulate("rig", duration=60.0, noise=0.0)
    acc = simulate("rig", duration=60.0, noise=0.0, output="acceleration")
    f, p_disp = welch(disp.signal, fs=disp.fs, nperseg=8192)
    _, p_acc = welch(acc.signal, fs=acc.fs, nperseg=8192)
    peak = np.argmax(p_disp)
    assert abs(f[np.argmax(p_acc[f < 100])] - 10.0) <= 2 * f[1]
    # At resonance acceleration = -(2 pi f)^2 displacement.
    assert p_acc[peak] / p_disp[peak] == pytest.approx((2 * np.pi * f[peak]) ** 4, rel=0.05)


def test_rig_ramp_truth():
    sim = simulate("rig-ramp", fs=200.0)
    t, f = sim.time(), sim.truth_freq[:, 0]
    np.testing.assert_allclose(f[t < 20], 10.0, rtol=1e-12)
    np.testing.assert_allclose(f[t >= 80], 15.0, rtol=1e-12)
    middle = (t >= 20) & (t < 80)
    np.testing.assert_allclose(f[middle], 10 + 5 * (t[middle] - 20) / 60, atol=5e-4)
    assert np.all(np.diff(f) > -1e-12)
    np.testing.assert_allclose(sim.truth_damping, 0.02, rtol=1e-10)
    np.testing.assert_allclose(sim.extra["stiffness_n_m"], (2 * np.pi * f) ** 2, rtol=1e-12)
    late, df = peak_frequency(sim.signal[t >= 80], sim.fs, 1.0, 50.0, 4096)
    assert abs(late - 15.0) <= 2 * df


def test_rig_step_truth_and_spectrum():
    sim = simulate("rig-step")
    t, f = sim.time(), sim.truth_freq[:, 0]
    assert sim.signal.size == 80_000
    np.testing.assert_allclose(f[t < 40], 10.0, rtol=1e-12)
    np.testing.assert_allclose(f[t >= 40], 12.0, rtol=1e-12)
    np.testing.assert_allclose(sim.truth_damping, 0.02, rtol=1e-10)
    before, df = peak_frequency(sim.signal[t < 40], sim.fs, 1.0, 100.0, 8192)
    after, _ = peak_frequency(sim.signal[t >= 40], sim.fs, 1.0, 100.0, 8192)
    assert abs(before - 10.0) <= 2 * df and abs(after - 12.0) <= 2 * df


# --- chain --------------------------------------------------------------------------------


def test_chain_modes_and_spectrum():
    sim = simulate("chain", duration=120.0)
    freq = sim.truth_freq[0]
    np.testing.assert_array_equal(sim.truth_freq, np.broadcast_to(freq, sim.truth_freq.shape))
    np.testing.assert_allclose(sim.truth_damping[0], chain.DAMPING_RATIOS, rtol=1e-9)
    assert sim.n_modes == 5 and np.all(np.diff(freq) > 0)
    gaps = freq[1:] / freq[:-1] - 1
    assert np.sum(gaps < 0.10) == 1 and np.sort(gaps)[1] > 0.4
    # Undamped frequencies of M, K agree with the eigenvalues of the damped state matrix.
    M, _, K = chain.matrices()
    undamped = np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real) / (2 * np.pi)
    np.testing.assert_allclose(np.sort(undamped), freq, rtol=1e-9)
    f, p = welch(sim.signal, fs=sim.fs, nperseg=4096)
    df = f[1]
    peaks = []
    for fm in freq:
        band = np.abs(f - fm) <= 0.39  # under half the close-pair spacing
        assert abs(f[band][np.argmax(p[band])] - fm) <= 2 * df
        peaks.append(p[band].max())
    # the close pair shows as two peaks with a clear dip between them
    valley = p[(f > freq[1]) & (f < freq[2])].min()
    assert valley < 0.6 * min(peaks[1], peaks[2])


# --- flutter ------------------------------------------------------------------------------


def test_flutter_speed_from_eigenvalues():
    speed, freq, mode = wing.flutter_point()
    assert speed == pytest.approx(182.0, abs=2.0)
    assert freq == pytest.approx(9.1, abs=0.4)
    assert mode == 1
    A, _ = wing.system([speed - 1.0, speed, speed + 1.0])
    lam = _lti.track_modes(A)
    _, zeta = _lti.modal_parameters(lam)
    assert zeta[0, 1] > 0 and abs(zeta[1, 1]) < 1e-9 and zeta[2, 1] < 0
    assert np.all(zeta[:, 0] > 0.1)
    # Strip-theory pitch stiffness (factor 1/2) flutters earlier, as the docstring says.
    strip_speed, strip_freq, _ = wing.flutter_point(pitch_stiffness_factor=0.5)
    assert strip_speed == pytest.approx(154.4, abs=0.5)
    assert strip_freq == pytest.approx(8.1, abs=0.1)


def test_flutter_scenario():
    sim = simulate("flutter")
    assert sim.fs == 200.0 and sim.signal.size == 60_000 and sim.n_modes == 2
    airspeed = sim.extra["airspeed_m_s"]
    assert airspeed[0] == 170.0 and airspeed[-1] == pytest.approx(185.0, abs=1e-3)
    assert np.all(np.diff(airspeed) >= 0)
    np.testing.assert_allclose(sim.meta["wind_off_freq_hz"], [5.0, 10.0], atol=0.05)
    mode = sim.meta["flutter_mode"]
    assert mode == 1
    assert sim.meta["flutter_speed_m_s"] == pytest.approx(182.0, abs=2.0)
    damping = sim.truth_damping[:, mode]
    assert damping[0] > 0 > damping[-1]
    crossing = np.argmax(damping < 0)
    assert airspeed[crossing] == pytest.approx(sim.meta["flutter_speed_m_s"], abs=2e-3)
    assert sim.truth_freq[crossing, mode] == pytest.approx(
        sim.meta["flutter_frequency_hz"], abs=1e-3)
    # Past flutter the response grows, but stays bounded over the 3 m/s overshoot.
    t = sim.time()
    growth = sim.signal[t >= 290].std() / sim.signal[t < 10].std()
    assert 1.5 < growth < 20


def test_flutter_steps_holds_each_test_point_then_ramps_into_flutter():
    sim = simulate("flutter-steps", seed=2)
    v, t = sim.extra["airspeed_m_s"], sim.time()
    dwell = sim.meta["dwell_s"]
    assert dwell == pytest.approx(40.0) and sim.meta["test_points_m_s"] == wing.TEST_POINTS_M_S
    for k, point in enumerate(wing.TEST_POINTS_M_S):
        held = (t >= k * dwell) & (t < (k + 1) * dwell)
        assert np.all(v[held] == point)
    ramp = t >= 6 * dwell
    assert np.all(np.diff(v[ramp]) >= 0) and v[-1] == pytest.approx(wing.STEPS_V_END_M_S, abs=0.01)
    # the same wing as the ramp scenario: the same flutter point, and the truth follows V
    assert sim.meta["flutter_speed_m_s"] == simulate("flutter", duration=20.0).meta["flutter_speed_m_s"]
    below = v < sim.meta["flutter_speed_m_s"] - 0.01
    assert np.all(sim.truth_damping[below, sim.meta["flutter_mode"]] > 0)
    assert np.any(sim.truth_damping[~below, sim.meta["flutter_mode"]] < 0)
    with pytest.raises(UsageError, match="at least one test point"):
        simulate("flutter-steps", test_points=())


def test_flutter_spectrum_at_constant_airspeed():
    sim = simulate("flutter", duration=120.0, v_start=170.0, v_end=170.0)
    np.testing.assert_array_equal(sim.extra["airspeed_m_s"], 170.0)
    pitch = sim.truth_freq[0, 1]
    peak, df = peak_frequency(sim.signal, sim.fs, 7.0, 12.0, 4096)
    assert abs(peak - pitch) <= 2 * df


# --- CLI ----------------------------------------------------------------------------------


@pytest.fixture
def cli(monkeypatch):
    """``modal-gateway`` main with only the ``simulate`` subcommand registered."""
    monkeypatch.setattr(gateway.cli, "COMMANDS", ["simulate"])
    return main


def test_a_second_sensor_sees_the_same_run_elsewhere_on_the_chord(tmp_path, capsys):
    """The model's measurement is linear in the chord position (z = s kappa + (x - x_f)
    theta): without noise a sensor at mid-chord reads the mean of a leading- and a
    trailing-edge one of the same run. The first sensor's samples do not change when a second
    is added (its noise is drawn after), and the second has its own noise."""
    kw = dict(seed=3, duration=20.0)
    le_te = simulate("flutter-steps", noise=0.0, sensor_chord=0.0, second_sensor_chord=1.0, **kw)
    mid = simulate("flutter-steps", noise=0.0, sensor_chord=0.5, **kw)
    np.testing.assert_allclose(mid.signal, 0.5 * (le_te.signal + le_te.sensors["response_2"]),
                               rtol=1e-9, atol=1e-12 * np.abs(mid.signal).max())
    assert mid.sensors == {} and le_te.meta["second_sensor_chord"] == 1.0
    one = simulate("flutter-steps", sensor_chord=0.3, **kw)
    two = simulate("flutter-steps", sensor_chord=0.3, second_sensor_chord=0.3, **kw)
    np.testing.assert_array_equal(two.signal, one.signal)
    diff = two.sensors["response_2"] - two.signal  # the two noises only
    clean = simulate("flutter-steps", noise=0.0, sensor_chord=0.3, **kw).signal
    assert np.std(diff) == pytest.approx(np.sqrt(2) * 0.05 * np.std(clean), rel=0.05)
    with pytest.raises(UsageError, match="second_sensor_chord must be in"):
        simulate("flutter", second_sensor_chord=1.5, duration=5.0)
    out = tmp_path / "two.csv"
    assert main(["simulate", "flutter-steps", "--duration", "14", "--param", "sensor_chord=0",
                 "--param", "second_sensor_chord=1", "--out", str(out)]) == 0
    capsys.readouterr()
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0] == "response,response_2" and table.shape == (2800, 2)
    again = simulate("flutter-steps", duration=14.0, sensor_chord=0.0, second_sensor_chord=1.0)
    np.testing.assert_array_equal(table[:, 1], again.sensors["response_2"])


def test_cli_writes_response_and_truth(cli, tmp_path, capsys):
    out = tmp_path / "x.csv"
    assert cli(["simulate", "rig", "--duration", "5", "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "response" and len(lines) == 5001
    sim = simulate("rig", duration=5.0)
    np.testing.assert_array_equal(np.array(lines[1:], dtype=float), sim.signal)
    truth = (tmp_path / "x.truth.csv").read_text().splitlines()
    assert truth[0] == "time_s,freq_hz_0,damping_0,stiffness_n_m" and len(truth) == 5001
    table = np.loadtxt(tmp_path / "x.truth.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[:, 0], sim.time())
    np.testing.assert_array_equal(table[:, 1], sim.truth_freq[:, 0])
    np.testing.assert_array_equal(table[:, 2], sim.truth_damping[:, 0])
    summary = capsys.readouterr().out.strip().splitlines()
    assert len(summary) == 1 and "rig" in summary[0] and "5000 samples" in summary[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.csv", "x.truth.csv"]


def test_cli_flutter_options(cli, tmp_path, capsys):
    out = tmp_path / "wing.csv"
    argv = ["simulate", "flutter", "--duration", "10", "--fs", "256", "--seed", "2",
            "--noise", "0.1", "--out", str(out)]
    assert cli(argv) == 0
    header = (tmp_path / "wing.truth.csv").read_text().splitlines()[0]
    assert header == "time_s,freq_hz_0,damping_0,freq_hz_1,damping_1,airspeed_m_s"
    assert "flutter speed 182.42 m/s" in capsys.readouterr().out
    sim = simulate("flutter", duration=10.0, fs=256.0, seed=2, noise=0.1)
    np.testing.assert_array_equal(np.loadtxt(out, skiprows=1), sim.signal)


@pytest.mark.parametrize("argv", [
    ["simulate", "nope"],
    ["simulate", "rig", "--fs", "-5"],
    ["simulate", "rig", "--output", "velocity"],
    ["simulate", "chain", "--fs", "40", "--duration", "1"],
])
def test_cli_errors_exit_2_and_write_nothing(cli, tmp_path, capsys, argv):
    out = tmp_path / "x.csv"
    assert cli([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("modal-gateway simulate: error:")
    assert list(tmp_path.iterdir()) == []


def test_cli_missing_directory(cli, tmp_path):
    assert cli(["simulate", "rig", "--out", str(tmp_path / "no" / "x.csv")]) == 2


def test_simulate_param_sets_a_model_parameter_and_refuses_unknown_ones(tmp_path, capsys):
    out = tmp_path / "w.csv"
    assert main(["simulate", "flutter-steps", "--out", str(out), "--duration", "14", "--param",
                 "sensor_chord=0.6", "--param", "pitch_stiffness_factor=0.5"]) == 0
    ours = np.loadtxt(out, skiprows=1)
    want = wing.flutter_steps(duration=14.0, seed=0, sensor_chord=0.6, pitch_stiffness_factor=0.5)
    np.testing.assert_allclose(ours, want.signal, rtol=1e-6)
    assert "flutter speed 154.35 m/s" in capsys.readouterr().out
    for bad, message in (("bogus=1", "takes no parameter bogus"), ("sensor_chord", "expected NAME=VALUE"),
                         ("sensor_chord=x", "expected NAME=VALUE")):
        assert main(["simulate", "flutter-steps", "--out", str(tmp_path / "b.csv"), "--param", bad]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "b.csv").exists()


def test_rig_jumps_truth_follows_its_schedule():
    """Every jump 30-60 % up or down, within 20..50 Hz, dwells of 1-2 s; the truth is the
    schedule's frequency at every sample; the rig's noise stream is the same as without jumps."""
    from firmware_sim.plants.rig import jump_schedule

    sim = simulate("rig-jumps", duration=30.0, seed=3, schedule_seed=5)
    times, freqs = jump_schedule(30.0, 5)
    assert tuple(times[1:]) == sim.meta["jump_times_s"] and len(times) >= 15
    ratio = freqs[1:] / freqs[:-1]
    assert np.all((np.abs(ratio - 1) >= 0.3 - 1e-3) & (np.abs(ratio - 1) <= 0.6 + 1e-3) |
                  (np.abs(1 / ratio - 1) >= 0.3 - 1e-3) & (np.abs(1 / ratio - 1) <= 0.6 + 1e-3))
    assert freqs.min() >= 20.0 - 1e-9 and freqs.max() <= 50.0 + 1e-9
    assert np.all(np.diff(times) >= 1.0) and np.all(np.diff(times) <= 2.0)
    t = sim.time()
    k = np.searchsorted(times, t, side="right") - 1
    np.testing.assert_allclose(sim.truth_freq[:, 0], freqs[k], atol=1e-9)
    f, bin_hz = peak_frequency(sim.signal[int(times[1] * 5000) + 1000:int(times[2] * 5000)], 5000.0, 15.0,
                               60.0, 4096)
    assert abs(f - freqs[1]) <= 1.5 * bin_hz
