"""Decide: the phases of a task on a surface, one object each, and the task they share.

A phase turns the arm's state into a `Reference` at the outer rate (`outer`) and may watch
every robot cycle for an event (`every_cycle`, e.g. the moment of contact). It changes phase
with `task.enter(...)`, which also moves the supervisor's state, so every transition is
logged and recorded with its reason. The approach is three phases (transfer, settle, descend)
that all report `State.APPROACH`; load identification is two (turn, read) that report
`State.IDENTIFY`, from a resting arm and back to it.
"""

from __future__ import annotations

import logging
from collections import Counter
from typing import ClassVar

import numpy as np
import pinocchio as pin

from forceplan.service.config import ExperimentConfig
from forceplan.service.core import identify, impact
from forceplan.service.core.actuation import ArmActuator, Reference
from forceplan.service.core.gain_rule import gains_for, lag_of
from forceplan.service.core.identify import IdentifyPlan, LoadIdentResult
from forceplan.service.core.law import ForceLaw, OuterLaw
from forceplan.service.core.load_ident import LoadIdentError
from forceplan.service.core.robot import FloatArray
from forceplan.service.core.sensing import ArmSensing, ArmState
from forceplan.service.core.supervisor import IN_CONTACT, State, Supervisor
from forceplan.service.core.surface_model import SurfaceBelief
from forceplan.service.core.tasks import ForceSchedule, Path

log = logging.getLogger("forceplan.phases")

TARE_SETTLE_S = 0.3  # s at rest at the pre-contact point before taring
TRANSFER_TURN_SPEED = 0.3  # rad/s of tool rotation while moving to the pre-contact point
ZERO3 = np.zeros(3)


