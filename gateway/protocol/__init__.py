"""CAN protocol of the modal-parameter tracker: DBC, E2E protection, encode and decode.

The DBC file ``modal_gateway.dbc`` in this package is the single source of truth for the
frames; docs/protocol.md describes them.
"""

from .codec import (
    DBC_PATH,
    AckStatus,
    DecodedFrame,
    Decoder,
    Encoder,
    FrameError,
    IndexUnwrapper,
    MessageSpec,
    RescanOutcome,
    ResultStatus,
    load_database,
    message_specs,
    node_ids,
    unwrap_index,
)
from .e2e import (
    PROFILE_05,
    PROFILE_11,
    CE2EChecker,
    CheckResult,
    E2EChecker,
    E2ECounters,
    E2EProfile,
    E2EStatus,
    crc8_sae_j1850,
)

__all__ = [
    "DBC_PATH",
    "PROFILE_05",
    "PROFILE_11",
    "AckStatus",
    "CE2EChecker",
    "CheckResult",
    "DecodedFrame",
    "Decoder",
    "E2EChecker",
    "E2ECounters",
    "E2EProfile",
    "E2EStatus",
    "Encoder",
    "FrameError",
    "IndexUnwrapper",
    "MessageSpec",
    "RescanOutcome",
    "ResultStatus",
    "crc8_sae_j1850",
    "load_database",
    "message_specs",
    "node_ids",
    "unwrap_index",
]
