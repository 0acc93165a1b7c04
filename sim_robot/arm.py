"""One arm of the cell: plant + sealed servo + EGM motion layer + tool contact + F/T sensor."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.adapters.cellfile import ArmConfig, CellConfig
from forceplan.sim_robot.config import SimArmConfig, SimConfig
from forceplan.sim_robot.contact import true_plane
from forceplan.sim_robot.ftsensor import FtSensor
from forceplan.sim_robot.ik import DlsIk
from forceplan.sim_robot.kernel import INTEG, ControllerKernel, build_map
from forceplan.sim_robot.motion import Command, Mci, MotionLayer
from forceplan.sim_robot.motors import DriveParams
from forceplan.sim_robot.pads import PadFrame
from forceplan.sim_robot.plant import GRAVITY, Plant, build_model, rpy_to_matrix
from forceplan.sim_robot.servo import JointServo
from forceplan.sim_robot.supervision import Supervisor
from forceplan.sim_robot.vec import Vec, as_vec
from forceplan.sim_robot.world_config import IDEAL, TruthConfig

F64 = NDArray[np.float64]
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_HALF_DEG = np.deg2rad(0.5)  # EGM's default convergence criterion per joint


def _cross(a: F64, b: F64) -> F64:
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


@dataclass(frozen=True)
class ArmFeedback:
    """One cycle's state of an arm, SI, poses in the motion layer's `pose_frame`."""

    joints: F64
    joint_speeds: F64
    tcp_position: F64
    tcp_quaternion: F64  # [w, x, y, z]
    planned_joints: F64
    planned_position: F64
    planned_quaternion: F64
    measured_force: F64  # F/T reading, tool0 frame (environment on tool)
    motors_on: bool
    mci: Mci
    collision: bool
    converged: bool


class Arm:
    def __init__(
        self,
        urdf: str,
        cell: CellConfig,
        arm_cfg: ArmConfig,
        sim: SimConfig,
        sim_arm: SimArmConfig,
        rng: np.random.Generator,
        drive: DriveParams | None = None,
        truth: TruthConfig = IDEAL,
        base_true: pin.SE3 | None = None,
    ) -> None:
        """`base_true`: where the base really is ([sim.truth]); the controller believes `[cell]`
        (`self.base`): targets and the TCP feedback are in that frame, physics in the true one."""
        self.name = arm_cfg.name
        self.dt = 1.0 / sim.physics_hz
        self.drive = drive or DriveParams()
        self.base = pin.SE3(rpy_to_matrix(arm_cfg.base_rpy), np.array(arm_cfg.base_xyz))
        self.base_true = self.base if base_true is None else base_true
        self._rb = self.base_true.rotation.copy()
        self._pb_f = as_vec(self.base_true.translation)
        self._pad_buf = np.zeros((3, 4))
        self._wrench = np.zeros(6)  # force, moment about tool0 (base frame)
        self._base_is_origin = bool(np.array_equal(self._rb, np.eye(3)))
        tool = cell.tool
        if sim.tool_truth is not None:  # hook (issue 13): the real tool is not the nominal one
            tool = tool.model_copy(update=sim.tool_truth.model_dump(exclude_none=True))
        self.tool = tool
        model = build_model(urdf, tool, self._rb)
        self.model = model
        self.plant = Plant(model, self.drive, self.dt, np.array(sim_arm.initial_joints))
        self.kernel = ControllerKernel()
        kx = self.kernel.x
        self.servo = JointServo(model, self.drive, self.dt, integ=kx[INTEG])
        self.fid0 = model.getFrameId("tool0")
        self.fid_tcp = model.getFrameId("tcp")
        self.fid_tip = model.getFrameId("tip_centre")
        frame_to_base = (
            pin.SE3.Identity() if sim.motion.pose_frame == "base" else self.base.inverse()
        )
        self.frame_to_base = frame_to_base
        self._base_to_frame = frame_to_base.inverse()
        self.ik = DlsIk(model, "tcp", sim.motion.ik_max_iter, sim.motion.ik_tol_m)
        self.motion = MotionLayer(
            sim.motion,
            self.dt,
            self.plant.lower,
            self.plant.upper,
            self.plant.vmax,
            self.plant.q,
            self.ik,
            frame_to_base,
            state=kx,
            dead_time_s=truth.egm_dead_time_s,
        )
        _kernel_maps(self.kernel, self.motion, self.servo, self.plant, sim)
        self.use_kernel = True  # False: always the per-module path (tests compare both)
        self.supervisor = Supervisor(
            sim.supervision, self.plant.lower, self.plant.upper, self.plant.vmax
        )
        self.contact = true_plane(cell, sim, truth, self.base_true)
        self.sensor = FtSensor(sim.ft, self.dt, rng)
        # tool weight in tool0: f = R0ᵀ m g = R_tcp (R_tcpframeᵀ m g); moment = com × f
        self._gw = np.vstack([np.eye(3), _skew(np.array(tool.com_xyz))]) @ rpy_to_matrix(
            tool.tcp_rpy
        )
        self._mg = tool.mass * (self._rb.T @ GRAVITY)  # in the (true) base frame
        self._zero = np.zeros(6)
        self.tau_ext = np.zeros(6)
        self.contact_force = np.zeros(3)  # on the tool, base frame
        self.in_contact = False
        self.motors_on = True
        self.collision = False
        self.stop_reason = ""
        self.stopped = False
        self.max_contact_force = 0.0
        self.sensor.sample(self._zero)  # no contact at the start

    # --------------------------------------------------------------------------- physics
    def step(self) -> None:
        plant = self.plant
        m, d = plant.model, plant.data
        q, v = plant.q, plant.v
        pin.forwardKinematics(m, d, q, v)
        res = None
        tau_ext = None
        contact = self.contact
        # cheap test first: the tip sphere's centre is a frame of the model
        if (
            contact is not None
            and contact.centre_gap(pin.updateFramePlacement(m, d, self.fid_tip).translation) < 0.0
        ):
            o = pin.updateFramePlacement(m, d, self.fid_tcp)
            o0 = pin.updateFramePlacement(m, d, self.fid0)
            vel = pin.getFrameVelocity(m, d, self.fid0, LWA)
            z_tool = o.rotation[:, 2]  # the TCP frame's z is the tool z
            res = contact.force(o.translation, z_tool, o0.translation, vel.linear, vel.angular)
        if res is not None:
            f, pc = res
            o0 = d.oMf[self.fid0]
            self.sensor.sample(self._external(f, _cross(pc - o0.translation, f), o0))
            tau_ext = self.tau_ext
        else:
            self._no_contact()
        self._actuate(tau_ext)

    def _no_contact(self) -> None:
        if self.in_contact:
            self.in_contact = False
            self.tau_ext = np.zeros(6)
            self.contact_force = np.zeros(3)
        self.sensor.sample(self._zero)

    def _actuate(self, tau_ext: F64 | None) -> None:
        """The closed controller's tick and the integration step, with external torques Jᵀ F."""
        plant = self.plant
        q, v = plant.q, plant.v
        if self.motors_on:
            mo = self.motion
            volts = None
            if self.use_kernel and (not mo.ramping or not mo.running):
                volts = self.kernel.step(mo.running, q, v, mo.v_sp)
            if volts is None:  # exact per-module path (ramp-in, or a clamp acts)
                mo.tick(q)
                volts = self.servo.update(q, v, mo.q_sp, mo.v_sp)
        else:
            volts = self._zero
        plant.step(volts, tau_ext)

    # ------------------------------------------------------------------ the two-arm world
    def pad_frame(self) -> PadFrame:
        """Start of a physics step in the object world: the pad (TCP) in the cell frame as it
        really is: centre, face normal (tool z), velocity of the centre, angular velocity."""
        m, d = self.plant.model, self.plant.data
        pin.forwardKinematics(m, d, self.plant.q, self.plant.v)
        o = pin.updateFramePlacement(m, d, self.fid_tcp)
        vel = pin.getFrameVelocity(m, d, self.fid_tcp, LWA)
        buf = self._pad_buf  # columns: centre, normal, velocity, angular velocity (base frame)
        hom = o.homogeneous  # one conversion each, not four
        twist = vel.vector
        buf[:, 0] = hom[:3, 3]
        buf[:, 1] = hom[:3, 2]
        buf[:, 2] = twist[:3]
        buf[:, 3] = twist[3:]
        rows = (buf if self._base_is_origin else self._rb @ buf).tolist()
        (px, nx, vx, wx), (py, ny, vy, wy), (pz, nz, vz, wz) = rows
        bx, by, bz = self._pb_f
        return (px + bx, py + by, pz + bz), (nx, ny, nz), (vx, vy, vz), (wx, wy, wz)

    def step_pad(self, force: Vec | None, moment: Vec | None) -> None:
        """Finish the step begun by `pad_frame`: the object's wrench on the pad (cell frame,
        moment about the pad centre) acts on the arm and is what the F/T sensor measures."""
        if force is None or moment is None:
            self._no_contact()
            self._actuate(None)
            return
        m, d = self.plant.model, self.plant.data
        rbt = self._rb.T
        f = rbt @ np.array(force)
        o0 = pin.updateFramePlacement(m, d, self.fid0)
        moment0 = rbt @ np.array(moment) + _cross(self._pad_buf[:, 0] - o0.translation, f)
        self.sensor.sample(self._external(f, moment0, o0))
        self._actuate(self.tau_ext)

    def _external(self, f: F64, moment0: F64, o0: pin.SE3) -> F64:
        """An external force f and moment about tool0 (base frame): Jᵀ F for the dynamics,
        supervision, and the wrench in tool0 axes for the sensor (returned)."""
        m, d = self.plant.model, self.plant.data
        jac = pin.computeFrameJacobian(m, d, self.plant.q, self.fid0, LWA)
        wrench = self._wrench
        wrench[:3] = f
        wrench[3:] = moment0
        self.tau_ext = jac.T @ wrench
        self.contact_force = f
        self.in_contact = True
        w: F64 = (o0.rotation.T @ wrench.reshape(2, 3).T).T.reshape(6)  # both into tool0 axes
        fn = math.sqrt(float(f @ f))
        if fn > self.max_contact_force:
            self.max_contact_force = fn
        if self.motors_on:
            why = self.supervisor.collision(fn, self.tau_ext)
            if why is not None:
                self.protective_stop(why, collision=True)
        return w

    def protective_stop(self, reason: str, *, collision: bool) -> None:
        self.motors_on = False
        self.plant.locked = True
        self.collision = self.collision or collision
        self.stop_reason = reason
        self.stopped = True
        self.motion.stop(0.0, reason, error=True)
        self.servo.reset()

    def check_limits(self) -> None:
        """Once per cycle."""
        if not self.motors_on:
            return
        why = self.supervisor.limits(self.plant.q, self.plant.v)
        if why is not None:
            self.protective_stop(why, collision=False)

    # --------------------------------------------------------------------------- EGM side
    def accept(self, cmd: Command, now: float) -> None:
        if self.motors_on:
            self.motion.accept(cmd, now)

    def feedback(self) -> ArmFeedback:
        m, d = self.model, self.plant.data
        q = self.plant.q.copy()
        q_sp = self.motion.q_sp.copy()
        to_frame = self._base_to_frame
        pin.forwardKinematics(m, d, q)
        tcp_b = pin.updateFramePlacement(m, d, self.fid_tcp)
        weight = self._weight(tcp_b.rotation)
        tcp = to_frame * tcp_b
        pin.forwardKinematics(m, d, q_sp)
        plan = to_frame * pin.updateFramePlacement(m, d, self.fid_tcp)
        conv = bool((np.abs(q - self.motion.q_target) < _HALF_DEG).all())
        return ArmFeedback(
            joints=q,
            joint_speeds=self.plant.v.copy(),
            tcp_position=tcp.translation.copy(),
            tcp_quaternion=_quat(tcp.rotation),
            planned_joints=q_sp,
            planned_position=plan.translation.copy(),
            planned_quaternion=_quat(plan.rotation),
            measured_force=self.sensor.read(weight),
            motors_on=self.motors_on,
            mci=self.motion.mci,
            collision=self.collision,
            converged=conv,
        )

    def _weight(self, r_base_tcp: F64) -> F64:
        """The tool's weight as the sensor sees it (tool0 frame), TCP orientation given."""
        out: F64 = self._gw @ (r_base_tcp.T @ self._mg)
        return out

    def tool_weight(self) -> F64:
        """The tool's weight seen by the sensor at the current pose (tool0 frame)."""
        m, d = self.model, self.plant.data
        pin.forwardKinematics(m, d, self.plant.q)
        return self._weight(pin.updateFramePlacement(m, d, self.fid_tcp).rotation)

    def r_world_tool0(self) -> F64:
        """The flange's (sensor's) orientation in the world, now."""
        m, d = self.model, self.plant.data
        pin.forwardKinematics(m, d, self.plant.q)
        r: F64 = self.base.rotation @ pin.updateFramePlacement(m, d, self.fid0).rotation
        return r

    def tcp_world(self) -> pin.SE3:
        """The TCP where it really is (true base), in the cell frame."""
        m, d = self.model, self.plant.data
        pin.forwardKinematics(m, d, self.plant.q)
        out: pin.SE3 = self.base_true * pin.updateFramePlacement(m, d, self.fid_tcp)
        return out


def _kernel_maps(
    kernel: ControllerKernel, motion: MotionLayer, servo: JointServo, plant: Plant, sim: SimConfig
) -> None:
    """The motion layer + PID as one affine map per session state (kernel.py)."""
    kp, ki, kd = servo.gains
    for running in (True, False):
        kernel.maps[running] = build_map(
            alpha=motion.alpha,
            k=sim.motion.gain_k * sim.motion.pos_corr_gain,
            dt=plant.dt,
            kp=kp,
            ki=ki,
            kd=kd,
            vmax=plant.vmax,
            lower=plant.lower,
            upper=plant.upper,
            umax=servo.v_max,
            running=running,
        )


def _skew(a: F64) -> F64:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _quat(rot: F64) -> F64:
    # Fortran order: pinocchio's Quaternion(matrix) leaks ~76 B a call for a C-ordered array
    qt = pin.Quaternion(np.asfortranarray(rot))
    qt.normalize()
    return np.array([qt.w, qt.x, qt.y, qt.z])
