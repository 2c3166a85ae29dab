"""Figures of a run: frequency and damping against time with 3-sigma bands (paper Fig. 5, 6, 8)."""

from __future__ import annotations

import numpy as np

from . import output
from .config import INVALID_MASK
from .errors import UsageError
from .results import ROW_DTYPE
from .truth import Truth

SIGMAS = 3.0


def plot_formats() -> dict[str, str]:
    """File suffixes matplotlib can write (without the dot) -> description."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backend_bases import FigureCanvasBase

    return FigureCanvasBase.get_supported_filetypes()


def plot_target(spec: str, option: str = "--plot", inputs=()) -> output.Target:
    """Check a plot output (gateway.output.resolve) and that its suffix names an image format."""
    target = output.resolve(spec, option, inputs=inputs)
    suffix = spec.rsplit(".", 1)[-1].lower() if "." in spec.rsplit("/", 1)[-1] else ""
    formats = plot_formats()
    if suffix not in formats:
        raise UsageError(f"{option} {spec}: give an image file name ending in one of "
                         + ", ".join("." + f for f in sorted(formats)))
    return target


def render_plot(rows: np.ndarray, target: output.Target, truth: Truth | None = None, title: str = "",
                modes_f0: list[float] | None = None) -> output.AtomicFile:
    """Draw into a staged file for ``target`` (format from its suffix) and return it
    uncommitted: the caller commits it with the other outputs, or aborts it."""
    return _staged(target, lambda fh, fmt: _draw(rows, fh, truth, title, modes_f0, fmt))


def _staged(target: output.Target, draw) -> output.AtomicFile:
    """``draw(file, format)`` into a staged file for ``target`` (format from its suffix),
    returned uncommitted; aborted if drawing fails."""
    name = target.spec.rsplit("/", 1)[-1]
    fmt = name.rsplit(".", 1)[-1].lower() if "." in name else "png"
    staged = output.AtomicFile(target, binary=True)
    try:
        draw(staged.fh, fmt)
    except BaseException:
        staged.abort()
        raise
    return staged


def plot_results(rows: np.ndarray, path, truth: Truth | None = None, title: str = "",
                 modes_f0: list[float] | None = None) -> None:
    """Draw one column per mode, frequency on top, damping (%) below, into ``path`` (a file
    name or a checked :class:`gateway.output.Target`), written atomically."""
    target = path if isinstance(path, output.Target) else output.resolve(path, "plot")
    render_plot(rows, target, truth=truth, title=title, modes_f0=modes_f0).commit()


def _finish(fig, path, title, fmt) -> None:
    """Title, layout, the file, and the figure closed: the end of every plot here."""
    import matplotlib.pyplot as plt

    if title:
        fig.suptitle(title, fontsize=10, wrap=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format=fmt)
    plt.close(fig)


def _draw(rows, path, truth, title, modes_f0, fmt=None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert rows.dtype == ROW_DTYPE
    modes = sorted(set(int(m) for m in rows["mode"])) or [0]
    fig, axes = plt.subplots(2, len(modes), figsize=(6.0 * len(modes) + 1.0, 6.5), squeeze=False,
                             sharex=True)
    for col, mode in enumerate(modes):
        r = rows[rows["mode"] == mode]
        ok = (r["status"] & INVALID_MASK) == 0
        t = r["time_s"]
        ax_f, ax_z = axes[0, col], axes[1, col]
        f, sf = np.where(ok, r["freq_hz"], np.nan), np.where(ok, r["freq_sigma_hz"], np.nan)
        z, sz = np.where(ok, r["damping"], np.nan) * 100, np.where(ok, r["damping_sigma"], np.nan) * 100
        ax_f.fill_between(t, f - SIGMAS * sf, f + SIGMAS * sf, color="tab:blue", alpha=0.25,
                          lw=0, label="3-sigma bounds")
        ax_f.plot(t, f, color="tab:blue", lw=1.0, label="estimate")
        centre = np.where(r["wavelet_freq_hz"] > 0, r["wavelet_freq_hz"], np.nan)  # 0: a pair, no filter
        if np.any(np.isfinite(centre)):
            ax_f.plot(t, centre, color="tab:red", ls="--", lw=1.0, label="wavelet centre")
        ax_z.fill_between(t, z - SIGMAS * sz, z + SIGMAS * sz, color="tab:green", alpha=0.25, lw=0,
                          label="3-sigma bounds")
        ax_z.plot(t, z, color="tab:green", lw=1.0, label="estimate")
        if truth is not None:
            f0 = modes_f0[mode] if modes_f0 else float(np.nanmedian(r["freq_hz"]))
            k = truth.nearest_mode(f0)
            ax_f.plot(truth.time_s, truth.freq_hz[:, k], color="k", lw=1.0, label="truth")
            ax_z.plot(truth.time_s, truth.damping[:, k] * 100, color="k", lw=1.0, label="truth")
        if np.any(ok):
            # Scale to the estimates, not to the wide bounds of the first seconds.
            lo, hi = np.nanpercentile(np.concatenate([f, centre]), [0.5, 99.5])
            pad = max(0.05 * hi, 0.3 * (hi - lo))
            ax_f.set_ylim(lo - pad, hi + pad)
            lo, hi = np.nanpercentile(z, [1, 99])
            pad = max(0.5, 0.3 * (hi - lo))
            ax_z.set_ylim(lo - pad, hi + pad)
        ax_z.axhline(0.0, color="0.5", lw=0.6)
        ax_f.set_title(f"mode {mode}")
        ax_f.set_ylabel("natural frequency [Hz]")
        ax_z.set_ylabel("damping ratio [%]")
        ax_z.set_xlabel("time [s]")
        ax_f.grid(alpha=0.3)
        ax_z.grid(alpha=0.3)
        ax_f.legend(loc="best", fontsize=8)
        ax_z.legend(loc="best", fontsize=8)
    _finish(fig, path, title, fmt)


def render_flutter_plot(points, updates, target: output.Target, density: float, title: str = "") -> output.AtomicFile:
    """The flutter engineer's plot, staged for ``target`` (uncommitted, as render_plot):
    against airspeed, the pair's frequencies and damping at each test point (3-sigma bars),
    and the margin with the last margin fit extrapolated to zero, the predicted flutter speed
    and its 95 % interval, and the damping method's prediction beside it."""
    return _staged(target, lambda fh, fmt: _draw_flutter(points, updates, fh, density, title, fmt))


