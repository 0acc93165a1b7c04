"""Where an arm's force comes from when it is not the robot's own (EGM's measuredForce).

A cell reads its F/T sensor on the network as often as it reads it through the controller:
`NetFtForce` keeps an ATI Net F/T box streaming (RDT) and puts its newest sample (or the mean
since the last cycle) into each `RobotState` the link delivers, with the sample's age. An
unhealthy stream (stale, frozen, a status bit, delayed) gives no wrench and its reason, so the
force watchdog faults the arm with it.
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter
from dataclasses import replace

from forceplan.adapters.netft import Calibration, NetFtSource, SessionConfig
from forceplan.service.config import NetFtSourceConfig
from forceplan.service.core.robot import RobotState

log = logging.getLogger("forceplan.force_sources")

LOSSES = ("rdt_lost", "ft_skipped", "ft_repeats", "ft_backward", "bad_status", "stream_restarts")


class NetFtForce:
    def __init__(self, config: NetFtSourceConfig) -> None:
        self.config = config
        self._source: NetFtSource | None = None
        self.unhealthy: Counter[str] = Counter()  # robot cycles without a wrench, by problem
        self._problem: str | None = None  # the kind of problem in the previous cycle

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
        the sensor's problem.

        The sample is judged on the robot's clock (`ref_time`), the force watchdog's clock,
        and its age is the information's: since it arrived plus how late it came, so a
        sample that arrives on time but was taken 50 ms ago is as old as a stale one."""
        if self._source is None:
            return self._unhealthy(state, "not open", "closed")
        sample = self._source.sample(asyncio.get_running_loop().time(), ref_time=state.t)
        if sample is None:
            return self._unhealthy(state, "no sample yet", "silent")
        if sample.problem is not None:
            return self._unhealthy(state, sample.problem)
        age = sample.age_s + sample.lateness_s  # at most max_age: the session judged it
        if self._problem is not None:
            log.info("%s: healthy again", self.name)
            self._problem = None
        wrench = sample.mean if self.config.use == "mean" else sample.wrench
        return replace(state, wrench=wrench, wrench_age=age, wrench_problem=None)

    def _unhealthy(self, state: RobotState, problem: str, kind: str = "") -> RobotState:
        kind = kind or problem.split(":")[0].split(" ")[0]  # stale, status, frozen, delayed
        self.unhealthy[kind] += 1
        if kind != self._problem:  # each change once in the log, not every cycle
            log.warning("%s: %s", self.name, problem)
            self._problem = kind
        return replace(state, wrench=None, wrench_problem=f"netft: {problem}")

    def drops(self) -> dict[str, int]:
        """Samples lost or refused, by reason (the stream's own counts of what went wrong)."""
        if self._source is None:
            return {}
        stats = self._source.stats
        losses = {k: stats.get(k, 0) for k in LOSSES}
        losses.update(self._source.drops)
        losses.update({f"{kind}_cycles": n for kind, n in self.unhealthy.items()})
        return {f"netft_{k}": int(v) for k, v in losses.items() if v}
