"""Two arms holding one object: the cooperative cell step (paper eq. 40–51 with eq. 22–24).

The cell decides both arms' references from both arms' states. Before the grasp each arm
moves on its own (to its pre-grasp pose, then closes along the grasp axis until its pad
touches). Once both touch, the object is the task: its absolute pose follows the staged
motion, the relative (grasp) force is controlled by a PI law whose correction changes the
pads' relative position — in all three directions, so a calibration error between the bases
does not build up internal force — and a stage that pushes makes one absolute direction
force-controlled. Forces are the reactions the pads measure (see `service.core.cooperative`).

Cooperative safety: if either arm faults, loses feedback or its force, both hold where they
are (a retract would drop the object) and the cell faults until an operator's `stop`.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from forceplan.service.config import ExperimentConfig
from forceplan.service.cooperative_config import AXES, CooperativeTaskConfig
from forceplan.service.core.actuation import Reference
from forceplan.service.core.arm import ArmParts, make_arm_parts
from forceplan.service.core.cooperative import (
    Pose,
    absolute_pose,
    absolute_wrench,
    arm_poses,
    relative_in_absolute,
    relative_wrench,
)
from forceplan.service.core.cycle import (
    ArmStep,
    CommandRefused,
    StepRecord,
    check_setpoint,
    check_startable,
)
from forceplan.service.core.identify import LoadIdentResult
from forceplan.service.core.law import ForceLaw
from forceplan.service.core.object_path import ObjectPath, ObjectSample
from forceplan.service.core.robot import FloatArray, RobotMode, RobotState
from forceplan.service.core.sensing import ArmState
from forceplan.service.core.supervisor import State, Supervisor
from forceplan.service.core.tasks import ForceSchedule

log = logging.getLogger("forceplan.cooperative")
ZERO3 = np.zeros(3)
RESTING = frozenset({State.IDLE, State.DONE, State.FAULT})
SETTLE_S = 0.3
FLIP_X = np.diag([1.0, -1.0, -1.0])  # a half turn about x (its own inverse)


@dataclass(eq=False)
class CoopArm:
    """One of the two arms as the daemon and the operator see it."""

    parts: ArmParts
    last_t: float = 0.0
    normal_force: float = 0.0  # N, what the pad presses along its own z
    task_time: float = 0.0
    paused: bool = False
    epoch: int | None = None
    touched: int = 0  # consecutive cycles with the pad pressing while closing
    nominal: FloatArray = field(default_factory=lambda: np.zeros(3))

    @property
    def name(self) -> str:
        return self.parts.name

    @property
    def supervisor(self) -> Supervisor:
        return self.parts.supervisor

    @property
    def counters(self) -> Counter[str]:
        return self.parts.counters

    @property
    def state(self) -> State:
        return self.parts.supervisor.state


@dataclass(eq=False)
class Grasp:
    """What the grasp fixed when both pads touched: the pads' relative pose in their absolute
    frame (kept, corrected by the relative force law), and the object frame in that absolute
    frame (the object's axes name the task's directions; the pads' mean frame does not)."""

    t0: float
    path: ObjectPath  # the object's pose: its centre and its frame
    relative: Pose
    object_in_absolute: FloatArray
    rotation_0: FloatArray  # the object's frame at the grasp


# long: ~500 lines, over the 250 of service/'s rule. The phases (approach per pad, the held
# object, release) share the grasp's state; they are to become phase objects as the surface
# task's are (service/core/phases.py) — not done in this step, noted in issue 11.
class CooperativeCell:
    """The cell controller of a cooperative task (same face as `CellController`)."""

    def __init__(self, config: ExperimentConfig) -> None:
        assert isinstance(config.task, CooperativeTaskConfig)
        self.config = config
        self.task: CooperativeTaskConfig = config.task
        names = self.task.arms
        self.arms = {name: CoopArm(make_arm_parts(config, name)) for name in names}
        for arm in self.arms.values():
            arm.parts.sensing.R_task = np.eye(3)  # forces in the world frame
        obj = config.cell.object
        if obj is None:
            raise ValueError("a cooperative task needs [cell.object]")
        self.object_rotation = np.asarray(pin.rpy.rpyToMatrix(*obj.rpy))
        self.object_centre = np.array(obj.xyz, dtype=float)
        axis = AXES[self.task.grasp.axis]
        self.grasp_axis_object = np.eye(3)[axis]
        size = obj.size or (obj.diameter or 0.0,) * 3
        half = size[axis] / 2.0
        self.half_width = float(half)
        controller = config.controller
        self.divider = controller.divider
        gains = controller.gain_vector("kp"), controller.gain_vector("ki")
        self.relative_law = ForceLaw(*gains, np.ones(3), config.safety.max_correction)
        self.push_law = ForceLaw(*gains, np.zeros(3), config.safety.max_correction)
        self.grasp_forces = ForceSchedule(
            [
                stage.grasp_force.model_copy(update={"start": stage.start})
                for stage in self.task.stages
            ]
        )
        self.phase = "idle"
        self.grasp: Grasp | None = None
        self.record: StepRecord | None = None
        self._cycle = 0
        self._last_outer_t: float | None = None
        self._start_requested = self.task.autostart
        self._stop_requested = False
        self._phase_t0 = 0.0
        self._paused_total = 0.0
        self._paused_at: float | None = None

    # -- the cell's face ----------------------------------------------------------------------

    @property
    def resting(self) -> bool:
        return all(arm.state in RESTING for arm in self.arms.values())

    def object_records(self) -> dict[str, StepRecord]:
        return {} if self.record is None else {"object": self.record}

    def request_stop(self) -> None:
        self._stop_requested = True

    def feedback_lost(self) -> None:
        self._fault("robot feedback lost (watchdog)", None)

    def start(self) -> None:
        check_startable(self.arms)
        self._start_requested = True

    def stop(self) -> None:
        if self.phase == "fault":
            self._enter("done", State.DONE, "fault acknowledged by stop", self._t())
        else:
            self._stop_requested = True

    def pause(self) -> None:
        if self.phase != "hold":
            raise CommandRefused("nothing to pause: the object is not held")
        for arm in self.arms.values():
            arm.paused = True

    def resume(self) -> None:
        if not any(arm.paused for arm in self.arms.values()):
            raise CommandRefused("not paused")
        for arm in self.arms.values():
            arm.paused = False

    def tare(self) -> None:
        if self.phase not in ("idle", "done", "fault"):
            raise CommandRefused(f"the cell is {self.phase}: tare with the pads free")
        for arm in self.arms.values():
            arm.parts.sensing.request_tare()

    def set_force(self, newtons: float) -> None:
        check_setpoint(self.config, newtons)
        self.grasp_forces.override = newtons

    def identify_load(self, tilt: float | None = None) -> None:
        raise CommandRefused(
            "load identification turns each tool alone in free space: run it with a surface "
            "task loaded (the identified load stays when a cooperative task is loaded)"
        )

    def take_load_results(self) -> list[LoadIdentResult]:
        return []

    def use_load(self, result: LoadIdentResult) -> None:
        if result.arm in self.arms:
            self.arms[result.arm].parts.sensing.wrench.use_load(result.fit.tool, result.fit.bias)

    # -- the step -----------------------------------------------------------------------------

    def step(self, states: Mapping[str, RobotState]) -> dict[str, ArmStep]:
        sensed = {name: self._sense(arm, states[name]) for name, arm in self.arms.items()}
        outer = self._cycle % self.divider == 0
        self._cycle += 1
        if self.phase == "close":
            self._watch_touch(sensed)
        if outer:
            self._outer(sensed)
        return {
            name: ArmStep(arm.parts.actuator.target(), self._arm_record(arm, sensed[name], outer))
            for name, arm in self.arms.items()
        }

    def _sense(self, arm: CoopArm, robot: RobotState) -> ArmState:
        s = arm.parts.sensing.sense(robot)
        arm.last_t = s.t
        arm.normal_force = float(s.force @ s.R[:, 2])
        if s.epoch != arm.epoch:
            first = arm.epoch is None
            arm.epoch = s.epoch
            arm.parts.actuator.hold(s)  # every new session starts from a hold where it is
            if not first and self.phase not in ("idle", "done", "fault"):
                self._fault(f"{arm.name}: the robot started a new session mid-task", None)
        if self.phase not in ("idle", "done", "fault"):
            problem = self._arm_problem(s)
            if problem:
                self._fault(f"{arm.name}: {problem}", None)
        return s

    def _arm_problem(self, s: ArmState) -> str | None:
        if not s.motors_on:
            return "robot reports motors off (protective stop?)"
        if s.mode is RobotMode.ERROR:
            return "robot reports an EGM (MCI) error"
        if s.force_age() > self.config.safety.force_timeout:
            why = f" ({s.force_problem})" if s.force_problem else ""
            return f"force signal lost or stale{why}"
        if abs(float(s.force @ s.R[:, 2])) > self.config.safety.max_force:
            return f"pad force above the {self.config.safety.max_force:g} N limit"
        return None

    def _outer(self, sensed: Mapping[str, ArmState]) -> None:
        t = max(s.t for s in sensed.values())
        dt = 0.0 if self._last_outer_t is None else t - self._last_outer_t
        self._last_outer_t = t
        self._take_requests(sensed, t)
        handler = getattr(self, f"_outer_{self.phase}", None)
        if handler is None:  # idle, done, fault: hold
            for arm in self.arms.values():
                arm.parts.actuator.stop_feedforward()
            return
        references = handler(sensed, t, dt)
        for name, reference in references.items():
            arm = self.arms[name]
            arm.nominal = reference.x_0
            problem = arm.parts.actuator.move(reference, dt) or arm.parts.actuator.solve()
            if problem:
                self._fault(f"{name}: {problem}", sensed)
                return

    def _take_requests(self, sensed: Mapping[str, ArmState], t: float) -> None:
        if self._stop_requested:
            self._stop_requested = self._start_requested = False
            if self.phase == "hold":
                self._begin_release(sensed, t, "stop requested")
            elif self.phase in ("transfer", "settle", "close"):
                self._hold_all(sensed)
                self._enter("done", State.DONE, "stop requested", t)
        elif self._start_requested and self.phase in ("idle", "done"):
            self._start_requested = False
            self._begin_transfer(sensed, t)

    # -- before the grasp: each arm on its own ------------------------------------------------

    def _pad_goals(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Each pad's pre-grasp point and its z (towards the object), world frame."""
        axis = self.object_rotation @ self.grasp_axis_object  # from pad 1 to pad 2
        offset = self.half_width + self.task.grasp.clearance
        first, second = self.task.arms
        return {
            first: (self.object_centre - offset * axis, axis),
            second: (self.object_centre + offset * axis, -axis),
        }

    def _begin_transfer(self, sensed: Mapping[str, ArmState], t: float) -> None:
        self.relative_law.reset()
        self.push_law.reset()
        self.grasp = None
        self._transfer = {}
        speed = self.task.grasp.transfer_speed
        for name, (point, z) in self._pad_goals().items():
            actuator = self.arms[name].parts.actuator
            R_goal = _frame_with_z(z, actuator.R_d[:, 0])
            turn = pin.log3(actuator.R_d.T @ R_goal)
            distance = float(np.linalg.norm(point - actuator.x_d))
            duration = max(distance / speed, float(np.linalg.norm(turn)) / 0.3, 0.5)
            self._transfer[name] = (actuator.x_d.copy(), actuator.R_d.copy(), point, turn, duration)
        self._enter("transfer", State.APPROACH, "start requested: to the pre-grasp poses", t)

    def _outer_transfer(
        self, sensed: Mapping[str, ArmState], t: float, dt: float
    ) -> dict[str, Reference]:
        references, done = {}, True
        for name, (origin, R_from, point, turn, duration) in self._transfer.items():
            u = min((t - self._phase_t0) / duration, 1.0)
            s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
            x_d = origin + s * (point - origin)
            references[name] = Reference(x_d, x_d, R_from @ pin.exp3(s * turn), ZERO3, ZERO3)
            done = done and u >= 1.0
        if done:
            self._settle_forces: list[float] = []
            self._enter("settle", State.APPROACH, "at the pre-grasp poses", t)
        return references

    def _outer_settle(
        self, sensed: Mapping[str, ArmState], t: float, dt: float
    ) -> dict[str, Reference]:
        self._settle_forces.extend(float(np.linalg.norm(s.force)) for s in sensed.values())
        if t - self._phase_t0 >= SETTLE_S:
            noise = float(np.std(self._settle_forces))
            if noise > self.config.safety.max_force_noise:
                self._fault(f"force signal too noisy at rest ({noise:.2f} N std)", sensed)
                return {}
            for arm in self.arms.values():
                arm.parts.sensing.request_tare()
                arm.touched = 0
            self._enter("close", State.APPROACH, "tared; closing the pads", t)
        return {}

    def _outer_close(
        self, sensed: Mapping[str, ArmState], t: float, dt: float
    ) -> dict[str, Reference]:
        grasp = self.task.grasp
        travel = grasp.close_speed * (t - self._phase_t0)
        if travel > grasp.clearance + grasp.max_travel:
            self._fault(f"the pads met nothing after {travel * 1000:.0f} mm", sensed)
            return {}
        references = {}
        for name, (point, z) in self._pad_goals().items():
            if self.arms[name].touched >= grasp.contact_cycles:
                continue  # this pad touches: it holds while the other closes
            x_d = point + z * travel
            R_d = self.arms[name].parts.actuator.R_d
            references[name] = Reference(x_d, x_d, R_d, z * grasp.close_speed, ZERO3)
        return references

    def _watch_touch(self, sensed: Mapping[str, ArmState]) -> None:
        grasp = self.task.grasp
        goals = self._pad_goals()
        for name, arm in self.arms.items():
            s = sensed[name]
            if arm.touched >= grasp.contact_cycles:
                continue
            arm.touched = arm.touched + 1 if arm.normal_force > grasp.contact_force else 0
            if arm.touched < grasp.contact_cycles:
                continue
            point, z = goals[name]
            gap = float((s.x - point) @ z) - grasp.clearance  # 0 at the nominal face
            if abs(gap) > grasp.contact_tolerance:
                self._fault(f"{name}: touch {gap * 1000:+.1f} mm from the nominal face", sensed)
                return
            arm.parts.actuator.hold(s)
            log.info("%s: pad touches at %.2f N", name, arm.normal_force)
        if all(arm.touched >= grasp.contact_cycles for arm in self.arms.values()):
            self._begin_hold(sensed)

    # -- the object held ----------------------------------------------------------------------

    def _poses(self, sensed: Mapping[str, ArmState]) -> tuple[Pose, Pose]:
        """Each pad's grasp frame: pad 1's TCP frame, and pad 2's turned π about its x, so both
        z point from pad 1 to pad 2. Facing pads are then near the identity relative to each
        other, far from eq. 41's singularity at ϑ_21 = π (where the half axis is undefined)."""
        first, second = self.task.arms
        return (
            Pose(sensed[first].x, sensed[first].R),
            Pose(sensed[second].x, sensed[second].R @ FLIP_X),
        )

    def _begin_hold(self, sensed: Mapping[str, ArmState]) -> None:
        pad_1, pad_2 = self._poses(sensed)
        absolute = absolute_pose(pad_1, pad_2)
        t = max(s.t for s in sensed.values())
        object_in_absolute = absolute.rotation.T @ self.object_rotation
        self.grasp = Grasp(
            t0=t,
            path=ObjectPath(self.task.stages, absolute.position, self.object_rotation),
            relative=relative_in_absolute(pad_1, pad_2),
            object_in_absolute=object_in_absolute,
            rotation_0=self.object_rotation,
        )
        self.relative_law.reset()
        self._paused_total, self._paused_at = 0.0, None
        self._enter("hold", State.TRACK, "both pads touch: the task clock starts", t)

    def _task_time(self, t: float) -> float:
        assert self.grasp is not None
        paused = self.arms[self.task.arms[0]].paused
        if paused and self._paused_at is None:
            self._paused_at = t
        elif not paused and self._paused_at is not None:
            self._paused_total += t - self._paused_at
            self._paused_at = None
        now_paused = 0.0 if self._paused_at is None else t - self._paused_at
        return t - self.grasp.t0 - self._paused_total - now_paused

    def _outer_hold(
        self, sensed: Mapping[str, ArmState], t: float, dt: float
    ) -> dict[str, Reference]:
        assert self.grasp is not None
        tau = self._task_time(t)
        for arm in self.arms.values():
            arm.task_time = tau
        if tau >= self.task.duration:
            self._begin_release(sensed, t, "task finished")
            return {}
        measured = self._object_forces(sensed)
        problem = self._grasp_problem(measured["relative"], tau)
        if problem:
            self._fault(problem, sensed)
            return {}
        return self._object_references(sensed, tau, dt, measured)

    def _object_rotation(self, sensed: Mapping[str, ArmState]) -> FloatArray:
        assert self.grasp is not None
        pads_frame = absolute_pose(*self._poses(sensed)).rotation
        return pads_frame @ self.grasp.object_in_absolute

    def _object_forces(self, sensed: Mapping[str, ArmState]) -> dict[str, FloatArray]:
        """Reactions on the pads in the object frame (as the pads measure it now)."""
        first, second = self.task.arms
        R_a = self._object_rotation(sensed)
        reaction_1 = np.concatenate((-sensed[first].force, ZERO3))
        reaction_2 = np.concatenate((-sensed[second].force, ZERO3))
        return {
            "relative": R_a.T @ relative_wrench(reaction_1, reaction_2)[:3],
            "absolute": R_a.T @ absolute_wrench(reaction_1, reaction_2)[:3],
            "R_a": R_a,
        }

    def _grasp_problem(self, relative: FloatArray, tau: float) -> str | None:
        squeeze = float(relative @ self.grasp_axis_object)
        safety = self.config.safety
        if squeeze < self.task.grasp.contact_force and tau > 1.0:
            return f"object lost from the grasp (grasp force {squeeze:.1f} N)"
        if squeeze > safety.max_grasp_force:
            return f"grasp force {squeeze:.1f} N above the {safety.max_grasp_force:g} N crush limit"
        built = self.grasp_forces(tau)[0] >= safety.min_grasp_force
        if built and squeeze < safety.min_grasp_force and tau > 2.0:
            return f"grasp force {squeeze:.1f} N below the {safety.min_grasp_force:g} N slip limit"
        return None

    def _object_references(
        self,
        sensed: Mapping[str, ArmState],
        tau: float,
        dt: float,
        measured: dict[str, FloatArray],
    ) -> dict[str, Reference]:
        assert self.grasp is not None
        sample = self.grasp.path(tau)
        stage = self.grasp.path.stage(tau)
        f_rd = self.grasp_axis_object * self.grasp_forces(tau)[0]
        x_fr = self.relative_law.update(f_rd - measured["relative"], dt) if dt > 0 else ZERO3
        position = sample.position.copy()
        if stage.push is not None:
            axis = np.eye(3)[AXES[stage.push_axis]]
            if not np.array_equal(self.push_law.selection, axis):
                self.push_law.selection = axis
                self.push_law.reset()
            f_ad = axis * ForceSchedule([stage.push])(tau - stage.start)[0]
            x_fa = self.push_law.update(f_ad - measured["absolute"], dt) if dt > 0 else ZERO3
            position = position - sample.rotation @ x_fa
        to_absolute = self.grasp.object_in_absolute
        relative = Pose(
            self.grasp.relative.position - to_absolute @ x_fr, self.grasp.relative.rotation
        )
        pads_frame = sample.rotation @ to_absolute.T  # the pads' absolute frame
        nominal = arm_poses(Pose(sample.position, pads_frame), self.grasp.relative)
        commanded = arm_poses(Pose(position, pads_frame), relative)
        velocity = ZERO3 if any(a.paused for a in self.arms.values()) else sample.velocity
        self.record = self._object_record(sensed, tau, sample, position, f_rd, measured, x_fr)
        flips = (np.eye(3), FLIP_X)  # back from grasp frames to the pads' TCP frames
        return {
            name: Reference(nom.position, cmd.position, cmd.rotation @ flip, velocity, ZERO3)
            for name, nom, cmd, flip in zip(self.task.arms, nominal, commanded, flips, strict=True)
        }

    def _begin_release(self, sensed: Mapping[str, ArmState], t: float, reason: str) -> None:
        self._release_from = {
            name: (arm.parts.actuator.x_d.copy(), -arm.parts.actuator.R_d[:, 2])
            for name, arm in self.arms.items()
        }
        self._enter("release", State.RETRACT, reason, t)

    def _outer_release(
        self, sensed: Mapping[str, ArmState], t: float, dt: float
    ) -> dict[str, Reference]:
        grasp = self.task.grasp
        u = min((t - self._phase_t0) * grasp.release_speed / grasp.release_distance, 1.0)
        references = {}
        for name, (origin, away) in self._release_from.items():
            x_d = origin + away * grasp.release_distance * u
            R_d = self.arms[name].parts.actuator.R_d
            speed = ZERO3 if u >= 1.0 else away * grasp.release_speed
            references[name] = Reference(x_d, x_d, R_d, speed, ZERO3)
        if u >= 1.0:
            self._enter("done", State.DONE, "released", t)
        return references

    # -- faults and records -------------------------------------------------------------------

    def _fault(self, reason: str, sensed: Mapping[str, ArmState] | None) -> None:
        if self.phase == "fault":
            return
        if sensed is not None:
            self._hold_all(sensed)
        for arm in self.arms.values():
            arm.counters["faults"] += 1
            arm.parts.actuator.stop_feedforward()
        self._enter("fault", State.FAULT, reason, self._t())
        log.warning("cell fault: %s (both arms hold)", reason)

    def _hold_all(self, sensed: Mapping[str, ArmState]) -> None:
        for name, arm in self.arms.items():
            arm.parts.actuator.hold(sensed[name])

    def _enter(self, phase: str, state: State, reason: str, t: float) -> None:
        self.phase = phase
        self._phase_t0 = t
        for arm in self.arms.values():
            arm.supervisor.go(state, reason, t)

    def _t(self) -> float:
        return max(arm.last_t for arm in self.arms.values())

    def _arm_record(self, arm: CoopArm, s: ArmState, outer: bool) -> StepRecord:
        actuator = arm.parts.actuator
        return StepRecord(
            t=s.t,
            state=arm.state,
            outer=outer,
            q=s.q,
            q_d=actuator.q_d.copy(),
            x=s.x,
            x_0=arm.nominal,
            x_d=actuator.x_d.copy(),
            f=s.force,
            f_d=ZERO3,
            e_f=-s.force,
            x_f=actuator.x_d - arm.nominal,
        )

    def _object_record(
        self,
        sensed: Mapping[str, ArmState],
        tau: float,
        sample: ObjectSample,
        position: FloatArray,
        f_rd: FloatArray,
        measured: dict[str, FloatArray],
        x_fr: FloatArray,
    ) -> StepRecord:
        assert self.grasp is not None
        absolute = absolute_pose(*self._poses(sensed))
        turn = pin.log3(self.grasp.rotation_0.T @ self._object_rotation(sensed))
        turn_d = pin.log3(self.grasp.rotation_0.T @ sample.rotation)
        stage = self.grasp.path.stage(tau)
        push_d = 0.0
        if stage.push is not None:
            push_d = ForceSchedule([stage.push])(tau - stage.start)[0]
        extra = {"tau": tau, "stage": float(self.grasp.path.stage_index(tau)), "f_push_d": push_d}
        for i, axis in enumerate("xyz"):  # the object's turn since the grasp, about its axes
            extra[f"theta_{axis}"] = float(turn[i])
            extra[f"theta_{axis}_d"] = float(turn_d[i])
            extra[f"f_a{axis}"] = float(measured["absolute"][i])
        return StepRecord(
            t=self._t(),
            state=State.TRACK,
            outer=True,
            q=np.zeros(6),
            q_d=np.zeros(6),
            x=absolute.position,
            x_0=sample.position,
            x_d=position,
            f=measured["relative"],
            f_d=f_rd,
            e_f=f_rd - measured["relative"],
            x_f=x_fr,
            extra=extra,
        )


def _frame_with_z(z: FloatArray, x_hint: FloatArray) -> FloatArray:
    """A rotation whose z is `z` and whose x is the projection of `x_hint` (least turn)."""
    z = z / np.linalg.norm(z)
    x = x_hint - float(x_hint @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 0.0, 1.0]) - z[2] * z
    x = x / np.linalg.norm(x)
    return np.column_stack((x, np.cross(z, x), z))
