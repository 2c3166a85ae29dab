"""Truth files written beside a simulated signal: ``time_s,freq_hz_0,damping_0,...,<extras>``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import UsageError


@dataclass
class Truth:
    time_s: np.ndarray
    freq_hz: np.ndarray  # (n, modes)
    damping: np.ndarray  # (n, modes)
    extra: dict = field(default_factory=dict)

    def nearest_mode(self, f0: float) -> int:
        """Index of the true mode whose initial frequency is nearest to f0."""
        return int(np.argmin(np.abs(self.freq_hz[0] - f0)))

    def at(self, t: np.ndarray, mode: int) -> tuple[np.ndarray, np.ndarray]:
        """True frequency and damping of ``mode`` at times t (sample and hold)."""
        i = np.clip(np.searchsorted(self.time_s, t, side="right") - 1, 0, len(self.time_s) - 1)
        return self.freq_hz[i, mode], self.damping[i, mode]


def truth_path(signal_path: str) -> str:
    """Where ``simulate`` puts the truth of ``signal_path``."""
    base = signal_path[:-4] if signal_path.endswith(".csv") else signal_path
    return base + ".truth.csv"


def read_truth(path: str) -> Truth:
    """A truth file; UsageError (one line) if it is missing, not text or lacks the columns."""
    try:
        with open(path, "r", encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, encoding="utf-8")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise UsageError(f"cannot read truth file {path}: {str(exc).splitlines()[0] if str(exc) else exc}") from None
    col = {name: i for i, name in enumerate(header)}
    if "time_s" not in col or "freq_hz_0" not in col or "damping_0" not in col:
        raise UsageError(f"truth file {path}: expected columns time_s,freq_hz_0,damping_0,... "
                         f"(as simulate writes), got {','.join(header)[:80]}")
    if data.shape[0] == 0 or data.shape[1] != len(header):
        raise UsageError(f"truth file {path}: {data.shape[0]} rows of {data.shape[1]} values under "
                         f"{len(header)} column names")
    if not np.isfinite(data[:, col["time_s"]]).all():
        raise UsageError(f"truth file {path}: time_s is not finite everywhere")
    k = 0
    freqs, damps = [], []
    while f"freq_hz_{k}" in col and f"damping_{k}" in col:
        freqs.append(data[:, col[f"freq_hz_{k}"]])
        damps.append(data[:, col[f"damping_{k}"]])
        k += 1
    used = {"time_s"} | {f"freq_hz_{i}" for i in range(k)} | {f"damping_{i}" for i in range(k)}
    extra = {name: data[:, i] for name, i in col.items() if name not in used}
    return Truth(data[:, col["time_s"]], np.column_stack(freqs), np.column_stack(damps), extra)
