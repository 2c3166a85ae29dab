"""CsvSink: rows written one by one (batched) give the same file as the same rows written at
once, and the same text as the plain per-row format, across batch boundaries."""

from __future__ import annotations

import numpy as np

from gateway.results import ROW_DTYPE
from gateway.sinks import CsvSink


def _rows(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = np.zeros(n, dtype=ROW_DTYPE)
    rows["time_s"] = np.cumsum(rng.uniform(0.001, 0.02, n))
    rows["mode"] = rng.integers(0, 3, n)
    for name in ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "wavelet_freq_hz"):
        rows[name] = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 4, n)
    rows["freq_hz"][::97] = np.inf
    rows["damping"][::89] = np.nan
    rows["status"] = rng.integers(0, 0x3FF, n)
    return rows


def test_write_and_write_rows_give_the_same_file(tmp_path):
    rows = _rows(2 * CsvSink.BATCH + 77)
    one, many = tmp_path / "one.csv", tmp_path / "many.csv"
    with CsvSink(str(one)) as sink:
        for r in rows:
            sink.write(*r.tolist())
        assert sink.rows == len(rows)
    with CsvSink(str(many)) as sink:
        sink.write_rows(rows)
    assert one.read_bytes() == many.read_bytes()
    header, *lines = one.read_text().splitlines()
    assert len(lines) == len(rows)
    for line, r in zip(lines, rows):  # numpy scalars format as Python numbers do
        t, m, f, z, sf, sz, fw, st = (r[name] for name in ROW_DTYPE.names)
        assert line == (f"{t:.9f},{int(m)},{f:.10g},{z:.10g},{sf:.10g},{sz:.10g},{fw:.10g},{int(st)}")


def test_mixed_writes_keep_their_order_and_abort_leaves_nothing(tmp_path):
    rows = _rows(30, seed=1)
    path = tmp_path / "mixed.csv"
    with CsvSink(str(path)) as sink:
        for r in rows[:10]:
            sink.write(*r.tolist())
        sink.write_rows(rows[10:20])
        for r in rows[20:]:
            sink.write(*r.tolist())
    with CsvSink(str(tmp_path / "all.csv")) as sink:
        sink.write_rows(rows)
    assert path.read_bytes() == (tmp_path / "all.csv").read_bytes()
    try:
        with CsvSink(str(tmp_path / "aborted.csv")) as sink:
            sink.write(*rows[0].tolist())
            raise RuntimeError("stop")
    except RuntimeError:
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["all.csv", "mixed.csv"]


def test_write_rows_gives_numpys_savetxt_text_with_and_without_channels(tmp_path):
    """The rows' text is what numpy.savetxt makes of them with the same formats (an
    independent formatter, and what write_rows used before), the channel name appended."""
    import io

    from gateway.results import EXTRA_COLUMNS, RESULT_COLUMNS
    from gateway.sinks import HEADER

    rows = _rows(3 * CsvSink.BATCH + 5, seed=2)
    text = io.StringIO()
    np.savetxt(text, np.column_stack([rows[c] for c in RESULT_COLUMNS + EXTRA_COLUMNS]),
               fmt=CsvSink.FORMATS, delimiter=",")
    plain = tmp_path / "plain.csv"
    with CsvSink(str(plain)) as sink:
        sink.write_rows(rows)
    assert plain.read_text() == HEADER + text.getvalue()
    names = ["accel_x", "strain 2"]
    channel = np.arange(len(rows)) % 2
    both = tmp_path / "channels.csv"
    with CsvSink(str(both), channels=names) as sink:
        sink.write_rows(rows, channel)
    header, *lines = both.read_text().splitlines()
    assert header + "\n" == HEADER[:-1] + ",channel\n"
    assert lines == [f"{line},{names[c]}" for line, c in zip(text.getvalue().splitlines(), channel)]
