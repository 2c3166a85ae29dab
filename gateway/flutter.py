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
METHODS = ("zw", "damping")
#: Levels: ``warning`` when the predicted speed's lower bound is within WARNING_FRACTION of the
#: current airspeed, or the margin's 3-sigma lower bound reaches 0 (or the pair is already
#: unstable); ``advisory`` within ADVISORY_FRACTION.
WARNING_FRACTION, ADVISORY_FRACTION = 0.05, 0.10
DEFAULT_DENSITY = 1.225  # kg/m^3, sea level ISA
#: Airspeed that counts as constant within a dwell: this fraction of it, or STEADY_ABS m/s.
STEADY_FRACTION, STEADY_ABS = 0.002, 0.2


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


def _dwells(t: np.ndarray, v: np.ndarray, dwell: float) -> list[tuple[int, int]]:
    """Index ranges [a, b] of runs at constant airspeed lasting at least ``dwell`` s."""
    out, a = [], 0
    for k in range(1, len(t) + 1):
        if k < len(t) and abs(v[k] - v[a]) <= max(STEADY_FRACTION * v[a], STEADY_ABS):
            continue
        if t[k - 1] - t[a] >= dwell:
            out.append((a, k - 1))
        a = k
    return out


def test_points(rows: np.ndarray, t_air: np.ndarray, v_air: np.ndarray, pair: tuple[int, int],
                dwell: float) -> tuple[list[TestPoint], int]:
    """The test points of a run (results ``rows``, the airspeed record): one per dwell of at
    least ``dwell`` s at constant airspeed, taken at its end, and the number of dwells
    skipped because a mode of the pair has no valid estimate in the dwell's second half."""
    from .config import INVALID_MASK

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
    valid = (rows["status"] & INVALID_MASK) == 0
    points, skipped = [], 0
    for a, b in _dwells(t_air, v_air, dwell):
        start, end = float(t_air[a]), float(t_air[b])
        half = start + 0.5 * (end - start)
        chosen = []
        for m in pair:
            sel = np.flatnonzero(valid & (rows["mode"] == m) & (rows["time_s"] >= half) & (rows["time_s"] <= end))
            if not sel.size:
                break
            r = rows[sel[-1]]
            chosen.append(ModeEstimate(float(r["freq_hz"]), float(r["damping"]), float(r["freq_sigma_hz"]),
                                       float(r["damping_sigma"])))
        if len(chosen) < 2:
            skipped += 1
            continue
        points.append(TestPoint(min(end, t1), float(np.mean(v_air[a:b + 1])), tuple(chosen)))
    return points, skipped


def _level(airspeed: float, value: float | None, sigma: float | None, lo_speed: float | None) -> str:
    if value is None or (sigma is not None and value - 3.0 * sigma <= 0):
        return "warning"
    if lo_speed is not None and lo_speed <= (1.0 + WARNING_FRACTION) * airspeed:
        return "warning"
    if lo_speed is not None and lo_speed <= (1.0 + ADVISORY_FRACTION) * airspeed:
        return "advisory"
    return "none"


def monitor(points: list[TestPoint], methods=METHODS, density: float = DEFAULT_DENSITY) -> list[Update]:
    """After each test point, one Update per method using the points so far only.

    ``zw``: the pair's margin against dynamic pressure, extrapolated to 0 (csrc/mgw_flutter.h).
    ``damping``: each mode's damping against airspeed, extrapolated to 0; the lower predicted
    speed of the two, its mode's damping in the margin fields."""
    out: list[Update] = []
    zw_pts: list[tuple[float, float, float]] = []
    for k, p in enumerate(points):
        v = p.airspeed_m_s
        if "zw" in methods:
            m = margin(*p.modes)
            speed = lo = hi = None
            if m is not None and m.sigma > 0:
                zw_pts.append((p.pressure(density), m.value, m.sigma))
            if len(zw_pts) >= 3:
                pred = extrapolate(*zip(*zw_pts))
                if pred is not None:
                    speed, lo, hi = (speed_from_pressure(x, density) for x in (pred.root, pred.lo, pred.hi))
            out.append(Update(p.time_s, v, "zw", None if m is None else m.value, None if m is None else m.sigma,
                              speed, lo, hi, _level(v, None if m is None else m.value,
                                                    None if m is None else m.sigma, lo)))
        if "damping" in methods:
            best = None  # (speed, lo, hi, mode index in the pair)
            if k >= 2:
                for j in range(2):
                    xs = [q.airspeed_m_s for q in points[:k + 1]]
                    ys = [q.modes[j].damping for q in points[:k + 1]]
                    ss = [max(q.modes[j].damping_sigma, 1e-12) for q in points[:k + 1]]
                    pred = extrapolate(xs, ys, ss)
                    if pred is not None and (best is None or pred.root < best[0]):
                        best = (pred.root, pred.lo, pred.hi, j)
            j = best[3] if best is not None else min(range(2), key=lambda i: p.modes[i].damping)
            z, sz = p.modes[j].damping, p.modes[j].damping_sigma
            speed, lo, hi = best[:3] if best is not None else (None, None, None)
            out.append(Update(p.time_s, v, "damping", z, sz, speed, lo, hi, _level(v, z, sz, lo)))
    return out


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
