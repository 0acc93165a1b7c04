"""Where an arm's force comes from when it is not the robot's own (EGM's measuredForce).

A cell reads its F/T sensor on the network as often as it reads it through the controller:
`NetFtForce` keeps an ATI Net F/T box streaming (RDT) and puts its newest sample (or the mean
since the last cycle) into each `RobotState` the link delivers, with the sample's age. An
unhealthy stream (stale, frozen, a status bit, delayed) gives no wrench and its reason, so the
force watchdog faults the arm with it.
"""

from __future__ import annotations

import asyncio
from dataclasses import replace

from forceplan.adapters.netft import Calibration, NetFtSource, SessionConfig
from forceplan.service.config import NetFtSourceConfig
from forceplan.service.core.robot import RobotState

LOSSES = ("rdt_lost", "ft_skipped", "ft_repeats", "ft_backward", "bad_status", "stream_restarts")


class NetFtForce:
    def __init__(self, config: NetFtSourceConfig) -> None:
        self.config = config
        self._source: NetFtSource | None = None

    @property
    def name(self) -> str:
        return f"netft://{self.config.host}:{self.config.port}"

    async def open(self) -> None:
        c = self.config
        session = SessionConfig(
            calibration=Calibration(c.counts_per_force, c.counts_per_torque),
            sample_rate_hz=c.rate_hz,
            max_age_s=c.max_age,
        )
        self._source = await NetFtSource.open(c.host, c.port, config=session)

    def close(self) -> None:
        if self._source is not None:
            self._source.close()
            self._source = None

    def apply(self, state: RobotState) -> RobotState:
        """`state` with this sensor's wrench (sensor frame) and its age, or with no wrench and
        the sensor's problem."""
        if self._source is None:
            return replace(state, wrench=None, wrench_problem="netft: not open")
        sample = self._source.sample(asyncio.get_running_loop().time(), ref_time=state.t)
        if sample is None:
            return replace(state, wrench=None, wrench_problem="netft: no sample yet")
        if not sample.healthy:
            return replace(state, wrench=None, wrench_problem=f"netft: {sample.problem}")
        wrench = sample.mean if self.config.use == "mean" else sample.wrench
        return replace(state, wrench=wrench, wrench_age=sample.age_s, wrench_problem=None)

    def drops(self) -> dict[str, int]:
        """Samples lost or refused, by reason (the stream's own counts of what went wrong)."""
        if self._source is None:
            return {}
        stats = self._source.stats
        losses = {k: stats.get(k, 0) for k in LOSSES}
        losses.update(self._source.drops)
        return {f"netft_{k}": int(v) for k, v in losses.items() if v}
