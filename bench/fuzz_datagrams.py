"""Hostile EGM datagrams for the fuzz benchmark, built with the real codec and protobuf schema.

`hostile_pool(rng, n, side)` gives `n` datagrams aimed at one side of EGM: "robot" datagrams
(EgmRobot-shaped, for the daemon, the sensor side) or "sensor" datagrams (EgmSensor-shaped,
for the sim, the robot side). The kinds and their shares are in `KINDS`; every valid message
carries a random seqno, so no two in a row from one socket ever look like a robot's stream.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from forceplan.adapters.egm import (
    MAX_DATAGRAM,
    MciState,
    MotorState,
    RobotFeedback,
    SensorCommand,
    encode_robot,
    encode_sensor,
)
from forceplan.adapters.egm import egm_pb2 as pb

Rng = np.random.Generator
MAX_UDP = 65507  # the largest UDP payload over IPv4

# kind -> share of the datagrams
KINDS: dict[str, float] = {
    "random_bytes": 0.25,
    "mutated": 0.25,  # a valid message with bytes flipped, inserted or removed
    "truncated": 0.15,  # a valid message cut short
    "non_finite": 0.10,  # a valid message with NaN or ±inf in a double
    "wrong_type": 0.05,  # the other side's message
    "plausible": 0.10,  # valid and sane (a robot ready for motion / a joint target)
    "implausible": 0.095,  # valid, but motors off / MCI error (robot), far out joints (sensor)
    "huge": 0.005,  # over MAX_DATAGRAM, up to the largest UDP payload
}


def _seqno(rng: Rng) -> int:
    return int(rng.integers(0, 2**32))


def _robot(rng: Rng, *, ready: bool = True) -> bytes:
    motors = MotorState.ON if ready else MotorState(int(rng.integers(0, 3)) % 3 or 2)
    mci = MciState.RUNNING if ready else MciState(int(rng.integers(1, 3)))
    return encode_robot(
        RobotFeedback(
            seqno=_seqno(rng),
            time_ms=int(rng.integers(0, 2**32)),
            joints=rng.uniform(-3.0, 3.0, 6),
            tcp_position=rng.uniform(-2.0, 2.0, 3),
            tcp_quaternion=np.array([1.0, 0.0, 0.0, 0.0]),
            motor_state=motors,
            mci_state=mci,
            measured_force=rng.normal(0.0, 20.0, 6),
        )
    )


def _sensor(rng: Rng, spread: float = 0.5) -> bytes:
    return encode_sensor(
        SensorCommand(
            seqno=_seqno(rng),
            time_ms=int(rng.integers(0, 2**32)),
            joints=rng.uniform(-spread, spread, 6),
            joint_speeds=rng.uniform(-1.0, 1.0, 6),
        )
    )


def _valid(rng: Rng, side: str) -> bytes:
    return _robot(rng) if side == "robot" else _sensor(rng)


def _mutated(rng: Rng, side: str) -> bytes:
    data = bytearray(_valid(rng, side))
    for _ in range(int(rng.integers(1, 9))):
        where = int(rng.integers(0, len(data)))
        what = int(rng.integers(0, 3))
        if what == 0:
            data[where] = int(rng.integers(0, 256))
        elif what == 1:
            data.insert(where, int(rng.integers(0, 256)))
        elif len(data) > 1:
            del data[where]
    return bytes(data)


def _non_finite(rng: Rng, side: str) -> bytes:
    bad = float(rng.choice([np.nan, np.inf, -np.inf]))
    if side == "robot":
        robot = pb.EgmRobot.FromString(_robot(rng))
        robot.feedBack.joints.joints[int(rng.integers(0, 6))] = bad
        return robot.SerializeToString()
    sensor = pb.EgmSensor.FromString(_sensor(rng))
    sensor.planned.joints.joints[int(rng.integers(0, 6))] = bad
    return sensor.SerializeToString()


def _huge(rng: Rng, side: str) -> bytes:
    size = int(np.exp(rng.uniform(np.log(MAX_DATAGRAM + 1), np.log(MAX_UDP))))
    head = _valid(rng, side)
    return head + rng.integers(0, 256, size - len(head), dtype=np.uint8).tobytes()


MAKERS: dict[str, Callable[[Rng, str], bytes]] = {
    "random_bytes": lambda rng, side: rng.integers(
        0, 256, int(rng.integers(0, 1500)), dtype=np.uint8
    ).tobytes(),
    "mutated": _mutated,
    "truncated": lambda rng, side: (lambda d: d[: int(rng.integers(0, len(d)))])(_valid(rng, side)),
    "non_finite": _non_finite,
    "wrong_type": lambda rng, side: _sensor(rng) if side == "robot" else _robot(rng),
    "plausible": _valid,
    "implausible": lambda rng, side: (
        _robot(rng, ready=False) if side == "robot" else _sensor(rng, 30.0)
    ),
    "huge": _huge,
}


def hostile_pool(rng: Rng, n: int, side: str) -> tuple[list[bytes], dict[str, int]]:
    """`n` shuffled hostile datagrams for `side` ("robot" or "sensor") and the count per kind."""
    if side not in ("robot", "sensor"):
        raise ValueError(f"side must be 'robot' or 'sensor', got {side!r}")
    names = list(KINDS)
    shares = np.array([KINDS[name] for name in names])
    counts = rng.multinomial(n, shares / shares.sum())
    pool: list[bytes] = []
    for name, count in zip(names, counts, strict=True):
        pool += [MAKERS[name](rng, side) for _ in range(int(count))]
    order = rng.permutation(len(pool))
    return [pool[i] for i in order], {name: int(c) for name, c in zip(names, counts, strict=True)}
