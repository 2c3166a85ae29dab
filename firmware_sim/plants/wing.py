"""Binary flap-pitch aeroelastic wing flown through flutter.

The model is the binary flexure-torsion wing of Wright & Cooper, *Introduction to Aircraft
Aeroelasticity and Loads* (chapter on flutter): a rigid rectangular wing of semi-span
``s = 7.5 m`` and chord ``c = 2 m``, mass ``m = 100 kg/m^2`` spread uniformly, hinged at the
root in flap ``kappa`` (rotation about the root chord) and pitch ``theta`` (nose-up rotation
about the flexural axis at ``x_f = 0.48 c`` from the leading edge). The downward
displacement of the point ``(x, y)`` is ``z = y kappa + (x - x_f) theta``.

Equations of motion, quasi-steady strip aerodynamics (lift-curve slope ``a_w = 2 pi``, air
density ``rho = 1.225 kg/m^3``, aerodynamic centre at the quarter chord, ``e = x_f/c - 1/4
= 0.23``, non-dimensional pitch-damping derivative ``M_thetadot = -1.2``)::

    I q'' + (rho V B_a + D_s) q' + (rho V^2 C_a + E) q = rho V c s a_w [-s/4, e c/2]^T w_g

    q   = [kappa, theta]
    I   = [[m s^3 c / 3,              m s^2 / 2 (c^2/2 - c x_f)],
           [m s^2 / 2 (c^2/2 - c x_f), m s (c^3/3 - c^2 x_f + c x_f^2)]]
    B_a = [[c s^3 a_w / 6,          0                      ],
           [-e c^2 s^2 a_w / 4,     -c^3 s M_thetadot / 8  ]]
    C_a = [[0,  c s^2 a_w / 4         ],
           [0,  -f_p e c^2 s a_w      ]]
    E   = diag(omega_kappa^2 I_11, omega_theta^2 I_22),  f_kappa = 5 Hz, f_theta = 10 Hz

``E`` follows Wright & Cooper: each stiffness gives its own degree of freedom the nominal
frequency; the inertia coupling moves the coupled wind-off modes to 4.997 and 10.024 Hz.
The pitch aerodynamic-stiffness coefficient ``f_p`` defaults to ``1/6``, the value of the
Wright & Cooper program listing that yields the flutter speed of about 182 m/s at 9.1 Hz
this scenario is built around; integrating strip theory for a spanwise-uniform pitch gives
``f_p = 1/2`` instead, which lowers the flutter speed to about 154 m/s at 8.1 Hz
(``pitch_stiffness_factor=0.5``). Structural damping ``D_s`` is modal (ratio
``structural_damping`` on both wind-off modes); it defaults to zero as in Wright & Cooper,
since 1 % would already raise the flutter speed to about 200 m/s, beyond the ramp.

Excitation: turbulence, a spanwise-uniform vertical gust velocity ``w_g`` (upward, white,
one-sided PSD ``gust_psd``, default 0.01 (m/s)^2/Hz, i.e. 1 m/s rms up to 100 Hz) adding the
angle of attack ``w_g / V`` to every strip; its lift and its moment about the flexural axis
give the right-hand side above.
Measurement: the wing-tip displacement (or acceleration) at the chord position
``x = sensor_chord * c`` (default the trailing edge), ``z = s kappa + (x - x_f) theta``,
plus white noise of ``noise`` times the noise-free rms. ``second_sensor_chord`` adds a second
sensor at that chord fraction (``sensors["response_2"]``, a second column of ``simulate``'s
CSV): the same run seen elsewhere on the chord, with its own noise (a leading-edge sensor sees
the flap mode, a trailing-edge one the pitch mode).

Scenario ``flutter``: airspeed ramps linearly from 170 to 185 m/s over 300 s at 200 Hz
(22 samples per period of the 9 Hz flutter mode). The pitch mode loses its damping and goes
unstable at the flutter speed; past it the response grows, but slowly (damping ratio
-0.14 % at 185 m/s), by about e^2 by the end of the ramp. Truth columns: 0 flap, 1 pitch;
``meta`` gives ``flutter_speed_m_s``, ``flutter_frequency_hz`` and ``flutter_mode`` (the
column that goes unstable), found by root-finding on the eigenvalues of the linear model.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from gateway.errors import UsageError

from . import Simulation, _lti, check_common, finish

SEMI_SPAN_M = 7.5
CHORD_M = 2.0
MASS_PER_AREA_KG_M2 = 100.0
FLEXURAL_AXIS = 0.48  # x_f / c
ECCENTRICITY = FLEXURAL_AXIS - 0.25  # e
LIFT_CURVE_SLOPE = 2 * np.pi  # a_w, per radian
AIR_DENSITY_KG_M3 = 1.225
PITCH_DAMPING_DERIVATIVE = -1.2  # M_thetadot
FLAP_FREQ_HZ = 5.0
PITCH_FREQ_HZ = 10.0
#: Airspeeds along the ramp are rounded to 1 mm/s.
AIRSPEED_DECIMALS = 3
#: Highest airspeed searched for the flutter speed.
FLUTTER_SEARCH_MAX_M_S = 300.0


def _inertia():
    s, c, m, xf = SEMI_SPAN_M, CHORD_M, MASS_PER_AREA_KG_M2, FLEXURAL_AXIS * CHORD_M
    i_kk = m * s**3 * c / 3
    i_kt = m * s**2 / 2 * (c**2 / 2 - c * xf)
    i_tt = m * s * (c**3 / 3 - c**2 * xf + c * xf**2)
    return np.array([[i_kk, i_kt], [i_kt, i_tt]])


def system(airspeeds, *, pitch_stiffness_factor=1 / 6, structural_damping=0.0):
    """Continuous-time ``(A, B)`` (batched over ``airspeeds``, m/s) with the gust as input."""
    s, c, e, aw = SEMI_SPAN_M, CHORD_M, ECCENTRICITY, LIFT_CURVE_SLOPE
    V = np.asarray(airspeeds, dtype=float)[:, None, None]
    rho = AIR_DENSITY_KG_M3
    inertia = _inertia()
    stiffness = np.diag([(2 * np.pi * FLAP_FREQ_HZ) ** 2 * inertia[0, 0],
                         (2 * np.pi * PITCH_FREQ_HZ) ** 2 * inertia[1, 1]])
    omega2, phi = scipy.linalg.eigh(stiffness, inertia)  # mass-normalised wind-off modes
    damping_s = inertia @ phi @ np.diag(2 * structural_damping * np.sqrt(omega2)) @ phi.T @ inertia
    b_aero = np.array([[c * s**3 * aw / 6, 0.0],
                       [-e * c**2 * s**2 * aw / 4, -(c**3) * s * PITCH_DAMPING_DERIVATIVE / 8]])
    c_aero = np.array([[0.0, c * s**2 * aw / 4],
                       [0.0, -pitch_stiffness_factor * e * c**2 * s * aw]])
    gust = c * s * aw * np.array([[-s / 4], [e * c / 2]])
    return _lti.state_matrices(inertia, rho * V * b_aero + damping_s,
                               rho * V**2 * c_aero + stiffness, rho * V * gust)


def _tracked(airspeeds, **model):
    """Modal eigenvalues along ``airspeeds``, columns in wind-off order (flap, pitch).

    The path is started at zero airspeed so that the columns are identified with the
    wind-off modes.
    """
    start = np.linspace(0.0, airspeeds[0], 50, endpoint=False)
    A, _ = system(np.concatenate([start, airspeeds]), **model)
    return _lti.track_modes(A)[start.size :]


def flutter_point(**model):
    """``(speed_m_s, frequency_hz, mode)`` where a mode's damping first crosses zero.

    Damping is scanned on a 0.5 m/s grid up to ``FLUTTER_SEARCH_MAX_M_S`` and the crossing
    refined by Brent's method on the eigenvalues of the linear model; ``(nan, nan, -1)`` if
    no mode goes unstable in that range (or before a mode stops oscillating).
    """
    grid = np.arange(0.0, FLUTTER_SEARCH_MAX_M_S + 0.25, 0.5)
    # Search only while both modes oscillate (static divergence ends the modal picture).
    A, _ = system(grid, **model)
    oscillatory = (np.linalg.eigvals(A).imag > 0).sum(axis=1) == 2
    if not oscillatory.all():
        grid = grid[: np.argmin(oscillatory)]
    lam = _tracked(grid, **model)
    _, zeta = _lti.modal_parameters(lam)
    # Without structural damping the wind-off damping is zero (either sign in floating
    # point), so a crossing is a change from positive to non-positive.
    crossing = np.argwhere((zeta[:-1] > 0) & (zeta[1:] <= 0))
    if crossing.size == 0:
        return float("nan"), float("nan"), -1
    below, mode = crossing[0]

    def mode_eigenvalue(v):
        A, _ = system([v], **model)
        candidates = np.linalg.eigvals(A[0])
        return candidates[np.argmin(np.abs(candidates - lam[below, mode]))]

    speed = brentq(lambda v: _lti.modal_parameters(mode_eigenvalue(v))[1], grid[below],
                   grid[below + 1], xtol=1e-9)
    freq, _ = _lti.modal_parameters(mode_eigenvalue(speed))
    return float(speed), float(freq), int(mode)


def _check_wing(name, v_values, sensor_chord, structural_damping, pitch_stiffness_factor,
                second_sensor_chord=None):
    if not all(v >= 0 for v in v_values):
        raise UsageError(f"{name}: airspeeds must be non-negative, got {v_values!r}")
    if not 0 <= sensor_chord <= 1:
        raise UsageError(f"{name}: sensor_chord must be in [0, 1], got {sensor_chord!r}")
    if second_sensor_chord is not None and not 0 <= second_sensor_chord <= 1:
        raise UsageError(f"{name}: second_sensor_chord must be in [0, 1], got {second_sensor_chord!r}")
    if not 0 <= structural_damping < 1:
        raise UsageError(
            f"{name}: structural_damping must be in [0, 1), got {structural_damping!r}")
    if not pitch_stiffness_factor > 0:
        raise UsageError(
            f"{name}: pitch_stiffness_factor must be positive, got {pitch_stiffness_factor!r}")


#: The name of a second sensor's response (Simulation.sensors; a column of ``simulate``'s CSV).
SECOND_SENSOR = "response_2"


def _fly(name, fs, airspeed, seed, noise, output, gust_psd, sensor_chord, structural_damping,
         pitch_stiffness_factor, meta_extra=None, second_sensor_chord=None) -> Simulation:
    """The wing flown along the per-sample ``airspeed`` (m/s), turbulence-excited; with
    ``second_sensor_chord``, a second sensor at that chord fraction (same span) too."""
    model = {"pitch_stiffness_factor": pitch_stiffness_factor,
             "structural_damping": structural_damping}
    levels, which = _lti.quantise(airspeed, AIRSPEED_DECIMALS)
    try:
        freq, damping = _lti.modal_parameters(_tracked(levels, **model))
    except ValueError as exc:
        raise UsageError(f"{name}: {exc}") from None
    A, B = system(levels, **model)
    chords = [sensor_chord] + ([] if second_sensor_chord is None else [second_sensor_chord])
    sensor = np.array([[SEMI_SPAN_M, (c - FLEXURAL_AXIS) * CHORD_M] for c in chords])
    rng = np.random.default_rng(seed)
    signal = _lti.respond(A, B, which, sensor if len(chords) > 1 else sensor[0], fs=fs, psd=gust_psd,
                          noise=noise, output=output, rng=rng)
    sensors = {}
    if len(chords) > 1:
        signal, sensors = signal[:, 0], {SECOND_SENSOR: signal[:, 1]}
    speed, flutter_freq, mode = flutter_point(**model)
    wind_off, _ = _lti.modal_parameters(_tracked(np.zeros(1), **model)[0])
    meta = {
        "flutter_speed_m_s": speed,
        "flutter_frequency_hz": flutter_freq,
        "flutter_mode": mode,
        "mode_names": ("flap", "pitch"),
        "wind_off_freq_hz": tuple(float(f) for f in wind_off),
        "air_density_kg_m3": AIR_DENSITY_KG_M3,
        "structural_damping": structural_damping,
        "pitch_stiffness_factor": pitch_stiffness_factor,
        "gust_psd_m2_s2_hz": gust_psd,
        "sensor_chord": sensor_chord,
        "second_sensor_chord": second_sensor_chord,
        "noise": noise,
        "output": output,
        "seed": seed,
        **(meta_extra or {}),
    }
    return finish(name, fs, signal, freq[which], damping[which],
                  {"airspeed_m_s": levels[which]}, meta, sensors)


def flutter(fs=200.0, duration=300.0, seed=0, noise=0.05, output="displacement",
            v_start=170.0, v_end=185.0, gust_psd=0.01, sensor_chord=1.0,
            structural_damping=0.0, pitch_stiffness_factor=1 / 6, second_sensor_chord=None) -> Simulation:
    """Airspeed ramp ``v_start`` -> ``v_end`` (m/s) over ``duration``, turbulence-excited."""
    n = check_common(fs=fs, duration=duration, seed=seed, noise=noise, output=output,
                     psd=gust_psd)
    _check_wing("flutter", (v_start, v_end), sensor_chord, structural_damping, pitch_stiffness_factor,
                second_sensor_chord)
    t = np.arange(n) / fs
    return _fly("flutter", fs, v_start + (v_end - v_start) * t / duration, seed, noise, output,
                gust_psd, sensor_chord, structural_damping, pitch_stiffness_factor,
                second_sensor_chord=second_sensor_chord)


#: The test points of ``flutter-steps`` (m/s), each held for a dwell, then a ramp to V_END.
TEST_POINTS_M_S = (140.0, 150.0, 160.0, 170.0, 175.0, 178.0)
STEPS_V_END_M_S = 186.0


def flutter_steps(fs=200.0, duration=280.0, seed=0, noise=0.05, output="displacement",
                  test_points=TEST_POINTS_M_S, v_end=STEPS_V_END_M_S, gust_psd=0.01,
                  sensor_chord=1.0, structural_damping=0.0, pitch_stiffness_factor=1 / 6,
                  second_sensor_chord=None) -> Simulation:
    """A flight-test sequence: each of ``test_points`` (m/s) held for an equal dwell, then a
    ramp from the last one to ``v_end`` in the time of one dwell (into flutter for the
    default wing). ``meta`` adds ``test_points_m_s`` and ``dwell_s``."""
    n = check_common(fs=fs, duration=duration, seed=seed, noise=noise, output=output,
                     psd=gust_psd)
    points = tuple(float(v) for v in test_points)
    if not points:
        raise UsageError("flutter-steps: at least one test point is needed")
    _check_wing("flutter-steps", (*points, v_end), sensor_chord, structural_damping, pitch_stiffness_factor,
                second_sensor_chord)
    dwell = duration / (len(points) + 1)
    t = np.arange(n) / fs
    k = np.minimum((t // dwell).astype(int), len(points))
    airspeed = np.where(k < len(points), np.asarray(points)[np.minimum(k, len(points) - 1)],
                        points[-1] + (v_end - points[-1]) * (t - len(points) * dwell) / dwell)
    return _fly("flutter-steps", fs, airspeed, seed, noise, output, gust_psd, sensor_chord,
                structural_damping, pitch_stiffness_factor,
                {"test_points_m_s": points, "dwell_s": dwell}, second_sensor_chord)
