"""ATI Net F/T over RDT: codec, sans-I/O client session and box, thin asyncio client.

See ``/work/shared/NETFT.md`` for the protocol facts. Counts become SI only in :mod:`.codec`.
The daemon reads a box through :class:`NetFtSource` (asyncio) or drives a
:class:`NetFtSession` itself; the simulator serves one with :class:`RdtBox`.
"""

from forceplan.adapters.netft.box import STATUS_SATURATED, BoxSample, RdtBox
from forceplan.adapters.netft.codec import (
    RDT_PORT,
    RECORD_SIZE,
    Calibration,
    Command,
    RdtDecodeError,
    RdtRecord,
    RdtRequest,
    build_request,
    decode_records,
    decode_request,
    encode_record,
    encode_records,
)
from forceplan.adapters.netft.session import NetFtSession, SessionConfig, WrenchSample
from forceplan.adapters.netft.transport import NetFtSource

__all__ = [
    "RDT_PORT",
    "RECORD_SIZE",
    "STATUS_SATURATED",
    "BoxSample",
    "Calibration",
    "Command",
    "NetFtSession",
    "NetFtSource",
    "RdtBox",
    "RdtDecodeError",
    "RdtRecord",
    "RdtRequest",
    "SessionConfig",
    "WrenchSample",
    "build_request",
    "decode_records",
    "decode_request",
    "encode_record",
    "encode_records",
]