def _draw_flutter(points, updates, path, density, title, fmt) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .flutter import extrapolate, margin, speed_from_pressure

    v = np.array([p.airspeed_m_s for p in points])
    fig, (ax_f, ax_z, ax_m) = plt.subplots(3, 1, figsize=(7.5, 9.0), sharex=True)
    for j, color in enumerate(("tab:blue", "tab:orange")):
        f = np.array([p.modes[j].freq_hz for p in points])
        sf = np.array([p.modes[j].freq_sigma_hz for p in points])
        z = np.array([p.modes[j].damping for p in points]) * 100
        sz = np.array([p.modes[j].damping_sigma for p in points]) * 100
        ax_f.errorbar(v, f, yerr=SIGMAS * sf, fmt="o-", color=color, capsize=3, label=f"pair mode {j}")
        ax_z.errorbar(v, z, yerr=SIGMAS * sz, fmt="o-", color=color, capsize=3, label=f"pair mode {j}")
    margins = [margin(*p.modes) for p in points]
    ok = [k for k, m in enumerate(margins) if m is not None and m.sigma > 0]
    if ok:
        ax_m.errorbar(v[ok], [margins[k].value for k in ok], yerr=[SIGMAS * margins[k].sigma for k in ok],
                      fmt="o", color="tab:red", capsize=3, label="flutter margin (3 sigma)")
    if len(ok) >= 3:
        q = np.array([points[k].pressure(density) for k in ok])
        pred = extrapolate(q, [margins[k].value for k in ok], [margins[k].sigma for k in ok])
        if pred is not None:
            vq = np.linspace(v.min(), speed_from_pressure(pred.root, density), 200)
            ax_m.plot(vq, pred.fitted(0.5 * density * vq ** 2), color="tab:red", lw=1.0, ls="--",
                      label="quadratic in q, extrapolated")
    last = {u.method: u for u in updates}
    for method, color in (("zw", "tab:red"), ("damping", "tab:green")):
        u = last.get(method)
        if u is None or u.speed is None:
            continue
        for ax in (ax_f, ax_z, ax_m):
            ax.axvline(u.speed, color=color, lw=1.0, ls="-" if method == "zw" else ":")
        hi = u.speed_hi if np.isfinite(u.speed_hi) else max(u.speed, v.max()) * 1.05
        ax_m.axvspan(u.speed_lo, hi, color=color, alpha=0.12,
                     label=f"{method}: {u.speed:.1f} m/s (95 %: {u.speed_lo:.1f} .. "
                           f"{'inf' if not np.isfinite(u.speed_hi) else format(u.speed_hi, '.1f')})")
    ax_m.axhline(0.0, color="0.5", lw=0.6)
    ax_z.axhline(0.0, color="0.5", lw=0.6)
    ax_f.set_ylabel("natural frequency [Hz]")
    ax_z.set_ylabel("damping ratio [%]")
    ax_m.set_ylabel("flutter margin [(rad/s)^4]")
    ax_m.set_xlabel("airspeed [m/s]")
    for ax in (ax_f, ax_z, ax_m):
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    _finish(fig, path, title, fmt)
