"""A daemon's loop stalled by a loaded machine, over real loopback UDP: feedback that arrived
during the stall is feedback, not a watchdog timeout.

When the loop wakes, the datagram is read and the wait's timer has expired in the same pass;
if the timer won, the daemon would declare the robot lost (a fault, a retract in contact)
while the robot was there all along.
"""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import Callable, Coroutine
from typing import Any

import numpy as np
import pytest

from forceplan.adapters.egm import RobotSession
from forceplan.adapters.egm.transport import EgmSensorEndpoint

pytestmark = pytest.mark.integration


async def _stalled_waits(rounds: int = 5) -> list[bool]:
    """Each round: wait 50 ms for feedback, the robot sends at once, the loop stalls 200 ms."""
    got: list[bool] = []
    async with await EgmSensorEndpoint.open("127.0.0.1", 0) as sensor:
        robot = RobotSession()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for k in range(rounds):
                waiter = asyncio.create_task(sensor.next_feedback(timeout=0.05))
                await asyncio.sleep(0)  # the wait has begun
                feedback = robot.build_feedback(
                    k * 0.004,
                    joints=np.zeros(6),
                    tcp_position=[0.5, 0, 1],
                    tcp_quaternion=[1, 0, 0, 0],
                )
                sock.sendto(feedback, sensor.local_address)
                time.sleep(
                    0.2
                )  # the loop's thread is descheduled, the datagram waits in the kernel
                got.append(await waiter is not None)
    return got


def _loops() -> list[Callable[[Coroutine[Any, Any, list[bool]]], list[bool]]]:
    loops: list[Callable[[Coroutine[Any, Any, list[bool]]], list[bool]]] = [asyncio.run]
    try:
        import uvloop
    except ImportError:
        return loops
    return [*loops, uvloop.run]


@pytest.mark.parametrize("run", _loops(), ids=lambda run: run.__module__)
def test_feedback_that_arrived_during_a_stall_is_not_a_timeout(
    run: Callable[[Coroutine[Any, Any, list[bool]]], list[bool]],
) -> None:
    assert run(_stalled_waits()) == [True] * 5
