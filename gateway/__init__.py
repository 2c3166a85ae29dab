"""Real-time modal-parameter tracker and HIL gateway over CAN and serial."""

__version__ = "0.1.0"
