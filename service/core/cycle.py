"""The control cycle in explicit stages: sense → decide → act, for one arm and for a cell.

`ArmCycle.step(RobotState) -> ArmStep` is pure logic driven by robot feedback: time is the
robot's, nothing here reads a clock or touches a socket. Each robot cycle it senses (FK,
wrench), runs the checks that cannot wait (robot stop, force limit, force watchdog, contact),
and every `divider`-th cycle runs the outer law through the current phase; the joint target
is held in between. `CellController` steps every arm of a cell from all arms' states — one
arm is the special case; cooperative tasks decide at this level.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final, Protocol

import numpy as np

from forceplan.service.config import ExperimentConfig
from forceplan.service.core import identify
from forceplan.service.core.arm import make_arm_parts
from forceplan.service.core.baselines import make_law
from forceplan.service.core.identify import LoadIdentResult
from forceplan.service.core.phases import Holding, Retract, SurfaceTask
from forceplan.service.core.robot import ArmTarget, FloatArray, RobotMode, RobotState
from forceplan.service.core.sensing import ArmState
from forceplan.service.core.supervisor import IN_CONTACT, State, Supervisor

log = logging.getLogger("forceplan.cycle")

RESTING = frozenset({State.IDLE, State.DONE, State.FAULT})
# A task starts only on a robot session heard steadily this long (robot time): a burst of
# datagrams from a stranger that got itself admitted never starts a task.
SESSION_SETTLE_S = 1.0


class CommandRefused(Exception):  # noqa: N818 (a refusal, not an error)
    """A command was refused; `reason` says why in words an operator understands."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


# Final fields (read-only for mypy), not frozen: see RobotState.
@dataclass(slots=True, eq=False)
class StepRecord:
    """What one step saw and decided, for the recording (SI; forces in the task frame)."""

    t: Final[float]
    state: Final[State]
    outer: Final[bool]
    q: Final[FloatArray]
    q_d: Final[FloatArray]
    x: Final[FloatArray]
    x_0: Final[FloatArray]
    x_d: Final[FloatArray]
    f: Final[FloatArray]
    f_d: Final[FloatArray]
    e_f: Final[FloatArray]
    x_f: Final[FloatArray]
    extra: Final[dict[str, float]] = field(default_factory=dict)  # named scalars of a task


# Final fields (read-only for mypy), not frozen: see RobotState.
@dataclass(slots=True, eq=False)
class ArmStep:
    target: Final[ArmTarget]
    record: Final[StepRecord]


