"""One contract for every robot link, run against EGM/UDP and zenoh (real loopback sockets).

Each subclass supplies the link and a robot side speaking that link's wire. The contract:
no session -> nothing sent and feedback times out; robot state in (SI, force included, robot
time in seconds, a session epoch); targets out once the robot has been heard; newest state
wins; a restarted robot is a new epoch with a `session_started` event and continuous time;
bad payloads are counted, never raised, and the link keeps working; open/close idempotent.
"""

from __future__ import annotations

import asyncio
import contextlib
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator
from typing import Any

import numpy as np
import pytest
import zenoh

from forceplan.adapters.egm.messages import RobotFeedback, SensorCommand
from forceplan.adapters.egm.session import RobotSession
from forceplan.adapters.egm.transport import EgmRobotEndpoint
from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh.config import SessionSettings, open_session
from forceplan.adapters.zenoh.robot_codec import decode_target, encode_feedback
from forceplan.service.core.robot import ArmTarget, RobotState
from forceplan.service.runtime.links import LinkSettings, RobotLink, make_link
from tests.integration.zenoh_procs import free_port

pytestmark = pytest.mark.integration
JOINTS = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6])
FORCE = np.array([1.0, 2.0, -9.5, 0.01, 0.02, 0.03])
TCP = np.array([0.9, 0.0, 0.5])
QUAT = np.array([0.0, 0.0, 1.0, 0.0])


class RobotSide(ABC):
    @abstractmethod
    async def open(self) -> None: ...

    @abstractmethod
    def send_feedback(self, joints: np.ndarray[Any, Any], force: np.ndarray[Any, Any]) -> None: ...

    @abstractmethod
    def send_raw(self, data: bytes) -> None: ...

    @abstractmethod
    def restart(self) -> None:
        """Start a new robot session (seqno from 0, the robot's clock from 0)."""

    @abstractmethod
    async def next_target(self, timeout: float) -> SensorCommand | None: ...

    @abstractmethod
    async def close(self) -> None: ...


class LinkContract(ABC):
    """Subclass per link as `Test<Name>LinkContract`; it supplies `make()`."""

    @abstractmethod
    def make(self) -> tuple[RobotLink, RobotSide]: ...

    @pytest.fixture
    async def pair(self) -> AsyncIterator[tuple[RobotLink, RobotSide]]:
        link, robot = self.make()
        await link.open()
        await link.open()  # idempotent
        await robot.open()
        yield link, robot
        await robot.close()
        await link.close()
        await link.close()  # idempotent

    async def _heard(self, link: RobotLink, robot: RobotSide) -> RobotState:
        """Feed like a robot (every 10 ms) until the link returns a state."""
        for _ in range(500):
            robot.send_feedback(JOINTS, FORCE)
            state = await link.next_state(0.01)
            if state is not None:
                return state
        raise AssertionError("no feedback through the link within 5 s")

    async def _target(self, link: RobotLink, robot: RobotSide, send: Any) -> SensorCommand:
        for _ in range(100):
            assert send() is True
            target = await robot.next_target(0.05)
            if target is not None:
                return target
        raise AssertionError("no target reached the robot within 5 s")

    async def test_no_session_no_send_and_feedback_times_out(
        self, pair: tuple[RobotLink, RobotSide]
    ) -> None:
        link, _robot = pair
        assert await link.next_state(0.2) is None
        assert link.send(_target(JOINTS, None)) is False

    async def test_state_in_with_force(self, pair: tuple[RobotLink, RobotSide]) -> None:
        link, robot = pair
        state = await self._heard(link, robot)
        np.testing.assert_allclose(state.joints, JOINTS, atol=1e-9)
        assert state.wrench is not None
        np.testing.assert_allclose(state.wrench, FORCE, atol=1e-6)
        assert state.epoch == 1 and state.motors_on
        assert [e.kind for e in link.take_events()][:1] == ["session_started"]

    async def test_targets_out_once_heard(self, pair: tuple[RobotLink, RobotSide]) -> None:
        link, robot = pair
        await self._heard(link, robot)
        speeds = np.full(6, 0.05)
        target = await self._target(link, robot, lambda: link.send(_target(JOINTS, speeds)))
        assert target.joints is not None and target.joint_speeds is not None
        np.testing.assert_allclose(target.joints, JOINTS, atol=1e-9)
        np.testing.assert_allclose(target.joint_speeds, speeds, atol=1e-9)

    async def test_a_restarted_robot_is_a_new_epoch(
        self, pair: tuple[RobotLink, RobotSide]
    ) -> None:
        link, robot = pair
        for _ in range(5):  # a session some cycles long, then the restart (seqno from 0)
            first = await self._heard(link, robot)
        link.take_events()
        robot.restart()
        state = await self._heard(link, robot)
        for _ in range(20):  # states sent before the restart may still be in flight
            if state.epoch != first.epoch:
                break
            state = await self._heard(link, robot)
        assert state.epoch == first.epoch + 1
        assert state.t > first.t  # robot time stays continuous across sessions
        assert "session_started" in [e.kind for e in link.take_events()]

    async def test_newest_feedback_wins_and_is_returned_once(
        self, pair: tuple[RobotLink, RobotSide]
    ) -> None:
        link, robot = pair
        first = await self._heard(link, robot)
        for _ in range(3):
            robot.send_feedback(JOINTS + 0.01, FORCE)
        await asyncio.sleep(0.3)
        newest = await link.next_state(1.0)
        assert newest is not None and newest.t > first.t
        np.testing.assert_allclose(newest.joints, JOINTS + 0.01, atol=1e-9)
        assert await link.next_state(0.2) is None  # nothing newer

    async def test_bad_payloads_counted_not_raised(self, pair: tuple[RobotLink, RobotSide]) -> None:
        link, robot = pair
        await self._heard(link, robot)
        for junk in (b"", b"\xc1\xff", b"\x00" * 40, b"\x93\x01\x02\x03"):
            robot.send_raw(junk)
        await asyncio.sleep(0.3)
        assert await link.next_state(0.2) is None
        assert sum(link.drops().values()) >= 3, link.drops()
        assert (await self._heard(link, robot)).joints is not None  # still works


