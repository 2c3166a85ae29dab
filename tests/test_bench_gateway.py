"""``bench-gateway``: a brief run must be loss-free and give one estimate per frame (speed not checked)."""

from __future__ import annotations

import re

import pytest

from gateway.cli import main
from gateway.cli.bench_gateway import measure, run_bus_alone


def test_every_path_is_loss_free_and_complete():
    (frames, end, _), results, alone = measure(seconds=4.0, modes=(10.0, 20.0), repeats=1, timeout=30.0)
    assert alone > 0
    assert len(frames) > 800
    assert set(results) == {"direct", "direct + CSV", "virtual", "virtual, pre-queued"}
    for name, r in results.items():
        assert r.frames == len(frames), name
        assert r.processed == len(frames), name
        assert r.estimates == len(frames), name  # no retune in flight: one estimate per output
        assert r.lost == 0 and r.e2e_errors == 0 and r.frame_errors == 0, name
        assert r.published == 2 * len(frames), name  # ModalResultA + B per estimate
        assert r.ok and r.rate > 0


def test_command_prints_rates_and_profile(capsys):
    rc = main(["bench-gateway", "--seconds", "2", "--repeats", "1", "--profile", "on", "--top", "5",
               "--timeout", "30"])
    assert rc == 0
    out = capsys.readouterr().out
    for path in ("direct", "direct + CSV", "virtual", "virtual, pre-queued"):
        assert f"\n  {path} " in out
    assert "E2E lost 0, errors 0, frame errors 0" in out
    assert "profile of the direct path" in out and "the C call (mgw_channel_filtered)" in out
    assert "virtual bus alone, pre-queued" in out and "the node on the bus runs at" in out


@pytest.mark.parametrize("every", [1, 3])
def test_bus_alone_sends_what_the_node_sends(every):
    """The bus-alone reference carries the same frames as the node's pre-queued run."""
    (frames, end, _), results, _ = measure(seconds=3.0, modes=(10.0, 20.0), repeats=1, timeout=30.0,
                                           publish_every=every)
    seconds, sent = run_bus_alone(frames, end, True, every)
    assert seconds > 0 and sent == results["virtual, pre-queued"].published > 0
    assert run_bus_alone(frames, end, False)[1] == 0


def test_paced_sender_reports_drops_not_failure(capsys):
    # an rx queue of 1 frame at a high rate: the sender drops frames; the run still ends cleanly
    rc = main(["bench-gateway", "--seconds", "2", "--repeats", "1", "--no-virtual", "--profile", "off",
               "--rate", "200000", "--rx-queue", "1", "--timeout", "30"])
    assert rc == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "paced 200000/s" in x)
    found = re.search(r"estimates (\d+)/(\d+), handled (\d+), dropped by the sender (\d+)", line)
    assert found, line
    estimates, total, handled, dropped = map(int, found.groups())
    assert dropped > 0 and handled + dropped == total  # every frame is handled or counted as dropped
    assert estimates <= handled < total


def test_publish_every_thins_the_published_results_only():
    (frames, _, _), results, alone = measure(seconds=4.0, modes=(10.0, 20.0), repeats=1, timeout=30.0,
                                             virtual=False, publish_every=3)
    assert alone is None  # the bus alone is measured with the virtual paths only
    r = results["direct"]
    assert r.estimates == len(frames) and r.lost == 0
    per_mode = [sum(1 for m in frames if m.arbitration_id == 0x200 + k) for k in range(2)]
    assert r.published == sum(2 * -(-n // 3) for n in per_mode)  # 1st, 4th, 7th ... of each mode
    assert r.bus_rate > r.rate


def test_find_rate_brackets_a_loss_free_rate():
    from gateway.cli.bench_gateway import find_rate, make_frames
    from gateway.config import TrackerConfig

    frames, end = make_frames(1000.0, [10.0, 20.0], 3.0, seed=1)
    configs = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]
    # A queue of 512 frames absorbs any stall of a loaded machine at 500 frames/s (1 s of
    # frames); no in-process sender keeps 1e6 frames/s.
    rate, tried = find_rate(frames, end, configs, True, 30.0, rx_queue=512, low=500.0, high=1e6, steps=4)
    assert tried[0] == (500.0, True)
    assert 500.0 <= rate < 1e6 and len(tried) == 5
    assert any(not ok for _, ok in tried)
    assert all(ok for r, ok in tried if r <= rate)  # bisection: every rate up to the answer passed