class ArmCycle:
    """One arm: sensing, its task's phases with its outer law, actuation, and safety."""

    def __init__(self, config: ExperimentConfig, arm: str) -> None:
        self.name = arm
        self.config = config
        parts = make_arm_parts(config, arm)
        self.counters = parts.counters
        self.kinematics = parts.kinematics
        self.sensing = parts.sensing
        self.supervisor = parts.supervisor
        self.actuator = parts.actuator
        controller = config.controller
        self.divider = controller.divider
        self.law = make_law(config)  # the paper's PI law, or a baseline
        self.task = SurfaceTask(
            arm, config, self.law, self.sensing, self.actuator, self.supervisor, self.counters
        )
        self.epoch: int | None = None
        self._steady_since: float | None = None  # robot time the feedback became continuous
        self.last_t = 0.0
        self.normal_force = 0.0
        # The tool may be on the surface: a retract is owed (its reason, the state after it),
        # run as soon as the robot can move.
        self._owed: tuple[str, State] | None = None
        self._cycle = 0
        self._last_outer_t: float | None = None
        self._nominal = (np.zeros(3), np.zeros(3))
        self._start_requested = config.task.autostart
        self._stop_requested = False
        self._identify_tilt: float | None = None  # load identification requested (rad)

    # -- requests (validated by CellController) ------------------------------------------------

    def request_start(self) -> None:
        self._start_requested = True

    def request_identify(self, tilt: float) -> None:
        self._identify_tilt = tilt

    @property
    def start_pending(self) -> bool:
        return self._start_requested

    @property
    def identify_pending(self) -> bool:
        return self._identify_tilt is not None

    def request_stop(self) -> None:
        self._stop_requested = True

    @property
    def state(self) -> State:
        return self.supervisor.state

    @property
    def task_time(self) -> float:
        return self.task.task_time(self.last_t)

    @property
    def paused(self) -> bool:
        return self.task.paused

    @property
    def pending_retract(self) -> bool:
        return self._owed is not None

    # -- the step -------------------------------------------------------------------------------

    def step(self, robot: RobotState) -> ArmStep:
        s = self.sensing.sense(robot)
        self.last_t = s.t
        self.normal_force = s.normal_force
        self._follow_session(s)
        self._watch(s)
        outer = self._cycle % self.divider == 0
        self._cycle += 1
        changed = self.task.phase.every_cycle(self.task, s)
        if outer:
            self._outer(s)
        elif changed and not self.task.phase.holds:
            self._solve(s)  # contact is an event: stop the descent now, not next sample
        return ArmStep(self.actuator.target(), self._record(s, outer))

    def feedback_lost(self) -> None:
        """The robot went silent. In a task it faults; in contact nothing can be commanded
        now, so the retract is owed: it runs first when feedback comes back. Idle or done,
        the robot holds what it held and nothing changes."""
        self._steady_since = None
        state = self.supervisor.state
        if state in RESTING:
            return
        reason = "robot feedback lost (watchdog)"
        if state in IN_CONTACT or state is State.RETRACT:
            self._owed = (f"feedback back: {reason}", State.FAULT)
        self.task.count_fault()
        self.task.enter(Holding(State.FAULT), reason, self.last_t)

    def _follow_session(self, s: ArmState) -> None:
        """A new robot session starts from a hold at the robot's own measured pose. A tool
        that may be on the surface is retracted along the normal before anything else."""
        if s.epoch != self.epoch:
            self._new_session(s)
        if self._steady_since is None:
            self._steady_since = s.t
        if self._owed is not None and s.motors_on and s.mode is RobotMode.RUNNING:
            (reason, then), self._owed = self._owed, None
            self.actuator.hold(s)
            if self.task.may_touch(s):
                self.task.enter(Retract(self.task, s, then), reason, s.t)
            else:  # e.g. another robot session, away from the surface: nothing to retract
                log.warning("%s: %s; off the surface: holding", self.name, reason)

    def _new_session(self, s: ArmState) -> None:
        """Nothing computed for an earlier session is sent to this one. Mid-task, the task
        faults. At rest (a restarted daemon, a robot restarted while idle) a tool found on the
        surface is retracted first: pressing, it faults; only near it, it goes back to rest."""
        if self.epoch is not None:
            self.counters["robot_sessions"] += 1
        self.epoch = s.epoch
        self._steady_since = s.t
        self.actuator.hold(s)
        state = self.supervisor.state
        if state not in RESTING:
            reason = "the robot started a new session mid-task"
            if state is not State.IDENTIFY:  # identification turns the tool in free space
                self._owed = (f"new robot session: {reason}", State.FAULT)
            self.task.fault(reason, s, retract=False)
            return
        where = None if self._owed is not None else self.task.found_on_surface(s)
        if where is None:
            return
        if s.normal_force > self.task.spec.approach.contact_force:
            reason = f"the tool was pressing on the surface when the robot's session began: {where}"
            self._owed = (f"retract first: {reason}", State.FAULT)
            self.task.fault(reason, s, retract=False)
        else:
            self._owed = (f"the session began near the surface ({where}): to the clearance", state)

    def _watch(self, s: ArmState) -> None:
        """The checks run on every robot cycle, not only at outer steps."""
        state = self.supervisor.state
        if state in RESTING:
            return
        if not s.motors_on:
            self.task.fault("robot reports motors off (protective stop?)", s, retract=False)
        elif s.mode is RobotMode.ERROR:
            self.task.fault("robot reports an EGM (MCI) error", s, retract=False)
        elif state in IN_CONTACT:
            exceeded = self.supervisor.force_exceeded(s.normal_force)
            if exceeded:
                self.task.fault(exceeded, s)
            elif s.force_age() > self.config.safety.force_timeout:
                why = f" ({s.force_problem})" if s.force_problem else ""
                self.task.fault(f"force signal lost or stale{why}", s)

    def _outer(self, s: ArmState) -> None:
        dt = 0.0 if self._last_outer_t is None else s.t - self._last_outer_t
        self._last_outer_t = s.t
        self._take_requests(s)
        phase = self.task.phase
        reference = phase.outer(self.task, s, dt)
        if reference is not None:
            self._nominal = (reference.x_0, reference.f_d)
        if reference is None or self.task.phase.holds:
            self.actuator.stop_feedforward()
            return
        problem = self.actuator.move(reference, dt, check_workspace=not isinstance(phase, Retract))
        if problem:
            self.task.fault(problem, s)
            return
        self._solve(s)

    def _solve(self, s: ArmState) -> None:
        problem = self.actuator.solve()
        if problem:
            self.task.fault(problem, s)

    def _take_requests(self, s: ArmState) -> None:
        state = self.supervisor.state
        if self._stop_requested:
            self._stop_requested = self._start_requested = False
            self._identify_tilt = None
            if state in IN_CONTACT:
                self.task.retract(s, State.DONE, "stop requested")
            elif state in (State.IDLE, State.DONE):
                self.task.enter(Holding(State.DONE), "stop requested", s.t)
            elif state is State.IDENTIFY:  # in free space: hold; nothing identified or changed
                self.actuator.hold(s)
                self.task.enter(Holding(State.DONE), "stop requested: identification dropped", s.t)
            # A retract in progress finishes first; a fault stays until acknowledged.
        elif self._identify_tilt is not None and state in (State.IDLE, State.DONE):
            tilt, self._identify_tilt = self._identify_tilt, None
            self.task.identify(s, tilt)
        elif (
            self._start_requested
            and state in (State.IDLE, State.DONE)
            and self._steady_since is not None
            and s.t - self._steady_since >= SESSION_SETTLE_S
        ):
            self._start_requested = False
            self.task.start(s)

    def _record(self, s: ArmState, outer: bool) -> StepRecord:
        x_0, f_d = self._nominal
        return StepRecord(
            t=s.t,
            state=self.supervisor.state,
            outer=outer,
            q=s.q,
            q_d=self.actuator.q_d.copy(),
            x=s.x,
            x_0=x_0,
            x_d=self.actuator.x_d.copy(),
            f=s.force,
            f_d=f_d,
            e_f=f_d - s.force,
            x_f=self.law.correction.copy(),
            extra=self.task.record_extra(),
        )


