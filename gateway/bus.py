"""``INTERFACE:CHANNEL`` strings -> python-can buses (every python-can interface works)."""

from __future__ import annotations

import can

from .errors import UsageError

#: Interfaces whose channel may contain colons (so only the first colon splits).
EXAMPLES = "virtual:demo, socketcan:vcan0, slcan:/dev/pts/3, udp_multicast:239.74.163.2, pcan:PCAN_USBBUS1"


def parse_spec(spec: str) -> tuple[str, str]:
    interface, sep, channel = spec.partition(":")
    if not sep or not interface or not channel:
        raise UsageError(f"bus must be INTERFACE:CHANNEL (e.g. {EXAMPLES}), got {spec!r}")
    return interface, channel


def open_bus(spec: str, bitrate: int | None = None, fd: bool = False, **kwargs) -> can.BusABC:
    """Open the bus ``spec`` with python-can; one clear UsageError if it cannot be opened."""
    interface, channel = parse_spec(spec)
    if interface not in can.VALID_INTERFACES:
        raise UsageError(f"unknown CAN interface {interface!r}; python-can knows: "
                         f"{', '.join(sorted(can.VALID_INTERFACES))}")
    options = dict(kwargs)
    if interface == "slcan":
        options.setdefault("bitrate", bitrate or 500000)
        options.setdefault("timeout", 0.05)
    elif bitrate is not None:
        options["bitrate"] = bitrate
    if interface == "virtual":
        options.setdefault("receive_own_messages", False)
    if fd:
        options["fd"] = True
    try:
        return can.Bus(interface=interface, channel=channel, **options)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise UsageError(f"cannot open {spec}: {exc}") from None
