"""Flutter margin of a mode pair (Zimmerman & Weissenburger), computed by the C kernel
(csrc/mgw_flutter.c; the formula and its conditions are in csrc/mgw_flutter.h).

:func:`margin` takes two modes' estimates (frequency in Hz, damping ratio, and the covariance
of the two) and returns the margin F in (rad/s)^4 with its one-sigma uncertainty, or None when
F is not defined (the pair's summed decay rate is not positive: the pair is unstable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import UsageError

try:
    from ._mgw_kernel import ffi, lib
except ImportError:  # pragma: no cover - only without the compiled kernel
    ffi = lib = None


@dataclass(frozen=True)
class ModeEstimate:
    """One mode of the pair: f (Hz), zeta, and the covariance of (f, zeta)."""

    freq_hz: float
    damping: float
    freq_sigma_hz: float = 0.0
    damping_sigma: float = 0.0
    cov_fz: float = 0.0  # Hz; 0 when the estimator does not give it


@dataclass(frozen=True)
class Margin:
    value: float  # F, (rad/s)^4
    sigma: float  # one standard deviation


def _fill(c, m: ModeEstimate) -> None:
    c.freq_hz, c.damping, c.cov_fz = m.freq_hz, m.damping, m.cov_fz
    c.var_f, c.var_z = m.freq_sigma_hz ** 2, m.damping_sigma ** 2


def margin(a: ModeEstimate, b: ModeEstimate) -> Margin | None:
    """F of the pair and its sigma; None where F is not defined (beta1 + beta2 <= 0).

    Raises UsageError for an input the margin has no meaning for (f not positive and finite,
    |zeta| >= 1, a negative or non-finite variance)."""
    if lib is None:  # pragma: no cover
        raise RuntimeError("the C kernel is not built")
    ca, cb = ffi.new("mgw_flutter_mode *"), ffi.new("mgw_flutter_mode *")
    _fill(ca, a)
    _fill(cb, b)
    value, sigma = ffi.new("mgw_real *"), ffi.new("mgw_real *")
    rc = lib.mgw_flutter_margin(ca, cb, value, sigma)
    if rc == lib.MGW_FLUTTER_UNDEFINED:
        return None
    if rc != lib.MGW_FLUTTER_OK:
        raise UsageError(f"no flutter margin for modes {a} and {b}: f must be positive and finite, "
                         f"|damping| < 1, sigmas finite")
    return Margin(float(value[0]), float(sigma[0]))


@dataclass(frozen=True)
class Prediction:
    """Where a fit of y against x reaches 0 beyond the last test point, with its 95 % interval
    (``hi`` is inf when the band's upper edge never reaches 0)."""

    root: float
    lo: float
    hi: float
    chi2: float
    coef: tuple = ()  # y = c0 + c1 u + c2 u^2, u = (x - x_last) / x_span
    x_last: float = 0.0
    x_span: float = 1.0

    def fitted(self, x):
        """The fitted y at ``x``."""
        u = (np.asarray(x, dtype=float) - self.x_last) / self.x_span
        c0, c1, c2 = self.coef
        return c0 + u * (c1 + u * c2)


def extrapolate(x, y, sigma) -> Prediction | None:
    """The weighted quadratic extrapolation of csrc/mgw_flutter.h (``mgw_flutter_extrapolate``)
    of test points (x, y +- sigma) to y = 0; None where the fit does not reach 0."""
    x, y, sigma = (np.asarray(v, dtype=float).ravel() for v in (x, y, sigma))
    n = len(x)
    if not (len(y) == len(sigma) == n):
        raise ValueError("x, y and sigma must have the same length")
    if not 3 <= n <= lib.MGW_FLUTTER_MAX_POINTS:
        raise UsageError(f"an extrapolation needs 3 to {lib.MGW_FLUTTER_MAX_POINTS} test points, got {n}")
    pts = ffi.new("mgw_flutter_point[]", n)
    for k in range(n):
        pts[k].x, pts[k].y, pts[k].sigma = x[k], y[k], sigma[k]
    out = ffi.new("mgw_flutter_prediction *")
    rc = lib.mgw_flutter_extrapolate(pts, n, out)
    if rc == lib.MGW_FLUTTER_UNDEFINED:
        return None
    if rc != lib.MGW_FLUTTER_OK:
        raise UsageError("test points must be finite with positive sigmas")
    return Prediction(float(out.root), float(out.lo), float(out.hi), float(out.chi2),
                      tuple(float(c) for c in out.c), float(out.x_last), float(out.x_span))


def speed_from_pressure(q: float, density: float) -> float:
    """Airspeed (m/s) of dynamic pressure ``q`` (Pa) at ``density`` (kg/m^3); inf stays inf."""
    return math.sqrt(2.0 * q / density) if math.isfinite(q) else math.inf


# ----------------------------------------------------------------------------- the monitor
#: The header of a flutter monitor's output (``modal-gateway flutter --out``).
FLUTTER_COLUMNS = ("time_s", "airspeed_m_s", "method", "margin", "margin_sigma", "flutter_speed_m_s",
                   "flutter_speed_lo_m_s", "flutter_speed_hi_m_s", "level")
METHODS = ("zw", "damping")  # csrc: MGW_MONITOR_ZW, MGW_MONITOR_DAMPING
LEVELS = ("none", "advisory", "warning")  # csrc: MGW_LEVEL_*
#: Levels and test points: csrc/mgw_flutter_monitor.h (``warning`` when the predicted speed's
#: lower bound is within 5 % of the current airspeed, or the margin's 3-sigma lower bound
#: reaches 0, or the pair is unstable; ``advisory`` within 10 %).
DEFAULT_DENSITY = 1.225  # kg/m^3, sea level ISA


@dataclass(frozen=True)
class TestPoint:
    """The end of one dwell at constant airspeed: each mode of the pair's last valid estimate
    of the dwell's second half."""

    time_s: float
    airspeed_m_s: float
    modes: tuple  # (ModeEstimate, ModeEstimate): the pair, in --pair order

    def pressure(self, density: float) -> float:
        return 0.5 * density * self.airspeed_m_s ** 2


@dataclass(frozen=True)
class Update:
    """One monitor row: a method's margin and prediction after a test point."""

    time_s: float
    airspeed_m_s: float
    method: str
    margin: float | None
    margin_sigma: float | None
    speed: float | None
    speed_lo: float | None
    speed_hi: float | None
    level: str

    def csv_fields(self) -> list[str]:
        def num(v):
            return "" if v is None else repr(float(v)) if math.isfinite(v) else "inf"

        return [repr(self.time_s), repr(self.airspeed_m_s), self.method, num(self.margin), num(self.margin_sigma),
                num(self.speed), num(self.speed_lo), num(self.speed_hi), self.level]


def read_airspeed(path: str, density: float = DEFAULT_DENSITY) -> tuple[np.ndarray, np.ndarray]:
    """(time_s, airspeed_m_s) of a CSV with a header naming ``time_s`` and ``airspeed_m_s``
    or ``dynamic_pressure_pa`` (other columns, e.g. a simulation's truth, are ignored)."""
    try:
        with open(path, "r", encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
            body = fh.read()
    except OSError as exc:
        raise UsageError(f"--airspeed {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise UsageError(f"--airspeed {path}: not a text CSV file") from None
    if "time_s" not in header or not ({"airspeed_m_s", "dynamic_pressure_pa"} & set(header)):
        raise UsageError(f"--airspeed {path}: the header must name time_s and airspeed_m_s or "
                         f"dynamic_pressure_pa (it is {','.join(header)[:120]})")
    rows = [line for line in body.splitlines() if line.strip()]
    t, v = np.empty(len(rows)), np.empty(len(rows))
    ti = header.index("time_s")
    col = "airspeed_m_s" if "airspeed_m_s" in header else "dynamic_pressure_pa"
    vi = header.index(col)
    for k, line in enumerate(rows):
        words = line.split(",")
        try:
            t[k], v[k] = float(words[ti]), float(words[vi])
        except (IndexError, ValueError):
            raise UsageError(f"--airspeed {path}, line {k + 2}: not a number in {col} or time_s") from None
        if not (math.isfinite(t[k]) and math.isfinite(v[k]) and v[k] >= 0):
            raise UsageError(f"--airspeed {path}, line {k + 2}: time and {col} must be finite, {col} >= 0")
    if len(t) < 2:
        raise UsageError(f"--airspeed {path}: fewer than two rows")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise UsageError(f"--airspeed {path}, line {bad[0] + 3}: time does not increase "
                         f"({t[bad[0]]:g} then {t[bad[0] + 1]:g} s)")
    if col == "dynamic_pressure_pa":
        v = np.sqrt(2.0 * v / density)
    return t, v


#: FlutterSettings.pair for "the pair estimator's two modes, wherever the node puts them"
#: (``--flutter-pair pair``; with ``run --mode auto`` they are known after the scan).
ON_PAIR = "pair"


@dataclass(frozen=True)
class FlutterSettings:
    """A live flutter monitor's settings (the gateway node's, ``run --flutter-pair``)."""

    pair: tuple | str  # (I, J): the two mode indices; or ON_PAIR
    dwell_s: float = 20.0
    density: float = DEFAULT_DENSITY
    methods: tuple = METHODS

    def fill(self, cfg) -> None:
        """Write them into an ``mgw_flutter_monitor_config`` (its other fields as they are)."""
        cfg.dwell_s, cfg.density = self.dwell_s, self.density
        cfg.methods = sum(1 << METHODS.index(m) for m in set(self.methods))


class Monitor:
    """The live flutter monitor of csrc/mgw_flutter_monitor.h over one mode pair: feed each
    pair mode's rows and the airspeed samples (each stream in time order; the airspeed may lead
    the estimates, as on a bus), and collect the test points and the updates after each one."""

    def __init__(self, dwell_s: float, density: float = DEFAULT_DENSITY, methods=METHODS, sensors: int = 1):
        if lib is None:  # pragma: no cover
            raise RuntimeError("the C kernel is not built")
        if not 1 <= sensors <= lib.MGW_MONITOR_MAX_SENSORS:
            raise UsageError(f"flutter monitor: {sensors} sensors (channels); it takes 1 .. "
                             f"{lib.MGW_MONITOR_MAX_SENSORS}")
        cfg = ffi.new("mgw_flutter_monitor_config *")
        lib.mgw_flutter_monitor_config_default(cfg)
        FlutterSettings((0, 1), dwell_s, density, tuple(methods)).fill(cfg)
        cfg.sensors = sensors
        self._mon = ffi.new("mgw_flutter_monitor *")
        if lib.mgw_flutter_monitor_init(self._mon, cfg) != lib.MGW_MONITOR_OK:
            raise UsageError(f"flutter monitor: dwell {dwell_s!r} s and density {density!r} kg/m^3 "
                             f"must be positive and finite, methods one of {METHODS}")
        self._est = ffi.new("mgw_flutter_mode *")
        self.points: list[TestPoint] = []
        self.updates: list[Update] = []
        self._taken = 0

    @property
    def stats(self):
        return self._mon.stats

    def estimate(self, which: int, time_s: float, est: ModeEstimate | None, sensor: int = 0) -> None:
        """One row of the pair's mode ``which`` (0 or 1) from ``sensor``; ``est`` None: no
        valid estimate."""
        if est is not None:
            _fill(self._est, est)
        lib.mgw_flutter_monitor_estimate_sensor(self._mon, which, sensor, time_s,
                                                self._est if est is not None else ffi.NULL)
        self._collect()

    def airspeed(self, time_s: float, airspeed_m_s: float) -> None:
        lib.mgw_flutter_monitor_airspeed(self._mon, time_s, airspeed_m_s)
        self._collect()

    def finish(self, t_end: float) -> None:
        lib.mgw_flutter_monitor_finish(self._mon, t_end)
        self._collect()

    def _collect(self) -> None:
        mon = self._mon
        new = mon.stats.points - self._taken
        for k in range(new):  # the newest ``new`` points of the ring, oldest first
            self.points.append(_point_of(mon.points[(mon.first + mon.n_points - new + k) % lib.MGW_MONITOR_MAX_POINTS]))
        self._taken = mon.stats.points
        self.updates.extend(update_of(mon.out[k]) for k in range(mon.n_out))


def ring_points(mon) -> list[TestPoint]:
    """The test points a C ``mgw_flutter_monitor`` holds (its newest MGW_MONITOR_MAX_POINTS),
    oldest first."""
    return [_point_of(mon.points[(mon.first + k) % lib.MGW_MONITOR_MAX_POINTS]) for k in range(mon.n_points)]


def _point_of(p) -> TestPoint:
    return TestPoint(float(p.time_s), float(p.airspeed), tuple(_estimate_of(p.modes[j]) for j in range(2)))


def _none(v) -> float | None:
    return None if math.isnan(v) else float(v)


def _estimate_of(c) -> ModeEstimate:
    return ModeEstimate(float(c.freq_hz), float(c.damping), math.sqrt(c.var_f), math.sqrt(c.var_z), float(c.cov_fz))


def update_of(u) -> Update:
    """The Update of a C ``mgw_flutter_update``."""
    return Update(float(u.time_s), float(u.airspeed), METHODS[u.method], _none(u.margin), _none(u.margin_sigma),
                  _none(u.speed), _none(u.speed_lo), _none(u.speed_hi), LEVELS[u.level])


def monitor(rows: np.ndarray, t_air: np.ndarray, v_air: np.ndarray, pair: tuple[int, int], dwell: float,
            methods=METHODS, density: float = DEFAULT_DENSITY, channels=None) -> Monitor:
    """The monitor over a tracked run (results ``rows``) and its airspeed record: the rows of
    the pair's modes and the airspeed samples fed as a bus would bring them (each airspeed
    sample before the estimates later than the sample before it), then the end of the stream
    at the results' last time. Its ``points``, ``updates`` and ``stats.skipped`` (dwells
    without a valid estimate of both modes in their second half) are the result.

    ``channels`` (one name per row, gateway.results.read_channels): the pair tracked on
    several sensors; each is a sensor of the monitor, in order of first appearance, and each
    test point takes, per mode, the sensor's estimate with the smallest damping variance."""
    if not len(rows):
        raise UsageError("the results file has no rows")
    modes = sorted(set(int(m) for m in np.unique(rows["mode"])))
    for m in pair:
        if m not in modes:
            raise UsageError(f"--pair: mode {m} was not tracked (the results have modes "
                             f"{', '.join(map(str, modes))})")
    t0, t1 = float(rows["time_s"].min()), float(rows["time_s"].max())
    if t_air[0] > t0 or t_air[-1] < t1:
        raise UsageError(f"--airspeed covers {t_air[0]:g} .. {t_air[-1]:g} s, the results "
                         f"{t0:g} .. {t1:g} s")
    sensors = None
    if channels is not None:
        names = list(dict.fromkeys(channels))
        if len(names) > lib.MGW_MONITOR_MAX_SENSORS:
            raise UsageError(f"the results have {len(names)} channels; the flutter monitor takes at most "
                             f"{lib.MGW_MONITOR_MAX_SENSORS}")
        index = {name: k for k, name in enumerate(names)}
        sensors = np.array([index[c] for c in channels], dtype=int)
        for name in names:
            for m in pair:
                if not np.any((sensors == index[name]) & (rows["mode"] == m)):
                    raise UsageError(f"--pair: mode {m} was not tracked on channel {name}")
    mon = Monitor(dwell, density, methods, sensors=1 if sensors is None else int(sensors.max()) + 1)
    return replay(rows, t_air, v_air, pair, mon, sensors)


def replay(rows: np.ndarray, t_air: np.ndarray, v_air: np.ndarray, pair: tuple[int, int], mon: Monitor,
           sensors: np.ndarray | None = None) -> Monitor:
    """Feed ``mon`` the rows of the pair's modes (each row's sensor from ``sensors``, else 0)
    and the airspeed samples as a bus brings them (each airspeed sample before the estimates
    later than the sample before it), then the end of the stream at the results' last time;
    no checks (see :func:`monitor`)."""
    from .config import INVALID_MASK

    sel = np.flatnonzero(np.isin(rows["mode"], pair))
    sel = sel[np.argsort(rows["time_s"][sel], kind="stable")]
    keys = np.concatenate(([-np.inf], np.asarray(t_air[:-1], dtype=float)))
    fed = 0
    for i in sel:
        r = rows[i]
        t = float(r["time_s"])
        due = int(np.searchsorted(keys, t, side="left"))
        while fed < due:
            mon.airspeed(float(t_air[fed]), float(v_air[fed]))
            fed += 1
        valid = (int(r["status"]) & INVALID_MASK) == 0
        mon.estimate(pair.index(int(r["mode"])), t,
                     ModeEstimate(float(r["freq_hz"]), float(r["damping"]), float(r["freq_sigma_hz"]),
                                  float(r["damping_sigma"])) if valid else None,
                     0 if sensors is None else int(sensors[i]))
    while fed < len(t_air):
        mon.airspeed(float(t_air[fed]), float(v_air[fed]))
        fed += 1
    mon.finish(float(rows["time_s"].max()) if len(rows) else 0.0)
    return mon


def prediction_text(u: Update, truth: float | None = None) -> str:
    """An update's prediction as people read it: ``no prediction``, or the speed with its 95 %
    interval (and, given the true flutter speed, its error)."""
    if u.speed is None:
        return "no prediction"
    hi = "inf" if not math.isfinite(u.speed_hi) else f"{u.speed_hi:.1f}"
    err = "" if truth is None else f"{100 * (u.speed - truth) / truth:+.1f} %, "
    return f"{u.speed:.1f} m/s ({err}95 %: {u.speed_lo:.1f} .. {hi})"


def margin_text(u: Update) -> str:
    """What the level rests on, as people read it: the flutter margin's one sigma as a share
    of it (the 3-sigma rule warns from a third on), or the damping and its sigma in %."""
    if u.margin is None:
        return "margin undefined" if u.method == "zw" else "no damping"
    if u.margin_sigma is None:
        return ""
    if u.method == "zw":
        return f"F +- {100 * u.margin_sigma / abs(u.margin):.0f} %" if u.margin else "F = 0"
    return f"damping {100 * u.margin:.2f} +- {100 * u.margin_sigma:.2f} %"


def write_updates(target, updates: list[Update], staged_plot=None) -> None:
    """The monitor's rows (FLUTTER_COLUMNS) to ``target`` (gateway.output.Target), written
    through a temporary file; ``staged_plot`` (an AtomicFile drawn before) is committed with
    it, or dropped with it if the rows cannot be written."""
    from .output import AtomicFile

    staged = AtomicFile(target)
    try:
        staged.fh.write(",".join(FLUTTER_COLUMNS) + "\n")
        for u in updates:
            staged.fh.write(",".join(u.csv_fields()) + "\n")
    except BaseException:
        staged.abort()
        if staged_plot is not None:
            staged_plot.abort()
        raise
    staged.commit()
    if staged_plot is not None:
        staged_plot.commit()
