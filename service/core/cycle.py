"""One arm's control step: state, force, law, reference, safety, IK → a joint target.

`ArmController.step` is pure logic driven by robot feedback: time is the robot's (from the
feedback header), nothing here reads a clock or touches a socket. The daemon calls it once per
robot cycle; the outer force/motion law runs every `divider`-th cycle and the joint target is
held in between.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.adapters.egm.messages import MciState, MotorState, RobotFeedback
from forceplan.service.config import ExperimentConfig
from forceplan.service.core.kinematics import ArmKinematics
from forceplan.service.core.law import ForceLaw
from forceplan.service.core.supervisor import IN_CONTACT, State, Supervisor
from forceplan.service.core.tasks import ForceSchedule, Path
from forceplan.service.core.wrench import ToolLoad, WrenchProcessor

FloatArray = NDArray[np.float64]
log = logging.getLogger("forceplan.cycle")

TARE_SETTLE_S = 0.3  # s at rest at the pre-contact point before taring
TRANSFER_TURN_SPEED = 0.3  # rad/s of tool rotation while moving to the pre-contact point
UINT32_MS = 2**32
CYCLE_MS = 4


def task_frame(normal: FloatArray, axis_1: FloatArray | None = None) -> FloatArray:
    """Columns (t1, t2, z) with z = −n into the surface and t1 the projection of `axis_1`."""
    z = -np.asarray(normal, dtype=float)
    hint = np.array([1.0, 0.0, 0.0]) if axis_1 is None else np.asarray(axis_1, dtype=float)
    x = hint - float(hint @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - z[1] * z
    x /= np.linalg.norm(x)
    return np.column_stack((x, np.cross(z, x), z))


@dataclass
class StepOutput:
    """What one step decided: the joint target to send and what to record."""

    joints: FloatArray
    joint_speeds: FloatArray | None
    position: FloatArray
    quaternion: FloatArray
    cartesian_speeds: FloatArray | None
    t: float
    state: State
    outer: bool
    q: FloatArray
    x: FloatArray
    x_0: FloatArray
    x_d: FloatArray
    f: FloatArray
    f_d: FloatArray
    e_f: FloatArray
    x_f: FloatArray
    extra: dict[str, float] = field(default_factory=dict)


class _RobotClock:
    """The robot's uint32 millisecond header time as continuous seconds.

    A wrap of the uint32 continues; a jump backwards (the robot started a new EGM session, tm
    from 0 again) also continues one cycle after the last time seen, and sets `restarted`."""

    def __init__(self) -> None:
        self._last_ms: int | None = None
        self._offset = 0
        self.restarted = False

    def __call__(self, time_ms: int | None, fallback_s: float) -> float:
        self.restarted = False
        if time_ms is None:
            return fallback_s
        if self._last_ms is not None and time_ms < self._last_ms:
            if self._last_ms - time_ms > UINT32_MS // 2:
                self._offset += UINT32_MS
            else:
                self._offset += self._last_ms - time_ms + CYCLE_MS
                self.restarted = True
        self._last_ms = time_ms
        return (time_ms + self._offset) / 1000.0


class ArmController:
    """The outer loop of one arm (paper eq. 22–24) with approach, retract and safety."""

    def __init__(self, config: ExperimentConfig, arm: str) -> None:
        arm_config = next(a for a in config.cell.arms if a.name == arm)
        assert config.cell.surface is not None
        self.name = arm
        self.config = config
        tool = config.cell.tool
        base = pin.SE3(pin.rpy.rpyToMatrix(*arm_config.base_rpy), np.array(arm_config.base_xyz))
        tcp = pin.SE3(pin.rpy.rpyToMatrix(*tool.tcp_rpy), np.array(tool.tcp_xyz))
        self.kinematics = ArmKinematics(config.urdf_path, base=base, tcp=tcp)
        self._tcp_in_tool0 = np.array(tool.tcp_xyz, dtype=float)
        self.wrench = WrenchProcessor(
            ToolLoad(mass=tool.mass, com=np.array(tool.com_xyz, dtype=float)),
            cutoff_hz=config.controller.wrench_cutoff_hz,
        )
        self.normal = np.array(config.cell.surface.normal, dtype=float)
        self.R_task = task_frame(self.normal)
        controller = config.controller
        self.divider = controller.divider
        self.law = ForceLaw(
            controller.gain_vector("kp"),
            controller.gain_vector("ki"),
            np.array(controller.force_axes, dtype=float),
            config.safety.max_correction,
        )
        self.supervisor = Supervisor(arm, config.safety)
        self._clock = _RobotClock()
        self.last_t = 0.0
        self._cycle = 0
        self._load_task()
        # Set on the first feedback.
        self.q_d: FloatArray | None = None
        self.x_d = np.zeros(3)
        self.R_d = np.eye(3)
        self._qd_ff: FloatArray | None = None
        self._xd_ff = np.zeros(3)
        self._last_outer_t: float | None = None
        self._last_force_t: float | None = None
        self._force_task = np.zeros(3)
        self._ik_failures = 0
        self.counters: dict[str, int] = {}
        self.paused = False
        self._pause_started: float | None = None
        self._paused_total = 0.0
        self._start_requested = config.task.autostart
        self._stop_requested = False
        self._tare_requested = False
        self._after_retract = State.DONE

    # -- commands from the daemon / remote clients -------------------------------------------

    def _load_task(self) -> None:
        # Relative primitives (hold, line, sinusoid) start at the surface's point; a circle
        # carries its own centre.
        assert self.config.cell.surface is not None
        origin = np.array(self.config.cell.surface.point, dtype=float)
        self.path = Path(self.config.task.trajectory, origin, self.normal)
        self.forces = ForceSchedule(self.config.task.force)

    @property
    def task_time(self) -> float:
        if self.supervisor.state is not State.TRACK:
            return 0.0
        return self._task_time(self.last_t)

    def request_start(self) -> None:
        self._start_requested = True

    def request_stop(self) -> None:
        self._stop_requested = True

    def request_tare(self) -> None:
        self._tare_requested = True

    def set_paused(self, paused: bool) -> None:
        self.paused = paused

    # -- the step -----------------------------------------------------------------------------

    def step(self, feedback: RobotFeedback) -> StepOutput:
        t = self._clock(feedback.time_ms, self._cycle * CYCLE_MS / 1000.0)
        self.last_t = t
        if self._clock.restarted:
            self._count("robot_session_restarts")
            if self.supervisor.state not in (State.IDLE, State.DONE, State.FAULT):
                self._fault("the robot started a new EGM session mid-task", t, retract=False)
        q = np.asarray(feedback.joints, dtype=float)
        tool0 = self.kinematics.tool0_pose(q)
        R_ws = np.asarray(tool0.rotation)
        x = np.asarray(tool0.act(self._tcp_in_tool0))
        if self.q_d is None:
            self._hold_here(q, x, np.asarray(self.kinematics.tcp_pose(q).rotation))
        self._update_force(feedback, R_ws, t)
        self._check_robot(feedback, t)
        exceeded = self.supervisor.force_exceeded(self.normal_force)
        if exceeded and self.supervisor.state in IN_CONTACT:
            self._fault(exceeded, t)  # every robot cycle, not only at outer steps

        outer = self._cycle % self.divider == 0
        self._cycle += 1
        touched = self._contact_detected(t, x)
        if outer:
            dt = 0.0 if self._last_outer_t is None else t - self._last_outer_t
            self._last_outer_t = t
            x_0, f_d = self._outer_step(t, dt, x)
            self._solve(t)
        else:
            x_0, f_d = self._nominal
            if touched:
                self._solve(t)  # contact is an event: stop the descent now, not next sample
        e_f = f_d - self._force_task
        return StepOutput(
            joints=self.q_d.copy() if self.q_d is not None else q,
            joint_speeds=self._qd_ff,
            position=self.x_d.copy(),
            quaternion=_quaternion(self.R_d),
            cartesian_speeds=np.concatenate((self._xd_ff, np.zeros(3))),
            t=t,
            state=self.supervisor.state,
            outer=outer,
            q=q,
            x=x,
            x_0=x_0,
            x_d=self.x_d.copy(),
            f=self._force_task.copy(),
            f_d=f_d,
            e_f=e_f,
            x_f=self.law.correction.copy(),
        )

    def _hold_here(self, q: FloatArray, x: FloatArray, R: FloatArray) -> None:
        self.q_d = q.copy()
        self.x_d = x.copy()
        self.R_d = R.copy()
        self._nominal = (x.copy(), np.zeros(3))
        self._qd_ff = None
        self._xd_ff = np.zeros(3)

    def _update_force(self, feedback: RobotFeedback, R_ws: FloatArray, t: float) -> None:
        raw = feedback.measured_force
        if raw is None or not np.all(np.isfinite(raw)):
            self._count("force_missing")
        else:
            try:
                if self._tare_requested:
                    self.wrench.tare(raw, R_ws)
                    self._tare_requested = False
                wrench = self.wrench.process(raw, R_ws, t)
            except ValueError as exc:
                self._count("force_rejected")
                log.warning("%s: force sample rejected: %s", self.name, exc)
            else:
                env_world = R_ws @ wrench[:3]
                # F_e of the paper is the force the robot applies: minus the reaction.
                self._force_task = self.R_task.T @ (-env_world)
                self._last_force_t = t
        stale = (
            self._last_force_t is None or t - self._last_force_t > self.config.safety.force_timeout
        )
        if stale and self.supervisor.state in IN_CONTACT:
            self._fault("force signal lost or stale", t)

    def _check_robot(self, feedback: RobotFeedback, t: float) -> None:
        if self.supervisor.state in (State.IDLE, State.DONE, State.FAULT):
            return
        if feedback.motor_state is MotorState.OFF:
            self._fault("robot reports motors off (protective stop?)", t, retract=False)
        elif feedback.mci_state is MciState.ERROR:
            self._fault("robot reports an EGM (MCI) error", t, retract=False)

    @property
    def normal_force(self) -> float:
        return float(self._force_task[2])

    # -- the outer law and the phases ---------------------------------------------------------

    def _outer_step(self, t: float, dt: float, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        sup = self.supervisor
        state = sup.state
        if self._stop_requested:
            self._stop_requested = False
            self._start_requested = False
            if state in IN_CONTACT:
                self._begin_retract(t, State.DONE, "stop requested")
            elif state in (State.IDLE, State.DONE):
                sup.go(State.DONE, "stop requested", t)
            # A retract in progress finishes first; a fault stays until acknowledged.
        state = sup.state
        if self.paused and self._pause_started is None:
            self._pause_started = t
        if not self.paused and self._pause_started is not None:
            self._paused_total += t - self._pause_started
            self._pause_started = None

        x_0 = self.x_d.copy()
        f_d = np.zeros(3)
        x_d = self.x_d.copy()
        self._xd_ff = np.zeros(3)
        if state in (State.IDLE, State.DONE):
            if self._start_requested:
                self._start_requested = False
                self._begin_approach(t, x)
        elif state is State.APPROACH:
            x_0, x_d = self._approach(t, x)
        elif state in (State.CONTACT, State.TRACK):
            x_0, f_d, x_d = self._force_motion(t, dt)
        elif state is State.RETRACT:
            x_0, x_d = self._retract(t)
        self._nominal = (x_0, f_d)
        if sup.state in (State.IDLE, State.DONE, State.FAULT):
            return x_0, f_d
        limited = sup.limit_step(self.x_d, x_d, max(dt, 1e-3))
        if limited is not x_d:
            self._count("reference_rate_limited")
        problem = sup.outside_workspace(limited)
        if problem:
            self._fault(problem, t, retract=False)
            return x_0, f_d
        self.x_d = limited
        return x_0, f_d

    def _begin_approach(self, t: float, x: FloatArray) -> None:
        approach = self.config.task.approach
        start = self.path(0.0).position
        self._start_point = start
        self._pre_contact = start + self.normal * approach.clearance
        self._R_from = self.R_d.copy()
        distance = float(np.linalg.norm(self._pre_contact - x))
        self._turn = pin.log3(self._R_from.T @ self._goal_rotation())
        turn = float(np.linalg.norm(self._turn))
        duration = max(distance / approach.transfer_speed, turn / TRANSFER_TURN_SPEED, 0.5)
        self._transfer = (t, x.copy(), duration)
        self._phase = "transfer"
        self.law.reset()
        self.supervisor.clear_fault()
        self.supervisor.go(State.APPROACH, "start requested: transfer to the pre-contact point", t)

    def _goal_rotation(self) -> FloatArray:
        """Tool z along −n; tool x kept as near the tool's current x as possible, so the
        approach turns the tool the least."""
        return task_frame(self.normal, self._R_from[:, 0])

    def _approach(self, t: float, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        approach = self.config.task.approach
        if self._phase == "transfer":
            t0, origin, duration = self._transfer
            u = min((t - t0) / duration, 1.0)
            s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
            x_d = origin + s * (self._pre_contact - origin)
            self.R_d = self._R_from @ pin.exp3(s * self._turn)
            if u >= 1.0:
                self._phase = "settle"
                self._settle_until = t + TARE_SETTLE_S
            return x_d, x_d
        if self._phase == "settle":
            if t >= self._settle_until:
                self._tare_requested = True
                self._phase = "descend"
                self._descend_start = t
                log.info("%s: tared at the pre-contact point; descending", self.name)
            return self._pre_contact, self._pre_contact
        travel = approach.approach_speed * (t - self._descend_start)
        if travel > approach.clearance + approach.max_travel:
            self._fault(f"no contact after {travel * 1000:.0f} mm of descent", t)
            return self.x_d, self.x_d
        self._xd_ff = -self.normal * approach.approach_speed
        x_d = self._pre_contact - self.normal * travel
        return x_d, x_d

    def _contact_detected(self, t: float, x: FloatArray) -> bool:
        """Checked every robot cycle while descending. On contact the reference jumps back to
        the measured TCP (the robot lags its reference, so the reference is already deeper
        than the tool) and the law starts from there (bumpless)."""
        if self.supervisor.state is not State.APPROACH or self._phase != "descend":
            return False
        if self.normal_force <= self.config.task.approach.contact_force:
            return False
        self._contact_at = t
        self.x_d = x.copy()
        self._xd_ff = np.zeros(3)
        self._nominal = (self._start_point, np.zeros(3))
        depth = float((self._start_point - x) @ self.normal)
        self.law.reset(np.array([0.0, 0.0, depth]))
        self.supervisor.go(State.CONTACT, f"contact detected at {self.normal_force:.2f} N", t)
        return True

    def _task_time(self, t: float) -> float:
        paused = self._paused_total + (t - self._pause_started if self._pause_started else 0.0)
        return t - self._track_start - paused

    def _force_motion(self, t: float, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        sup = self.supervisor
        if sup.state is State.CONTACT:
            tau = 0.0
            if t - self._contact_at >= self.config.task.approach.settle_time:
                self._track_start = t
                self._paused_total = 0.0
                sup.go(State.TRACK, "contact settled: task clock starts", t)
        if sup.state is State.TRACK:
            tau = self._task_time(t)
            if tau >= self.config.task.duration:
                self._begin_retract(t, State.DONE, "task finished")
                return self.x_d, np.zeros(3), self.x_d
        sample = self.path(tau)
        f_n, _ = self.forces(tau)
        f_d = np.array([0.0, 0.0, f_n])
        e_f = f_d - self._force_task
        x_f = self.law.update(e_f, dt) if dt > 0.0 else self.law.correction
        if not self.paused and sup.state is State.TRACK:
            self._xd_ff = sample.velocity
        x_0 = sample.position
        return x_0, f_d, x_0 + self.R_task @ x_f

    def _begin_retract(self, t: float, then: State, reason: str) -> None:
        retract = self.config.task.retract
        self._after_retract = then
        self._retract_from = (t, self.x_d.copy())
        self._retract_duration = retract.distance / retract.speed
        self.supervisor.go(State.RETRACT, reason, t)

    def _retract(self, t: float) -> tuple[FloatArray, FloatArray]:
        t0, origin = self._retract_from
        u = min((t - t0) / self._retract_duration, 1.0)
        x_d = origin + self.normal * (self.config.task.retract.distance * u)
        if u >= 1.0:
            reason = self.supervisor.fault_reason or "retracted"
            self.supervisor.go(self._after_retract, reason, t)
            self.law.reset()
        else:
            self._xd_ff = self.normal * self.config.task.retract.speed
        return x_d, x_d

    def _fault(self, reason: str, t: float, *, retract: bool = True) -> None:
        sup = self.supervisor
        if sup.state is State.FAULT:
            return
        self._count("faults")
        if retract and sup.state is State.RETRACT:
            sup.fault_reason = reason
            self._after_retract = State.FAULT  # finish moving off the surface, then fault
        elif retract and sup.state in IN_CONTACT:
            sup.fault_reason = reason
            self._begin_retract(t, State.FAULT, reason)
        else:
            sup.go(State.FAULT, reason, t)
            self._qd_ff = None
            self._xd_ff = np.zeros(3)

    # -- inverse kinematics -------------------------------------------------------------------

    def _solve(self, t: float) -> None:
        assert self.q_d is not None
        if self.supervisor.state is State.FAULT:
            self._qd_ff = None
            return
        target = pin.SE3(self.R_d, self.x_d)
        result = self.kinematics.ik(target, self.q_d, position_tol=1e-7, rotation_tol=1e-6)
        if not result.ok:
            self._ik_failures += 1
            self._count(f"ik_{result.reason}")
            self._qd_ff = None
            if self._ik_failures >= self.config.safety.max_ik_failures:
                self._fault(f"IK failed {self._ik_failures} times ({result.reason})", t)
            return
        self._ik_failures = 0
        self.q_d = result.q
        self._qd_ff = (
            self._joint_speeds(result.q) if self.config.controller.speed_feedforward else None
        )

    def _joint_speeds(self, q: FloatArray) -> FloatArray | None:
        if not np.any(self._xd_ff):
            return np.zeros(6)
        jacobian = self.kinematics.jacobian(q)
        twist = np.concatenate((self._xd_ff, np.zeros(3)))
        try:
            speeds = np.linalg.solve(jacobian, twist)
        except np.linalg.LinAlgError:
            return None
        return np.asarray(speeds, dtype=float) if bool(np.all(np.isfinite(speeds))) else None

    def _count(self, what: str) -> None:
        self.counters[what] = self.counters.get(what, 0) + 1


def _quaternion(R: FloatArray) -> FloatArray:
    quat = pin.Quaternion(R)
    quat.normalize()
    return np.array([quat.w, quat.x, quat.y, quat.z])
