"""ABB EGM (Externally Guided Motion) adapter: schema, SI codec, sans-I/O sessions, transports.

See ``docs/CONTRACTS.md`` (adapters.egm). Units are converted only in :mod:`.codec`.
"""

from adapters.egm.codec import (
    MAX_DATAGRAM,
    EgmDecodeError,
    EgmError,
    decode_robot,
    decode_sensor,
    encode_robot,
    encode_sensor,
)
from adapters.egm.messages import MciState, MotorState, RapidState, RobotFeedback, SensorCommand

__all__ = [
    "MAX_DATAGRAM",
    "EgmDecodeError",
    "EgmError",
    "MciState",
    "MotorState",
    "RapidState",
    "RobotFeedback",
    "SensorCommand",
    "decode_robot",
    "decode_sensor",
    "encode_robot",
    "encode_sensor",
]
