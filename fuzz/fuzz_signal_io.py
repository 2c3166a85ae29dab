"""atheris harness: the CLI's signal input parsing (gateway.signal_io) on arbitrary text.

``_parse_csv`` and ``read_signal`` (on a temporary file, as CSV and as .npy) must either
return a finite 1-D float64 array or raise UsageError (one clear line for the CLI); any
other exception is a finding.
"""

import os
import sys
import tempfile

import atheris

with atheris.instrument_imports():
    import numpy as np

    from gateway.errors import UsageError
    from gateway.signal_io import _parse_csv, read_signal

TMP = tempfile.mkdtemp(prefix="fuzz-signal-io-")


def check(values):
    assert isinstance(values, np.ndarray) and values.ndim == 1 and values.dtype == np.float64


def TestOneInput(data: bytes) -> None:
    fdp = atheris.FuzzedDataProvider(data)
    kind = fdp.ConsumeIntInRange(0, 2)
    raw = fdp.ConsumeBytes(fdp.remaining_bytes())
    try:
        if kind == 0:
            text = raw.decode("utf-8", errors="surrogateescape")
            check(_parse_csv(text, "fuzz")[0])
            return
        path = os.path.join(TMP, "in.npy" if kind == 2 else "in.csv")
        with open(path, "wb") as f:
            f.write(raw)
        values = read_signal(path)
        check(values)
        assert np.all(np.isfinite(values)) and values.size > 0
    except UsageError as exc:
        assert "\n" not in str(exc).strip(), repr(exc)


if __name__ == "__main__":
    atheris.Setup(sys.argv, TestOneInput)
    atheris.Fuzz()
