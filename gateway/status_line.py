"""The gateway's live status line (``demo`` on a terminal, ``run --progress``).

One line per report: the time of the newest result, the frames received, the E2E losses,
and for every mode its latest frequency and damping with their 3-sigma bounds, ``*`` when
the estimate is not valid and ``stale`` when no fresh sample has come for it.
"""

from __future__ import annotations

import sys

from .config import NODE_INVALID_MASK, STATUS_BITS

_STALE = STATUS_BITS["stale"]


def status_line(node) -> str:
    """The node's status as one line (no newline)."""
    parts = []
    for mode in sorted(node.latest):
        _, (f, z, sf, sz, _fw, status) = node.latest[mode]
        mark = "*" if status & NODE_INVALID_MASK else ""
        if status & _STALE:
            mark += " stale"
        parts.append(f"m{mode} {f:.3f}±{3 * sf:.3f} Hz {100 * z:.2f}±{300 * sz:.2f} %{mark}")
    t = max((v[0] for v in node.latest.values()), default=0.0)
    lost = node.e2e_totals().lost
    return f"t = {t:.1f} s  frames {node.stats.frames}  lost {lost}  " + "  ".join(parts)


class LiveStatus:
    """``progress`` callback of ``GatewayNode.run``: on a terminal the line is redrawn in
    place, elsewhere (a log) each report is a line of its own."""

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = 0

    def __call__(self, node) -> None:
        line = status_line(node)
        if self.tty:
            self.stream.write("\r" + line.ljust(self.width))
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the redrawn line (on a terminal)."""
        if self.tty and self.width:
            self.stream.write("\n")
            self.stream.flush()
