"""The estimate record both engines return: one row per decimated instant of one mode."""

from __future__ import annotations

import numpy as np

#: Fields of an estimate, as in the kernel's ``mgw_estimate``.
ESTIMATE_DTYPE = np.dtype(
    [
        ("index", np.uint64),
        ("freq_hz", np.float64),
        ("damping", np.float64),
        ("freq_sigma_hz", np.float64),
        ("damping_sigma", np.float64),
        ("wavelet_freq_hz", np.float64),
        ("status", np.uint32),
    ]
)

