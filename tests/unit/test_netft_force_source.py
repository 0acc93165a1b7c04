"""The daemon's Net F/T force source (`service/runtime/force_sources.py`): what a sample of the
stream becomes in the robot's state, judged as the force watchdog judges it."""

from __future__ import annotations

import asyncio

import numpy as np

from forceplan.adapters.netft import NetFtSession, RdtRecord, SessionConfig, encode_record
from forceplan.adapters.netft.session import WrenchSample
from forceplan.service.config import NetFtSourceConfig
from forceplan.service.core.robot import RobotMode, RobotState
from forceplan.service.runtime.force_sources import NetFtForce


class _Stream:
    """Stands in for the open NetFtSource: hands out one given sample."""

    def __init__(self, sample: WrenchSample) -> None:
        self.value = sample
        self.stats: dict[str, int] = {}
        self.drops: dict[str, int] = {}

    def sample(self, now: float, *, ref_time: float) -> WrenchSample:
        return self.value

    def close(self) -> None:
        pass


def _sample(age_s: float, lateness_s: float) -> WrenchSample:
    wrench = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    return WrenchSample(
        wrench=wrench, mean=wrench, count=1, rdt_sequence=1, ft_sequence=1, status=0,
        received_at=0.0, age_s=age_s, lateness_s=lateness_s, problem=None,
    )  # fmt: skip


def _apply(sample: WrenchSample) -> RobotState:
    force = NetFtForce(NetFtSourceConfig(max_age=0.05))
    force._source = _Stream(sample)  # type: ignore[assignment]
    state = RobotState(
        t=12.0, epoch=1, joints=np.zeros(6), wrench=None, motors_on=True, mode=RobotMode.RUNNING
    )

    async def run() -> RobotState:
        return force.apply(state)

    return asyncio.run(run())


def test_a_fresh_sample_gives_its_wrench_and_its_age_with_the_lateness() -> None:
    got = _apply(_sample(0.010, 0.005))
    assert got.wrench is not None and got.wrench[2] == -10.0
    assert got.wrench_problem is None and abs(got.wrench_age - 0.015) < 1e-12


def _late_then_silent_sample() -> WrenchSample:
    """A real session's sample: records 20 ms late, then 35 ms of silence (55 ms old)."""
    session = NetFtSession(SessionConfig(sample_rate_hz=1000.0, max_age_s=0.05))
    session.start(0.0)
    for k in range(1, 121):
        at = 0.001 * k + (0.020 if k > 100 else 0.0)
        session.receive_datagram(encode_record(RdtRecord(k, k, 0, (0, 0, -10, 0, 0, 0))), at)
        session.take(at)
    sample = session.take(0.140 + 0.035)
    assert sample is not None
    return sample


def test_a_sample_old_by_its_lateness_is_stale_and_named() -> None:
    """Received 35 ms ago and 20 ms late: 55 ms old, past the 50 ms of a stale stream. Given
    as healthy, the force watchdog would fault on its age with no reason to name."""
    got = _apply(_late_then_silent_sample())
    assert got.wrench is None
    assert got.wrench_problem == "netft: stale: newest sample 55.0 ms old (20.0 ms late)"
