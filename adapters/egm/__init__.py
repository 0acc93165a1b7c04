"""ABB EGM (Externally Guided Motion) adapter: schema, SI codec, sans-I/O sessions, transports.

See ``docs/CONTRACTS.md`` (forceplan.adapters.egm). Units are converted only in :mod:`.codec`.
"""

from forceplan.adapters.egm.codec import (
    MAX_DATAGRAM,
    EgmDecodeError,
    EgmError,
    decode_robot,
    decode_sensor,
    encode_robot,
    encode_sensor,
)
from forceplan.adapters.egm.messages import (
    MciState,
    MotorState,
    RapidState,
    RobotFeedback,
    SensorCommand,
)
from forceplan.adapters.egm.session import (
    CommandReceived,
    Dropped,
    Duplicate,
    EgmEvent,
    FeedbackReceived,
    Reordered,
    RobotSession,
    SensorSession,
    SequenceGap,
    SessionLost,
    SessionStarted,
    Stale,
)

__all__ = [
    "MAX_DATAGRAM",
    "CommandReceived",
    "Dropped",
    "Duplicate",
    "EgmDecodeError",
    "EgmError",
    "EgmEvent",
    "FeedbackReceived",
    "MciState",
    "MotorState",
    "RapidState",
    "Reordered",
    "RobotFeedback",
    "RobotSession",
    "SensorCommand",
    "SensorSession",
    "SequenceGap",
    "SessionLost",
    "SessionStarted",
    "Stale",
    "decode_robot",
    "decode_sensor",
    "encode_robot",
    "encode_sensor",
]