# ------------------------------------------------------------------------ EGM over UDP


class EgmRobot(RobotSide):
    def __init__(self, port: int) -> None:
        self.port = port
        self.endpoint: EgmRobotEndpoint | None = None
        self.session = RobotSession()
        self.loop_time = 0.0

    async def open(self) -> None:
        self.endpoint = await EgmRobotEndpoint.open(
            ("127.0.0.1", self.port), local_host="127.0.0.1", session=self.session
        )

    def send_feedback(self, joints: np.ndarray[Any, Any], force: np.ndarray[Any, Any]) -> None:
        assert self.endpoint is not None
        self.loop_time += 0.004
        data = self.session.build_feedback(
            self.loop_time, joints=joints, tcp_position=TCP, tcp_quaternion=[1, 0, 0, 0],
            measured_force=force,
        )  # fmt: skip
        self.endpoint.send_feedback(data)

    def send_raw(self, data: bytes) -> None:
        assert self.endpoint is not None
        self.endpoint.send_feedback(data)

    def restart(self) -> None:
        self.session.restart()
        self.loop_time = 0.0

    async def next_target(self, timeout: float) -> SensorCommand | None:
        assert self.endpoint is not None
        return await self.endpoint.next_command(timeout)

    async def close(self) -> None:
        if self.endpoint is not None:
            self.endpoint.close()


class TestEgmLinkContract(LinkContract):
    def make(self) -> tuple[RobotLink, RobotSide]:
        port = _free_udp_port()
        link = make_link("egm", LinkSettings("cell1", "rob1", "127.0.0.1", port))
        return link, EgmRobot(port)


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


# ------------------------------------------------------------------------ zenoh


class ZenohRobot(RobotSide):
    """A robot side on the zenoh link's key space (what forceplan.sim_robot.zenoh_robot does)."""

    def __init__(self, endpoint: str) -> None:
        self.endpoint = endpoint
        self.session: zenoh.Session | None = None
        self.seqno = 0
        self.targets: asyncio.Queue[bytes] = asyncio.Queue()
        self._stack = contextlib.ExitStack()

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        session = open_session(SessionSettings(mode="peer", connect=[self.endpoint]))
        self.session = self._stack.enter_context(session)
        self.publisher = session.declare_publisher(keys.feedback_key("cell1", "rob1"))

        def on_target(sample: zenoh.Sample) -> None:
            loop.call_soon_threadsafe(self.targets.put_nowait, sample.payload.to_bytes())

        self.subscriber = session.declare_subscriber(keys.target_key("cell1", "rob1"), on_target)

    def send_feedback(self, joints: np.ndarray[Any, Any], force: np.ndarray[Any, Any]) -> None:
        feedback = RobotFeedback(
            seqno=self.seqno, time_ms=4 * self.seqno, joints=joints, tcp_position=TCP,
            tcp_quaternion=np.array([1.0, 0, 0, 0]), measured_force=force,
        )  # fmt: skip
        self.seqno += 1
        self.publisher.put(encode_feedback(feedback))

    def send_raw(self, data: bytes) -> None:
        self.publisher.put(data)

    def restart(self) -> None:
        self.seqno = 0

    async def next_target(self, timeout: float) -> SensorCommand | None:
        try:
            payload = await asyncio.wait_for(self.targets.get(), timeout)
        except TimeoutError:
            return None
        return decode_target(payload)

    async def close(self) -> None:
        self._stack.close()


class TestPoseModeEgmLink:
    async def test_pose_targets_out(self) -> None:
        port = _free_udp_port()
        link = make_link(
            "egm", LinkSettings("cell1", "rob1", "127.0.0.1", port, command_mode="pose")
        )
        robot = EgmRobot(port)
        await link.open()
        await robot.open()
        try:
            await LinkContract._heard(TestEgmLinkContract(), link, robot)
            pose = await LinkContract._target(
                TestEgmLinkContract(), link, robot, lambda: link.send(_target(JOINTS, None))
            )
            assert pose.position is not None and pose.quaternion is not None
            np.testing.assert_allclose(pose.position, TCP, atol=1e-9)
            np.testing.assert_allclose(np.abs(pose.quaternion), np.abs(QUAT), atol=1e-9)
        finally:
            await robot.close()
            await link.close()


def _target(joints: np.ndarray[Any, Any], speeds: np.ndarray[Any, Any] | None) -> ArmTarget:
    return ArmTarget(joints, speeds, TCP, QUAT, None)


class TestZenohLinkContract(LinkContract):
    def make(self) -> tuple[RobotLink, RobotSide]:
        port = free_port()
        link = make_link("zenoh", LinkSettings("cell1", "rob1", "127.0.0.1", port))
        return link, ZenohRobot(f"tcp/127.0.0.1:{port}")
