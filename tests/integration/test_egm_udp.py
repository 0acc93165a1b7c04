"""EGM over real loopback UDP sockets (127.0.0.1, port 0)."""

from __future__ import annotations

import asyncio
import socket
import time
from typing import Any

import numpy as np
import pytest

from forceplan.adapters.egm import SensorSession, SessionLost
from forceplan.adapters.egm.transport import EgmClosedError, EgmRobotEndpoint, EgmSensorEndpoint

pytestmark = pytest.mark.integration

Q = [1.0, 0.0, 0.0, 0.0]


async def robot_loop(robot: EgmRobotEndpoint, n: int, period: float = 0.004) -> None:
    """Send feedback every ``period`` s on absolute deadlines, like the controller."""
    loop = asyncio.get_running_loop()
    start = loop.time()
    for k in range(n):
        now = loop.time()
        robot.send_feedback(
            robot.session.build_feedback(
                now,
                joints=np.full(6, 0.01 * k),
                tcp_position=[0.5, 0.0, 1.0],
                tcp_quaternion=Q,
                measured_force=[0, 0, -5.0, 0, 0, 0],
            )
        )
        await asyncio.sleep(max(0.0, start + (k + 1) * period - loop.time()))


async def test_feedback_and_reply_to_source_address() -> None:
    async with await EgmSensorEndpoint.open("127.0.0.1", 0) as sensor:
        host, port = sensor.local_address[:2]
        assert port != 0
        assert not sensor.send_command(joints=np.zeros(6))  # no robot yet
        async with await EgmRobotEndpoint.open((host, port), local_host="127.0.0.1") as robot:
            task = asyncio.create_task(robot_loop(robot, 50))
            replies = 0
            seen: list[int] = []
            try:
                while len(seen) < 20:
                    fb = await sensor.next_feedback(timeout=1.0)
                    assert fb is not None
                    seen.append(fb.seqno)
                    assert fb.measured_force is not None and fb.measured_force[2] == -5.0
                    replies += sensor.send_command(joints=fb.joints + 0.1)
                cmd = await robot.next_command(timeout=1.0)
                assert cmd is not None and cmd.joints is not None
            finally:
                await task
            assert sensor.peer == robot.local_address
            assert seen == sorted(seen) and len(set(seen)) == len(seen)
            assert replies == 20
            assert robot.latest_command is not None
            assert robot.latest_command.seqno == replies - 1  # newest wins, own seqno from 0
            assert sensor.drops == {}
            assert robot.drops == {}


async def test_garbage_and_foreign_peers_are_dropped_and_loop_keeps_running() -> None:
    async with await EgmSensorEndpoint.open(
        "127.0.0.1", 0, session=SensorSession(session_timeout=5.0)
    ) as sensor:
        addr = sensor.local_address
        async with await EgmRobotEndpoint.open(addr, local_host="127.0.0.1") as robot:
            await robot_loop(robot, 3)
            assert await sensor.next_feedback(timeout=1.0) is not None
            # garbage from the robot's own address
            for junk in (b"", b"\xff\xff\xff", b"\x00" * 5000, b"hello world"):
                robot.send_feedback(junk)
            # a third socket, valid and invalid datagrams
            third = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                third.bind(("127.0.0.1", 0))
                third.sendto(b"junk", addr)
                from forceplan.adapters.egm import RobotSession

                other = RobotSession()
                third.sendto(
                    other.build_feedback(
                        0.0, joints=np.zeros(6), tcp_position=None, tcp_quaternion=None
                    ),
                    addr,
                )
                await robot_loop(robot, 5)
                fb = None
                for _ in range(5):
                    fb = await sensor.next_feedback(timeout=0.2)
                    if fb is not None and fb.seqno == 7:
                        break
                assert fb is not None and fb.seqno == 7
            finally:
                third.close()
            assert sensor.peer == robot.local_address
            drops = sensor.drops
            assert drops["foreign_peer"] == 2
            assert drops["truncated"] >= 1 and drops["oversized"] == 1
            assert sum(drops.values()) >= 5  # an empty datagram may or may not be delivered
            assert sensor.send_command(joints=np.zeros(6))
            assert await robot.next_command(timeout=1.0) is not None


