"""A cell: one or more arms in one world, advanced together one EGM cycle at a time.

No clock inside: `t` is simulated time, advanced by `step_cycle`. The runner decides when.
Session bookkeeping (comm timeout, auto-restart) is per arm and in simulated time.
"""

from __future__ import annotations

import logging

import numpy as np

from forceplan.sim_robot.arm import Arm, ArmFeedback
from forceplan.sim_robot.config import SimFile, arm_config
from forceplan.sim_robot.motion import Command, Mci
from forceplan.sim_robot.session_log import SessionLog

logger = logging.getLogger("sim_robot")


class Cell:
    def __init__(self, cfg: SimFile, urdf: str, seed: int | None = None) -> None:
        self.cfg = cfg
        sim = cfg.sim
        base_seed = sim.seed if seed is None else seed
        self.arms = [
            Arm(
                urdf,
                cfg.cell,
                a,
                sim,
                arm_config(cfg, a.name),
                np.random.default_rng([base_seed, i]),
            )
            for i, a in enumerate(cfg.cell.arms)
        ]
        self.t = 0.0
        self.cycle = 0
        self.cycle_s = sim.cycle_ms / 1000.0
        self.steps = sim.steps_per_cycle
        for arm in self.arms:
            arm.motion.start_session(0.0, arm.plant.q)
        self._logs = [SessionLog(logger, arm.name) for arm in self.arms]
        self._answered = [False] * len(self.arms)

    def accept(self, i: int, cmd: Command) -> None:
        self.arms[i].accept(cmd, self.t)

    def step_cycle(self) -> list[int]:
        """Advance one cycle; returns the arms whose EGM session restarted (new seqno 0)."""
        arms = self.arms
        before = [(a.motion.mci, a.motors_on, a.motion.last_msg_at) for a in arms]
        for _ in range(self.steps):
            for arm in arms:
                arm.step()
        self.cycle += 1
        self.t = self.cycle * self.cycle_s
        restarted: list[int] = []
        for i, arm in enumerate(arms):
            self._supervise(i, arm, restarted)
            self._log_changes(i, arm, before[i])
        return restarted

    def _log_changes(self, i: int, arm: Arm, before: tuple[Mci, bool, float | None]) -> None:
        mo = arm.motion
        if (mo.mci, arm.motors_on) != before[:2]:
            if mo.mci == Mci.RUNNING:
                self._answered[i] = False  # a new session
            answered = before[2] is not None  # the ended session had sensor messages
            self._logs[i].change(self.t, mo.mci.name, arm.motors_on, mo.reason, answered)
        elif mo.mci == Mci.RUNNING and mo.last_msg_at is not None and not self._answered[i]:
            self._answered[i] = True
            self._logs[i].answered(self.t)

    def _supervise(self, i: int, arm: Arm, restarted: list[int]) -> None:
        sim = self.cfg.sim
        arm.check_limits()
        mo = arm.motion
        if mo.mci == Mci.RUNNING:
            since = mo.session_started_at if mo.last_msg_at is None else mo.last_msg_at
            if self.t - since > sim.comm_timeout_s:
                mo.stop(self.t, "comm_timeout", error=False)
        elif (
            mo.mci == Mci.STOPPED
            and sim.auto_restart
            and arm.motors_on
            and self.t - mo.stopped_at >= sim.restart_delay_s
        ):
            mo.start_session(self.t, arm.plant.q)
            restarted.append(i)

    def feedback(self, i: int) -> ArmFeedback:
        return self.arms[i].feedback()
