"""Rigid-body arm (paper eq. 1, 15) driven by the motors of `motors.py`, fixed-step integrated.

Integrator: semi-implicit (symplectic) Euler with the joint damping treated *implicitly*.
The voltage-driven motors give every joint a large linear damping D_m = r² K_a K_b / R_a
(≈ 12 000 N m s/rad on axis 1 against ≈ 40 kg m² of inertia: a 3 ms time constant; on the
wrist 300 N m s/rad against 1 kg m²), and the regularised Coulomb friction is stiffer still
near q̇ = 0. Explicit Euler at 1 kHz would diverge (D dt / J > 2). With the damping moved to the
left-hand side,

    (M(q) + dt·diag(D_lin + ∂τ_c/∂q̇)) a = τ − D_lin q̇ − τ_c tanh(q̇/ε) − C q̇ − g + Jᵀ F,
    q̇⁺ = q̇ + dt a,      q⁺ = q + dt q̇⁺,

the damping acts on q̇⁺ (A-stable for any dt), and the whole step is ONE pinocchio ABA call:
the extra diagonal term is exactly an armature, so `model.armature = r² J_m + dt·D(q̇)`.
Contact forces stay explicit: with k = 1e5 N/m and the ≥ 15 kg the TCP reflects through the
gears, ω dt ≤ 0.1 at 1 kHz, well inside the symplectic Euler limit (ω dt < 2), and the
motors' damping dissipates the contact oscillation. `tests/unit/test_sim_physics.py` measures
this at 1, 2 and 4 kHz.

Frames: the model lives in the arm's base frame (gravity rotated into it); `tcp` is a frame
added at tool0·tcp, and the tool's mass/com is added to link 6 so the servo carries it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.adapters.cellfile import ToolConfig
from forceplan.sim_robot.motors import DriveParams

F64 = NDArray[np.float64]
GRAVITY = np.array([0.0, 0.0, -9.81])


def rpy_to_matrix(rpy: Sequence[float] | F64) -> F64:
    m: F64 = np.asarray(pin.rpy.rpyToMatrix(float(rpy[0]), float(rpy[1]), float(rpy[2])))
    return m


def build_model(urdf: str, tool: ToolConfig, base_rotation: F64) -> pin.Model:
    """The URDF model plus the tool's inertia on link 6 and a `tcp` frame."""
    model = pin.buildModelFromUrdf(urdf)
    fid = model.getFrameId("tool0")
    frame = model.frames[fid]
    j6 = frame.parentJoint
    tool0_in_j6 = frame.placement
    if tool.mass > 0:
        # Probe + adapter as a point-like mass with a small gyration radius (2 cm).
        inertia_tool = pin.Inertia(
            tool.mass, np.array(tool.com_xyz), tool.mass * 0.02**2 * np.eye(3)
        )
        model.inertias[j6] = model.inertias[j6] + tool0_in_j6.act(inertia_tool)
    tcp = pin.SE3(rpy_to_matrix(tool.tcp_rpy), np.array(tool.tcp_xyz))
    model.addFrame(pin.Frame("tcp", j6, fid, tool0_in_j6 * tcp, pin.FrameType.OP_FRAME))
    # centre of the tip sphere: TCP − r·z_tool (the TCP is the tip's extreme point along z)
    centre = tcp * pin.SE3(np.eye(3), np.array([0.0, 0.0, -tool.tip_radius]))
    model.addFrame(pin.Frame("tip_centre", j6, fid, tool0_in_j6 * centre, pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion(base_rotation.T @ GRAVITY, np.zeros(3))
    return model


class Plant:
    """State (q, q̇) of one arm and its fixed-step integrator. Not thread-safe; no clock inside."""

    def __init__(self, model: pin.Model, drive: DriveParams, dt: float, q0: F64) -> None:
        self.model = model
        self.data = model.createData()
        self.drive = drive
        self.dt = dt
        self.q = np.array(q0, dtype=np.float64)
        self.v = np.zeros(model.nv)
        self.locked = False  # brakes on (motors off): joints held still
        self.tau_drive = np.zeros(model.nv)  # last joint torque from the motors [N m]
        self._arm0 = drive.armature.copy()
        self._arm = model.armature  # a view: writing it updates the model in place
        self._d_lin = drive.damping
        self._gain = drive.gain
        self._coul = drive.tau_c
        self._coul_slope = drive.tau_c / drive.v_eps
        self._inv_eps = 1.0 / drive.v_eps
        self.lower = model.lowerPositionLimit.copy()
        self.upper = model.upperPositionLimit.copy()
        self.vmax = model.velocityLimit.copy()
        self._c2 = self.dt * self._coul_slope
        self._c1 = self._arm0 + self.dt * (self._d_lin + self._coul_slope)
        self._tmp = np.zeros(model.nv)
        self._th = np.zeros(model.nv)
        self._arm[:] = self._arm0

    def step(self, volts: F64, tau_ext: F64 | None) -> None:
        """Advance one step with motor voltages `volts` and external joint torques Jᵀ F.

        In-place numpy on preallocated buffers: this runs 1–2 thousand times per simulated
        second and Python overhead per operation dominates the cost."""
        v = self.v
        if self.locked:
            v[:] = 0.0
            return
        tmp = self._tmp
        th = np.tanh(np.multiply(v, self._inv_eps, out=tmp), out=self._th)
        # τ without the implicit part: b u − D_lin q̇ − τ_c tanh(q̇/ε)  (+ Jᵀ F)
        tau = np.multiply(self._gain, volts, out=self.tau_drive)
        tau -= np.multiply(self._d_lin, v, out=tmp)
        tau -= np.multiply(self._coul, th, out=tmp)
        if tau_ext is not None:
            tau = tau + tau_ext
        # armature r² J_m + dt (D_lin + τ_c/ε · (1 − tanh²))
        np.multiply(th, th, out=tmp)
        tmp *= self._c2
        np.subtract(self._c1, tmp, out=self._arm)
        a = pin.aba(self.model, self.data, self.q, v, tau)
        v += np.multiply(a, self.dt, out=tmp)
        self.q += np.multiply(v, self.dt, out=tmp)

    def gravity_torque(self, q: F64) -> F64:
        g: F64 = pin.computeGeneralizedGravity(self.model, self.data, q)
        return g.copy()