async def test_session_lost_once_after_silence_and_no_timer_per_datagram(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    loop = asyncio.get_running_loop()
    session = SensorSession(session_timeout=0.2)
    async with await EgmSensorEndpoint.open("127.0.0.1", 0, session=session) as sensor:
        armed = 0
        call_at = loop.call_at

        def counting(when: float, callback: Any, *args: Any, **kwargs: Any) -> asyncio.TimerHandle:
            nonlocal armed
            armed += callback == sensor._on_timer
            return call_at(when, callback, *args, **kwargs)

        monkeypatch.setattr(loop, "call_at", counting)
        async with await EgmRobotEndpoint.open(
            sensor.local_address, local_host="127.0.0.1"
        ) as robot:
            await robot_loop(robot, 100)  # 0.4 s of feedback, twice the timeout
            last = loop.time()
            while not any(isinstance(e, SessionLost) for e in sensor.events):
                assert loop.time() - last < 5.0, "no SessionLost"
                await asyncio.sleep(0.005)
            silent = loop.time() - last
            await asyncio.sleep(0.3)
    assert sensor.received >= 90
    assert 0.1 < silent < 5.0
    assert sum(isinstance(e, SessionLost) for e in sensor.events) == 1
    assert armed < 30  # re-armed about once per timeout, not once per datagram (100)


async def test_next_feedback_timeout_and_close() -> None:
    sensor = await EgmSensorEndpoint.open("127.0.0.1", 0)
    assert await sensor.next_feedback(timeout=0.02) is None
    waiter = asyncio.create_task(sensor.next_feedback(timeout=5.0))
    await asyncio.sleep(0.01)
    sensor.close()
    sensor.close()  # idempotent
    with pytest.raises(EgmClosedError):
        await waiter
    await sensor.wait_closed()
    assert not sensor.send_command(joints=np.zeros(6))


def test_runs_on_uvloop() -> None:
    uvloop = pytest.importorskip("uvloop")

    async def main() -> None:
        async with await EgmSensorEndpoint.open("127.0.0.1", 0) as sensor:  # noqa: SIM117
            async with await EgmRobotEndpoint.open(
                sensor.local_address, local_host="127.0.0.1"
            ) as robot:
                await robot_loop(robot, 3)
                fb = await sensor.next_feedback(timeout=1.0)
                assert fb is not None
                assert sensor.send_command(joints=fb.joints)
                assert await robot.next_command(timeout=1.0) is not None

    uvloop.run(main())


async def test_each_feedback_carries_the_kernel_s_receive_time_on_the_monotonic_clock() -> None:
    """The kernel stamps the datagram when it reaches the socket: before the loop reads it,
    after the robot sent it, on the clock of `time.monotonic()` (the sim's)."""
    async with await EgmSensorEndpoint.open("127.0.0.1", 0) as sensor:
        host, port = sensor.local_address[:2]
        async with await EgmRobotEndpoint.open((host, port), local_host="127.0.0.1") as robot:
            for k in range(5):
                sent = time.monotonic()
                feedback = robot.session.build_feedback(
                    sent,
                    joints=np.full(6, 0.01 * k),
                    tcp_position=[0.5, 0.0, 1.0],
                    tcp_quaternion=Q,
                )
                robot.send_feedback(feedback)
                assert await sensor.next_feedback(timeout=1.0) is not None
                stamp, read = sensor.latest_kernel_arrival, sensor.latest_arrival_perf
                assert stamp is not None and read is not None
                assert sent - 1e-3 <= stamp <= read + 1e-3  # the clocks' conversion: µs
                assert read - stamp < 0.5