class CellController:
    """Every arm of a cell, stepped together; the operator's commands, validated here."""

    def __init__(self, config: ExperimentConfig) -> None:
        self.config = config
        self.arms = {arm.name: ArmCycle(config, arm.name) for arm in config.cell.arms}

    def step(self, states: Mapping[str, RobotState]) -> dict[str, ArmStep]:
        return {name: arm.step(states[name]) for name, arm in self.arms.items()}

    def feedback_lost(self, silent: Sequence[str] = ()) -> None:
        """A robot went silent (`silent` names it): the cell steps all arms together, so
        every arm is without a cycle and each reacts by its own state."""
        for arm in self.arms.values():
            arm.feedback_lost()

    @property
    def resting(self) -> bool:
        """Every arm idle, done or faulted, and none owes a retract (feedback lost in contact)."""
        return all(arm.state in RESTING and not arm.pending_retract for arm in self.arms.values())

    def request_stop(self) -> None:
        """Shutdown: every arm in contact retracts, then the cell holds."""
        for arm in self.arms.values():
            arm.request_stop()

    def object_records(self) -> dict[str, StepRecord]:
        return {}  # independent arms: no object

    # -- commands: each is checked first and changes nothing when refused ---------------------

    def start(self) -> None:
        check_startable(self.arms)
        for name, arm in self.arms.items():
            if arm.identify_pending:  # accepted, taken at the next outer step
                raise CommandRefused(f"{name} is busy ({State.IDENTIFY})")
        for arm in self.arms.values():
            arm.request_start()

    def stop(self) -> None:
        for arm in self.arms.values():
            if arm.state is State.FAULT and not arm.pending_retract:
                arm.task.enter(Holding(State.DONE), "fault acknowledged by stop", arm.last_t)
            else:
                arm.request_stop()

    def pause(self) -> None:
        if not any(arm.state in IN_CONTACT for arm in self.arms.values()):
            raise CommandRefused("nothing to pause: no arm is in a task")
        for arm in self.arms.values():
            arm.task.paused = True

    def resume(self) -> None:
        if not any(arm.task.paused for arm in self.arms.values()):
            raise CommandRefused("not paused")
        for arm in self.arms.values():
            arm.task.paused = False

    def tare(self) -> None:
        for name, arm in self.arms.items():
            if arm.state in IN_CONTACT or arm.state is State.RETRACT:
                raise CommandRefused(f"{name} may be in contact ({arm.state}): not taring")
        for arm in self.arms.values():
            arm.sensing.request_tare()

    def identify_load(self, tilt: float | None = None) -> None:
        """Load identification on every arm, from rest in free space (`tilt` rad, default
        `identify.DEFAULT_TILT`); refused unless every arm is idle or done."""
        tilt = identify.DEFAULT_TILT if tilt is None else tilt
        low, high = identify.MIN_TILT, identify.MAX_TILT
        if not math.isfinite(tilt) or not low <= tilt <= high:
            raise CommandRefused(
                f"tilt must be between {low:.3f} and {high:.3f} rad (10° to 60°: less does not "
                f"excite the load, more leaves the reach), got {tilt:g}"
            )
        for name, arm in self.arms.items():
            if arm.state is State.FAULT:
                reason = arm.supervisor.fault_reason
                raise CommandRefused(f"{name} is faulted ({reason}); stop to acknowledge first")
            if arm.state not in (State.IDLE, State.DONE):
                raise CommandRefused(f"{name} is {arm.state}: identify the load when idle or done")
            if arm.start_pending:
                raise CommandRefused(f"{name} is about to start its task: stop first")
        for arm in self.arms.values():
            arm.request_identify(tilt)

    def take_load_results(self) -> list[LoadIdentResult]:
        """Loads identified since the last call."""
        results = [result for arm in self.arms.values() for result in arm.task.new_loads]
        for arm in self.arms.values():
            arm.task.new_loads = []
        return results

    def use_load(self, result: LoadIdentResult) -> None:
        """Carry an identified load over (a freshly built cell after load_task)."""
        arm = self.arms[result.arm]
        arm.sensing.wrench.use_load(result.fit.tool, result.fit.bias)
        arm.task.load = result

    def set_force(self, newtons: float) -> None:
        check_setpoint(self.config, newtons)
        for arm in self.arms.values():
            arm.task.forces.override = newtons


def check_startable(arms: Mapping[str, ArmLike]) -> None:
    """`start` is refused while an arm is faulted (acknowledge with `stop`) or busy."""
    for name, arm in arms.items():
        if arm.state is State.FAULT:
            reason = arm.supervisor.fault_reason
            raise CommandRefused(f"{name} is faulted ({reason}); stop to acknowledge first")
        if arm.state not in (State.IDLE, State.DONE):
            raise CommandRefused(f"{name} is busy ({arm.state})")


def check_setpoint(config: ExperimentConfig, newtons: float) -> None:
    """A force setpoint must push (above the contact threshold) and stay the margin below
    the force limit."""
    low, high = config.force_setpoint_range
    if not math.isfinite(newtons) or not low < newtons <= high:
        raise CommandRefused(
            f"force setpoint must be above the {low:g} N contact threshold and at most "
            f"{high:g} N (the {config.safety.max_force:g} N limit less its "
            f"{config.safety.setpoint_margin:g} N margin), got {newtons:g} N"
        )


class ArmLike(Protocol):
    @property
    def state(self) -> State: ...
    @property
    def supervisor(self) -> Supervisor: ...
