"""``Frame``: the ``can.Message`` the gateway's encoders build, with a cheap deep copy.

python-can's virtual bus hands every receiver its own deep copy of each frame sent
(``VirtualBus.send``), and ``can.Message.__deepcopy__`` builds that copy through
``copy.deepcopy`` of the payload bytearray and of the channel, about 10 us a frame here:
more than the gateway's whole per-frame work. A ``Frame`` is a ``can.Message`` in every
respect (same slots, same behaviour on every bus and in every log writer); only its deep
copy is written out: a new bytearray for the payload, the other fields copied as they are
(numbers, booleans, and a ``str``/``int``/``None`` channel are immutable; any other channel is
deep-copied as before). ``modal-gateway bench-gateway`` prints both copy costs side by side.
"""

from __future__ import annotations

from copy import deepcopy

import can

_IMMUTABLE_CHANNELS = (str, int, type(None))


class Frame(can.Message):
    """A ``can.Message`` whose deep copy costs a fraction of ``can.Message``'s."""

    __slots__ = ()

    @classmethod
    def classic(cls, arbitration_id: int, data: bytes) -> Frame:
        """A classic data frame with a standard ID (what ``can.Message(arbitration_id=...,
        data=..., is_extended_id=False)`` gives, built without the general constructor)."""
        msg = cls.__new__(cls)
        msg.timestamp = 0.0
        msg.arbitration_id = arbitration_id
        msg.is_extended_id = False
        msg.is_remote_frame = False
        msg.is_error_frame = False
        msg.channel = None
        msg.data = payload = bytearray(data)
        msg.dlc = len(payload)
        msg.is_fd = False
        msg.is_rx = True
        msg.bitrate_switch = False
        msg.error_state_indicator = False
        return msg

    def __deepcopy__(self, memo) -> Frame:
        new = type(self).__new__(type(self))
        new.timestamp = self.timestamp
        new.arbitration_id = self.arbitration_id
        new.is_extended_id = self.is_extended_id
        new.is_remote_frame = self.is_remote_frame
        new.is_error_frame = self.is_error_frame
        channel = self.channel
        new.channel = channel if isinstance(channel, _IMMUTABLE_CHANNELS) else deepcopy(channel, memo)
        data = self.data
        new.data = bytearray(data) if isinstance(data, (bytearray, bytes)) else deepcopy(data, memo)
        new.dlc = self.dlc
        new.is_fd = self.is_fd
        new.is_rx = self.is_rx
        new.bitrate_switch = self.bitrate_switch
        new.error_state_indicator = self.error_state_indicator
        return new
