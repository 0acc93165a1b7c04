"""A cell: one or more arms in one world, advanced together one EGM cycle at a time.

No clock inside: `t` is simulated time, advanced by `step_cycle`. The runner decides when.
Session bookkeeping (comm timeout, auto-restart) is per arm and in simulated time. With an
object in `[cell]` the arms and the object share each physics step (sim_robot/world.py); the
real cell is `[cell]` moved by `[sim.truth]`'s errors (sim_robot/truth.py).
"""

from __future__ import annotations

import logging
from typing import Protocol

import numpy as np

from forceplan.sim_robot.arm import Arm, ArmFeedback
from forceplan.sim_robot.config import SimFile, arm_config
from forceplan.sim_robot.motion import Command, Mci
from forceplan.sim_robot.session_log import SessionLog
from forceplan.sim_robot.truth import true_world
from forceplan.sim_robot.world import ObjectWorld
from forceplan.sim_robot.world_config import ObjectPhysics, effective_truth

logger = logging.getLogger("sim_robot")


class CycleObserver(Protocol):
    """Told after every cycle (the ground-truth recorder, sim_robot/truth_log.py)."""

    def record(self, cell: Cell) -> None: ...


class Cell:
    def __init__(
        self, cfg: SimFile, urdf: str, seed: int | None = None, *, ideal: bool = False
    ) -> None:
        """`ideal`: the world as drawn, whatever `[sim.truth]` says (the CLI's --ideal-world)."""
        self.cfg = cfg
        sim = cfg.sim
        base_seed = sim.seed if seed is None else seed
        self.truth = effective_truth(sim.truth, ideal=ideal)
        physics = sim.object or ObjectPhysics()
        self.true_world = true_world(cfg.cell, physics, self.truth)
        self.arms = [
            Arm(
                urdf,
                cfg.cell,
                a,
                sim,
                arm_config(cfg, a.name),
                np.random.default_rng([base_seed, i]),
                truth=self.truth,
                base_true=self.true_world.bases[a.name],
            )
            for i, a in enumerate(cfg.cell.arms)
        ]
        n = len(self.arms)
        self.world = ObjectWorld(self.true_world, physics, n) if cfg.cell.object else None
        self.t = 0.0
        self.cycle = 0
        self.cycle_s = sim.cycle_ms / 1000.0
        self.steps = sim.steps_per_cycle
        self.dt = 1.0 / sim.physics_hz
        self._delayed = self.truth.egm_dead_time_s > 0.0
        self.recorder: CycleObserver | None = None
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
        for k in range(self.steps):
            t = self.t + k * self.dt
            if self._delayed:
                for arm in arms:
                    if arm.motion.delayed:
                        arm.motion.release(t)
            if self.world is None:
                for arm in arms:
                    arm.step()
            else:
                self._world_step(t)
        self.cycle += 1
        self.t = self.cycle * self.cycle_s
        if self.recorder is not None:
            self.recorder.record(self)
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

    def _world_step(self, t: float) -> None:
        """One physics step of arms and object together (sim_robot/world.py)."""
        assert self.world is not None
        pw = self.world.step([arm.pad_frame() for arm in self.arms], t, self.dt)
        for i, arm in enumerate(self.arms):
            if pw is not None and pw.active[i]:
                arm.step_pad(pw.force[i], pw.moment[i])
            else:
                arm.step_pad(None, None)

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