def task_frame(normal: FloatArray, axis_1: FloatArray | None = None) -> FloatArray:
    """Columns (t1, t2, z) with z = −n into the surface and t1 the projection of `axis_1`."""
    z = -np.asarray(normal, dtype=float)
    hint = np.array([1.0, 0.0, 0.0]) if axis_1 is None else np.asarray(axis_1, dtype=float)
    x = hint - float(hint @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - z[1] * z
    x /= np.linalg.norm(x)
    return np.column_stack((x, np.cross(z, x), z))


class Phase:
    state: ClassVar[State]
    holds: ClassVar[bool] = False  # True: no reference, the actuator keeps its target

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference | None:
        return None

    def every_cycle(self, task: SurfaceTask, s: ArmState) -> bool:
        """Checked on every robot cycle; True when the reference changed (solve IK now)."""
        return False


class Holding(Phase):
    """Idle, done or faulted: the robot holds the target the actuator latched."""

    holds = True

    def __init__(self, state: State) -> None:
        self.state = state  # type: ignore[misc]  # one class for the three resting states


class Transfer(Phase):
    """A quintic move to `clearance` above the task's start, turning the tool z along −n."""

    state = State.APPROACH

    def __init__(self, task: SurfaceTask, s: ArmState) -> None:
        approach = task.spec.approach
        self.t0 = s.t
        self.origin = task.actuator.x_d.copy()
        self.R_from = task.actuator.R_d.copy()
        self.pre_contact = task.start_point + task.normal * approach.clearance
        # Tool x kept as near its current x as possible, so the approach turns the tool least.
        self.turn = pin.log3(self.R_from.T @ task_frame(task.normal, self.R_from[:, 0]))
        distance = float(np.linalg.norm(self.pre_contact - self.origin))
        turn = float(np.linalg.norm(self.turn))
        self.duration = max(distance / approach.transfer_speed, turn / TRANSFER_TURN_SPEED, 0.5)

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference:
        u = min((s.t - self.t0) / self.duration, 1.0)
        smooth = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        x_d = self.origin + smooth * (self.pre_contact - self.origin)
        R_d = self.R_from @ pin.exp3(smooth * self.turn)
        if u >= 1.0:
            task.enter(Settle(s.t, self.pre_contact, R_d), "at the pre-contact point", s.t)
        return Reference(x_d, x_d, R_d, ZERO3, ZERO3)


class Settle(Phase):
    """At rest above the start: check the force signal is quiet, then tare and descend."""

    state = State.APPROACH

    def __init__(self, t: float, pre_contact: FloatArray, R_d: FloatArray) -> None:
        self.until = t + TARE_SETTLE_S
        self.pre_contact = pre_contact
        self.R_d = R_d
        self.forces: list[float] = []

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference:
        self.forces.append(s.normal_force)
        if s.t >= self.until:
            noise = float(np.std(self.forces))
            limit = task.config.safety.max_force_noise
            if noise > limit:
                task.fault(f"force signal too noisy at rest ({noise:.2f} N std > {limit:g})", s)
            else:
                task.sensing.request_tare()
                task.enter(Descend(s.t, self.pre_contact, self.R_d), "tared; descending", s.t)
        return Reference(self.pre_contact, self.pre_contact, self.R_d, ZERO3, ZERO3)


class Descend(Phase):
    """Along −n until the force says contact, consistently and near the surface: at
    `approach_speed` far from the expected surface, slowing to `contact_speed` near it
    (`impact.descent_speed`), so the impact's peak force is bounded."""

    state = State.APPROACH

    def __init__(self, t: float, pre_contact: FloatArray, R_d: FloatArray) -> None:
        self.last_t = t
        self.pre_contact = pre_contact
        self.R_d = R_d
        self.above = 0  # consecutive robot cycles above the contact threshold
        self.travel = 0.0  # m of the reference below the pre-contact point
        self.speed = 0.0  # m/s, the reference's speed now

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference | None:
        approach = task.spec.approach
        self.speed = impact.descent_speed(approach, approach.clearance - self.travel)
        self.travel += self.speed * (s.t - self.last_t)
        self.last_t = s.t
        if self.travel > approach.clearance + approach.max_travel:
            task.fault(f"no contact after {self.travel * 1000:.0f} mm of descent", s)
            return None
        x_d = self.pre_contact - task.normal * self.travel
        return Reference(x_d, x_d, self.R_d, -task.normal * self.speed, ZERO3)

    def every_cycle(self, task: SurfaceTask, s: ArmState) -> bool:
        approach = task.spec.approach
        self.above = self.above + 1 if s.normal_force > approach.contact_force else 0
        if self.above < approach.contact_cycles:
            return False
        height = float((s.x - task.start_point) @ task.normal)
        if abs(height) > approach.contact_tolerance:
            where = "above" if height > 0 else "below"
            task.fault(
                f"contact claimed {abs(height) * 1000:.1f} mm {where} the nominal surface "
                f"(tolerance {approach.contact_tolerance * 1000:g} mm): force signal implausible",
                s,
            )
            return True
        # The robot lags its reference, which is already deeper than the tool: restart the
        # reference at the measured TCP and the law from there (bumpless).
        task.actuator.hold(s)
        task.actuator.R_d = self.R_d
        task.law.reset(np.array([0.0, 0.0, -height]))
        delay = impact.detection_delay(task.config, task.surface.current.stiffness, self.speed)
        task.enter(
            Contact(s.t, s.normal_force),
            f"contact detected at {s.normal_force:.2f} N, {self.speed * 1e3:.2f} mm/s "
            f"(detection delay ≈ {delay * 1e3:.0f} ms)",
            s.t,
        )
        return True


class Contact(Phase):
    """In contact: the setpoint builds up from the force at detection to F_d(0) over
    `build_up_time`, the law runs there for `settle_time`, then the task clock starts."""

    state = State.CONTACT

    def __init__(self, t: float, detected: float = 0.0) -> None:
        self.t0 = t
        self.detected = detected  # N at detection

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference | None:
        approach = task.spec.approach
        if s.t - self.t0 >= approach.settle_time:
            track = Track(s.t)
            task.enter(track, "contact settled: task clock starts", s.t)
            return track.outer(task, s, dt)
        task.observe_surface(s, 0.0)
        force = None
        if approach.build_up_time > 0.0:
            u = min((s.t - self.t0) / approach.build_up_time, 1.0)
            force = self.detected + u * (task.forces(0.0)[0] - self.detected)
        return task.force_motion(0.0, s, dt, feedforward=False, force=force)

    def every_cycle(self, task: SurfaceTask, s: ArmState) -> bool:
        return task.sample_surface(s)


class Track(Phase):
    """The task: x_0(τ) from the path, F_d(τ) from the force schedule, τ stopped while paused."""

    state = State.TRACK

    def __init__(self, t: float) -> None:
        self.t0 = t
        self.paused_total = 0.0
        self.paused_at: float | None = None

    def time(self, t: float) -> float:
        paused = self.paused_total + (t - self.paused_at if self.paused_at is not None else 0.0)
        return t - self.t0 - paused

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference | None:
        if task.paused and self.paused_at is None:
            self.paused_at = s.t
        elif not task.paused and self.paused_at is not None:
            self.paused_total += s.t - self.paused_at
            self.paused_at = None
        tau = self.time(s.t)
        if tau >= task.spec.duration:
            task.retract(s, State.DONE, "task finished")
            return None
        task.observe_surface(s, tau)
        return task.force_motion(tau, s, dt, feedforward=not task.paused)

    def every_cycle(self, task: SurfaceTask, s: ArmState) -> bool:
        return task.sample_surface(s)


class Retract(Phase):
    """Along the normal, away from the surface, from the measured TCP; then `then`."""

    state = State.RETRACT

    def __init__(self, task: SurfaceTask, s: ArmState, then: State) -> None:
        retract = task.spec.retract
        self.t0 = s.t
        self.origin = s.x.copy()
        self.R_d = task.actuator.R_d.copy()
        # At least to the approach's clearance above the nominal surface (from no deeper than a
        # contact can be: the plane is unbounded, a tool far below it is not on it).
        approach = task.spec.approach
        height = max(float((s.x - task.start_point) @ task.normal), -approach.contact_tolerance)
        self.distance = max(retract.distance, approach.clearance - height)
        self.duration = self.distance / retract.speed
        self.then = then
        self.arrived = False

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference | None:
        if self.arrived:  # the last target was sent on the previous step: now hold it
            reason = task.supervisor.fault_reason if self.then is State.FAULT else None
            task.enter(Holding(self.then), reason or "retracted", s.t)
            task.law.reset()
            return None
        retract = task.spec.retract
        u = min((s.t - self.t0) / self.duration, 1.0)
        self.arrived = u >= 1.0
        x_d = self.origin + task.normal * (self.distance * u)
        velocity = ZERO3 if self.arrived else task.normal * retract.speed
        return Reference(x_d, x_d, self.R_d, velocity, ZERO3)


class IdentifyTurn(Phase):
    """Load identification: turn the tool about its TCP to the plan's next orientation (or
    back home when every reading is in, and then conclude)."""

    state = State.IDENTIFY

    def __init__(self, task: SurfaceTask, s: ArmState, plan: IdentifyPlan) -> None:
        self.plan = plan
        self.t0 = s.t
        self.x_d = task.actuator.x_d.copy()
        self.R_from = task.actuator.R_d.copy()
        target = plan.next_target
        self.reading = target is not None
        R_world_sensor = plan.home if target is None else target
        R_tool0_tcp = s.R_world_sensor.T @ s.R
        self.turn = pin.log3(self.R_from.T @ R_world_sensor @ R_tool0_tcp)
        self.duration = max(float(np.linalg.norm(self.turn)) / identify.TURN_SPEED, 0.5)
        self.home = False  # back at the first orientation: conclude at the next outer step

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference | None:
        if self.home:
            task.conclude_identification(s)
            return None
        u = min((s.t - self.t0) / self.duration, 1.0)
        smooth = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        R_d = self.R_from @ pin.exp3(smooth * self.turn)
        if u >= 1.0 and self.reading:
            task.enter(IdentifyRead(s.t, self.plan, self.x_d, R_d), "turned", s.t)
        self.home = u >= 1.0 and not self.reading
        return Reference(self.x_d, self.x_d, R_d, ZERO3, ZERO3)

    def every_cycle(self, task: SurfaceTask, s: ArmState) -> bool:
        return task.identify_watch(s)


class IdentifyRead(Phase):
    """Load identification: hold the orientation; once at rest for `SETTLE_S`, average the
    raw readings for `READ_S` (a joint that moves again restarts the settling)."""

    state = State.IDENTIFY

    def __init__(self, t: float, plan: IdentifyPlan, x_d: FloatArray, R_d: FloatArray) -> None:
        self.plan = plan
        self.x_d = x_d
        self.R_d = R_d
        self.arrived = t
        self.rest_from = t
        self.reading = identify.Reading()
        self.last: tuple[float, FloatArray] | None = None  # (t, q) of the previous cycle

    def every_cycle(self, task: SurfaceTask, s: ArmState) -> bool:
        if task.identify_watch(s):
            return True
        if self.last is not None and s.t > self.last[0]:
            speed = float(np.max(np.abs(s.q - self.last[1]))) / (s.t - self.last[0])
            if speed > identify.REST_SPEED:
                self.rest_from, self.reading = s.t, identify.Reading()
        self.last = (s.t, s.q)
        if s.t - self.rest_from >= identify.SETTLE_S and s.raw_wrench is not None:
            self.reading.add(s.raw_wrench, s.R_world_sensor)
        if s.t - self.arrived > identify.REST_TIMEOUT_S:
            where = f"orientation {len(self.plan.readings) + 1}"
            task.fault(f"load identification: not at rest at {where}", s, retract=False)
            return True
        return False

    def outer(self, task: SurfaceTask, s: ArmState, dt: float) -> Reference | None:
        if s.t - self.rest_from >= identify.SETTLE_S + identify.READ_S and self.reading.count:
            self.plan.readings.append(self.reading.mean())
            task.enter(IdentifyTurn(task, s, self.plan), "read", s.t)
        return Reference(self.x_d, self.x_d, self.R_d, ZERO3, ZERO3)


class SurfaceTask:
    """One arm's task on a surface: the phases' shared state and the fault policy."""

    def __init__(
        self,
        name: str,
        config: ExperimentConfig,
        law: OuterLaw,
        sensing: ArmSensing,
        actuator: ArmActuator,
        supervisor: Supervisor,
        counters: Counter[str],
    ) -> None:
        assert config.cell.surface is not None  # ExperimentConfig requires it
        self.name = name
        self.counters = counters
        self.config = config
        self.spec = config.surface_task
        self.law = law
        self.sensing = sensing
        self.actuator = actuator
        self.supervisor = supervisor
        # The surface believed: the drawing's, or estimated in contact (surface_model).
        self.surface = SurfaceBelief(name, config)
        self.normal = self.surface.normal
        self.R_task = task_frame(self.normal)
        sensing.R_task = self.R_task
        # Relative primitives (hold, line, sinusoid) start at the surface's point; a circle
        # carries its own centre. The path is drawn on the nominal plane; `surface` places it.
        origin = np.array(config.cell.surface.point, dtype=float)
        self.path = Path(self.spec.trajectory, origin, self.normal)
        self.forces = ForceSchedule(self.spec.force)
        self._nominal_start = self.path(0.0).position
        self._period = 1.0 / config.controller.outer_rate_hz
        self._designed_for = config.controller.gain_rule.stiffness  # N/m of the current gains
        self.phase: Phase = Holding(State.IDLE)
        self.paused = False
        self.load: LoadIdentResult | None = None  # the last identified load
        self.new_loads: list[LoadIdentResult] = []  # identified since the daemon last took them

    @property
    def start_point(self) -> FloatArray:
        """The path's start, on the believed surface."""
        return self.surface.place(self._nominal_start)

    def enter(self, phase: Phase, reason: str, t: float) -> None:
        self.phase = phase
        self.supervisor.go(phase.state, reason, t)

    def start(self, s: ArmState) -> None:
        self.law.reset()
        self.supervisor.clear_fault()
        self.paused = False
        self.enter(Transfer(self, s), "start requested: transfer to the pre-contact point", s.t)

    def identify(self, s: ArmState, tilt: float) -> None:
        """From rest: turn through the load-identification orientations (TCP fixed)."""
        resume = self.supervisor.state
        try:
            plan = IdentifyPlan(self.name, s.R_world_sensor, tilt, resume)
        except LoadIdentError as exc:
            self.fault(f"load identification refused: {exc}", s, retract=False)
            return
        self.actuator.hold(s)
        reason = f"load identification: {len(plan.targets)} orientations, tilt {tilt:.3f} rad"
        self.enter(IdentifyTurn(self, s, plan), reason, s.t)

    def identify_watch(self, s: ArmState) -> bool:
        """Every cycle while identifying: a force near the limit means the tool touched
        something (hold there: no direction is known to be away), a lost force ends it."""
        safety = self.config.safety
        force = float(np.linalg.norm(s.force))
        problem = None
        if force > safety.max_force:
            problem = f"{force:.1f} N on the tool (limit {safety.max_force:g} N): touching?"
        elif s.force_age() > safety.force_timeout:
            why = f" ({s.force_problem})" if s.force_problem else ""
            problem = f"force signal lost or stale{why}"
        if problem is not None:
            self.fault(f"load identification: {problem}", s, retract=False)
        return problem is not None

    def conclude_identification(self, s: ArmState) -> None:
        """Back home with every reading: fit; on success the wrench processing uses the
        identified load and bias from now on; a poor fit faults and changes nothing."""
        phase = self.phase
        assert isinstance(phase, IdentifyTurn)
        try:
            result = phase.plan.conclude(self.sensing.wrench, s.t)
        except ValueError as exc:  # LoadIdentError among them
            self.fault(f"load identification refused: {exc}", s, retract=False)
            return
        self.sensing.wrench.use_load(result.fit.tool, result.fit.bias)
        self.load = result
        self.new_loads.append(result)
        log.info("%s: %s", self.name, result.describe())
        self.enter(Holding(phase.plan.resume), result.describe(), s.t)

    def retract(self, s: ArmState, then: State, reason: str) -> None:
        self.surface.leave_contact()
        self.enter(Retract(self, s, then), reason, s.t)

    def fault(self, reason: str, s: ArmState, *, retract: bool = True) -> None:
        """The fault table: in contact → retract along the normal, then fault; a retract in
        progress finishes, then faults; otherwise (or `retract=False`) hold where it is. A
        fault is counted once: another one during its retract is logged and the first reason
        kept, unless it stops the retract (`retract=False`)."""
        sup = self.supervisor
        if sup.state is State.FAULT:
            return
        if isinstance(self.phase, Retract) and self.phase.then is State.FAULT and retract:
            log.warning("%s: %s (retracting after: %s)", self.name, reason, sup.fault_reason)
            return
        self.count_fault()
        sup.fault_reason = reason
        if isinstance(self.phase, Retract) and retract:
            self.phase.then = State.FAULT  # finish moving off the surface, then fault
            log.warning("%s: %s (retract continues)", self.name, reason)
        elif retract and sup.state in IN_CONTACT:
            self.retract(s, State.FAULT, reason)
        else:
            self.actuator.hold(s)
            self.enter(Holding(State.FAULT), reason, s.t)

    def count_fault(self) -> None:
        """One count per fault: a fault that fires again (or a second one) while the arm is
        faulted, or retracting on its way to a fault, is part of the first."""
        retracting_to_fault = isinstance(self.phase, Retract) and self.phase.then is State.FAULT
        if self.supervisor.state is not State.FAULT and not retracting_to_fault:
            self.counters["faults"] += 1

    def found_on_surface(self, s: ArmState) -> str | None:
        """Where a tool found at the start of a robot session is, if it is taken to be on the
        surface: within `contact_tolerance` of the nominal plane, or pushing harder than the
        contact threshold within `clearance` of it (a session's first force is not tared: far
        from the surface it is the sensor's bias, not a contact). None when it is clear."""
        approach = self.spec.approach
        height = float((s.x - self.start_point) @ self.normal)
        near = abs(height) <= approach.contact_tolerance
        if near or (s.normal_force > approach.contact_force and abs(height) < approach.clearance):
            return f"{height * 1000:+.1f} mm from the nominal surface, {s.normal_force:.1f} N"
        return None

    def may_touch(self, s: ArmState) -> bool:
        """Whether the tool may be on the surface: within the approach clearance of the plane,
        or pressing harder than the contact threshold."""
        approach = self.spec.approach
        height = float((s.x - self.start_point) @ self.normal)
        return height < approach.clearance or s.normal_force > approach.contact_force

    def force_motion(
        self, tau: float, s: ArmState, dt: float, *, feedforward: bool, force: float | None = None
    ) -> Reference:
        """The paper's eq. 22–24: x_d = x_0(τ) + R_task x_f(e_F) (F_d(τ), or `force` N)."""
        sample = self.path(tau)
        f_n = self.forces(tau)[0] if force is None else force
        f_d = np.array([0.0, 0.0, f_n])
        x_f = self.law.update(f_d - s.force, dt, f_d) if dt > 0.0 else self.law.correction
        velocity = self.surface.place_velocity(sample.velocity) if feedforward else ZERO3
        x_0 = self.surface.place(sample.position)
        return Reference(x_0, x_0 + self.R_task @ x_f, self.actuator.R_d, velocity, f_d)

    def sample_surface(self, s: ArmState) -> bool:
        """In contact, each robot cycle: a sample for the estimator (False: nothing to solve)."""
        if self.surface.estimator is None:  # estimation off: no reaction to compute
            return False
        # The reaction on the tool (cell frame) and the reference's velocity as the sliding
        # (the tool follows it; a difference of measured positions is noisier).
        self.surface.sample(s, -(self.R_task @ s.force), self.actuator.velocity)
        return False

    def observe_surface(self, s: ArmState, tau: float) -> None:
        """In contact, each outer step: an accepted estimate moves the path, the task frame
        and (with `adapt_gains`) the gains, bumplessly: x_d is kept, the law's correction
        takes the difference."""
        estimate = self.surface.due(s.t)
        if estimate is None:
            return
        f_d = np.array([0.0, 0.0, self.forces(tau)[0]])
        self.normal = estimate.normal
        self.R_task = task_frame(self.normal, self.R_task[:, 0])
        self.sensing.R_task = self.R_task
        self._adapt_gains(estimate.stiffness, f_d - s.force)
        x_0 = self.surface.place(self.path(tau).position)
        correction = self.R_task.T @ (self.actuator.x_d - x_0)
        self.law.reset(correction, f_d - s.force)

    def _adapt_gains(self, stiffness: float, error: FloatArray) -> None:
        """With `adapt_gains`: the rule's gains for an estimated stiffness seen in the data,
        bumpless, at most a factor 2 per update (a poor early estimate cannot jump the gains)."""
        settings = self.config.controller
        estimator = self.surface.estimator
        if not settings.estimation.adapt_gains or estimator is None:
            return
        if not isinstance(self.law, ForceLaw):  # a baseline law has no PI gains to tune
            return
        ratio = stiffness / self._designed_for
        if not estimator.stiffness_seen or 0.8 < ratio < 1.25:
            return
        design = self._designed_for * min(max(ratio, 0.5), 2.0)
        rule = settings.gain_rule
        gains = gains_for(design, self._period, lag_of(rule), rule.margin)
        self.law.retune(gains.kp, gains.ki, error)
        self._designed_for = design
        log.info("%s: gains for %.3g N/m: %s", self.name, design, gains.describe())

    def record_extra(self) -> dict[str, float]:
        """The surface estimate and the gains in use, beside the nominal ({} without)."""
        extra = self.surface.extra()
        if extra and isinstance(self.law, ForceLaw):
            extra["gain_kp"] = float(self.law.kp[2])
            extra["gain_ki"] = float(self.law.ki[2])
        return extra

    def task_time(self, t: float) -> float:
        """τ, the task clock at robot time `t` (0 outside tracking)."""
        return self.phase.time(t) if isinstance(self.phase, Track) else 0.0
