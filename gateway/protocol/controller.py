"""What a CAN controller's error frame says: bus-off, error passive, overflow, ...

python-can delivers a controller's error reports as error frames (``is_error_frame``), in
the encoding of Linux SocketCAN's ``linux/can/error.h``: the error classes are bits of the
arbitration ID, the details are in the data bytes (byte 1: controller state, bytes 6 and 7:
the transmit and receive error counters). :func:`controller_error` decodes one into a
:class:`ControllerError`; the gateway node counts its classes and treats a bus-off as the
end of fresh data on every mode (see ``GatewayNode``).

Only error frames are decoded: a data frame gives None.
"""

from __future__ import annotations

from dataclasses import dataclass

import can

#: Error classes of the arbitration ID (linux/can/error.h), in bit order.
ERROR_CLASSES = (
    (0x001, "tx_timeout"),
    (0x002, "lost_arbitration"),
    (0x004, "controller"),
    (0x008, "protocol_violation"),
    (0x010, "transceiver"),
    (0x020, "no_ack"),
    (0x040, "bus_off"),
    (0x080, "bus_error"),
    (0x100, "restarted"),
    (0x200, "error_counters"),
)
#: Controller states of data byte 1, with the "controller" class (linux/can/error.h).
CONTROLLER_STATES = (
    (0x01, "rx_overflow"),
    (0x02, "tx_overflow"),
    (0x04, "rx_warning"),
    (0x08, "tx_warning"),
    (0x10, "rx_passive"),
    (0x20, "tx_passive"),
    (0x40, "back_to_active"),
)
_BUS_OFF, _CONTROLLER, _COUNTERS = 0x040, 0x004, 0x200


@dataclass(frozen=True)
class ControllerError:
    """One decoded error frame."""

    classes: tuple[str, ...]  # ERROR_CLASSES names set in the ID, in bit order
    states: tuple[str, ...]  # CONTROLLER_STATES names set in byte 1 (with "controller")
    tx_errors: int | None = None  # transmit error counter (with "error_counters")
    rx_errors: int | None = None  # receive error counter

    @property
    def bus_off(self) -> bool:
        """The controller has left the bus: nothing is received or sent until it restarts."""
        return "bus_off" in self.classes

    def events(self) -> tuple[str, ...]:
        """The classes and controller states, for counting (``error_counters`` is a value,
        not an event, and is left out)."""
        return tuple(c for c in self.classes if c != "error_counters") + self.states


def controller_error(msg: can.Message) -> ControllerError | None:
    """Decode an error frame (None for any other frame). Short data gives no details."""
    if not msg.is_error_frame:
        return None
    ident = msg.arbitration_id
    data = bytes(msg.data or b"")
    classes = tuple(name for bit, name in ERROR_CLASSES if ident & bit)
    states: tuple[str, ...] = ()
    if ident & _CONTROLLER and len(data) > 1:
        states = tuple(name for bit, name in CONTROLLER_STATES if data[1] & bit)
    tx = rx = None
    if ident & _COUNTERS and len(data) > 7:
        tx, rx = data[6], data[7]
    return ControllerError(classes, states, tx, rx)
