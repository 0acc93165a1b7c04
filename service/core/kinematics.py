"""Arm kinematics for the service: forward kinematics, TCP Jacobian and a seed-following IK.

The robot model is the URDF in ``configs/robots/`` (the same file the sim builds its plant
from). Two poses are added in code, because they belong to the cell, not to the robot:

- ``base``: the robot base (URDF ``base_link``) in the cell/world frame;
- ``tcp``: the tool centre point in the URDF ``tool0`` (flange) frame.

Everything this module returns is in the world frame and in SI units (m, rad).

The IK is a Levenberg-Marquardt iteration on the SE(3) log error, started from the seed, with
the step bounded and the joints clamped to their limits after every step. From a nearby seed
it converges to the solution of the seed's branch (elbow up/down, wrist flip, shoulder front/
back and the 2*pi copies of joints 4 and 6 are never switched), which is what a control loop
streaming references needs. It never raises for a bad target: it returns an ``IkResult`` whose
``reason`` says what went wrong.

Singularities. A solution whose normalised Jacobian has a smallest singular value below
``SINGULAR_SIGMA_MIN`` is reported as ``ok=False, reason="singular"`` (the joint rates needed to
follow a path through it are unbounded, and at the singularity itself the solution is not
unique). The normalised Jacobian is the TCP Jacobian with its linear rows divided by the arm's
reach ``L`` (so both row blocks are dimensionless rad/rad); its singular values do not depend on
the frame the rows are expressed in. For the IRB 2400 the smallest singular value is about
``0.3 |sin q5|`` near the wrist singularity, so the threshold 0.005 flags ``|q5| < ~0.017 rad``
(about 1 degree), and a wrist centre within about 1 cm of axis 1 (shoulder singularity).
The elbow singularity (arm fully stretched or folded) lies outside joint 3's range on the
IRB 2400, so an iterate can never converge there; a target whose wrist centre is at the
stretched/folded distance from the shoulder (elbow angle within ``ELBOW_SINGULAR_ANGLE`` of
straight) is reported as ``"singular"`` whatever the iteration did, a target beyond the
stretched distance as ``"unreachable"`` (checked before iterating).

An ``ArmKinematics`` owns one pinocchio ``Data``: it is not thread safe; use one per thread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.service.core import opw
from forceplan.service.core.placement import ArmPlacement

__all__ = [
    "ELBOW_SINGULAR_ANGLE",
    "SINGULAR_SIGMA_MIN",
    "ArmKinematics",
    "IkOptions",
    "IkReason",
    "IkResult",
    "IkSolver",
]

FloatArray = NDArray[np.float64]

IkReason = Literal[
    "converged",
    "unreachable",
    "singular",
    "joint_limits",
    "max_iterations",
    "non_finite_target",
    "invalid_target",
]
"""Why ``ik`` returned what it did.

- ``converged``: ``ok``; position and rotation errors below the tolerances, joints in limits,
  not singular.
- ``unreachable``: the target's wrist centre is out of the arm's reach (outside the shell
  between the folded and stretched distances from the shoulder); ``q`` is the clamped seed.
- ``singular``: the solution (or the target itself) is at or near a singularity.
- ``joint_limits``: the iteration is blocked by a joint limit (the pose may exist on another
  branch or with another 2*pi copy of a joint, but not on the seed's within the limits).
- ``max_iterations``: no convergence within the iteration budget, for no other known reason.
- ``non_finite_target``: the target or the seed contains NaN or inf.
- ``invalid_target``: the target rotation is not a rotation matrix.
"""

IkSolver = Literal["closed_form", "iterative"]

SINGULAR_SIGMA_MIN: Final = 5e-3
"""Smallest allowed singular value of the normalised TCP Jacobian (see the module doc)."""

ELBOW_SINGULAR_ANGLE: Final = 0.02
"""rad; an elbow within this angle of fully stretched or folded is singular."""

_TOOL_FRAME: Final = "tool0"
_TCP_FRAME: Final = "tcp"
_LAMBDA_MIN: Final = 1e-12  # floor of the LM damping (rad^2-ish), keeps the solve regular
_STALL_ITERATIONS: Final = 6  # iterations without progress before giving up
_ROTATION_TOL: Final = 1e-6  # |R^T R - I| above which a target rotation is invalid


@dataclass(frozen=True, slots=True)
class IkOptions:
    """The tolerances and budget of one IK solve (``ArmKinematics.ik``)."""

    position_tol: float = 1e-9  # m, converged when the TCP is closer than this to the target...
    rotation_tol: float = 1e-9  # rad, ...and its rotation error is below this
    max_iterations: int = 50  # iteration budget (one iteration costs ~25 us)
    max_step: float = 0.5  # rad, largest joint change of one iteration (keeps the seed's branch)


_DEFAULT_IK: Final = IkOptions()


# Final fields (read-only for mypy), not frozen: see RobotState.
@dataclass(slots=True, eq=False)
class IkResult:
    """Outcome of one IK solve.

    Attributes:
        ok: True when ``q`` reaches the target within tolerance, within joint limits and away
            from singularities.
        q: (nq,) rad, the solution, or the best iterate (smallest error) when not ``ok``;
            always finite and within the joint limits.
        position_error: m, distance between the TCP at ``q`` and the target (nan only for
            ``non_finite_target``).
        rotation_error: rad, angle of the rotation between the TCP at ``q`` and the target.
        iterations: Levenberg-Marquardt iterations used (0 for the closed form and when
            rejected before iterating).
        reason: see ``IkReason``.
        solver: which solver gave ``q``: ``"closed_form"`` (``opw``) or ``"iterative"``.
    """

    ok: Final[bool]
    q: Final[FloatArray]
    position_error: Final[float]
    rotation_error: Final[float]
    iterations: Final[int]
    reason: Final[IkReason]
    solver: Final[IkSolver] = "iterative"


@dataclass(frozen=True)
class _ArmGeometry:
    """Shoulder/elbow/wrist geometry of a 6R arm with a spherical wrist, in the robot base.

    Used only to classify targets (unreachable, elbow singular) before and after iterating.
    """

    shoulder_offset: float  # m, radial offset of joint 2's origin from axis 1
    shoulder_height: float  # m, height of joint 2's origin along axis 1
    upper_arm: float  # m, joint 2 origin to joint 3 origin
    forearm: float  # m, joint 3 origin to the wrist centre
    wrist_in_tool0: FloatArray  # (3,) m, the wrist centre in the tool0 frame


def _as_float_array(x: object) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def _arm_geometry(model: pin.Model, tool_id: int) -> _ArmGeometry | None:
    """Geometry for the reach checks, or None if the arm is not of the IRB 2400 kind.

    The kind: axis 1 is the base z axis, axes 2 and 3 are parallel and perpendicular to it,
    the arm has no lateral offset, and axes 4, 5 and 6 meet in one point (spherical wrist).
    """
    data = model.createData()
    q0 = pin.neutral(model)
    # joint Jacobian columns in the world (= base) frame: angular parts are the joint axes
    jac = _as_float_array(pin.computeJointJacobians(model, data, q0))
    pin.updateFramePlacement(model, data, tool_id)
    origin = [_as_float_array(data.oMi[i].translation) for i in range(model.njoints)]
    axis = [jac[3:, i] / np.linalg.norm(jac[3:, i]) for i in range(model.nv)]
    tol = 1e-9
    z = np.array([0.0, 0.0, 1.0])
    if np.linalg.norm(np.cross(axis[0], z)) > tol or np.linalg.norm(origin[1][:2]) > tol:
        return None
    if np.linalg.norm(np.cross(axis[1], axis[2])) > tol or abs(axis[1] @ z) > tol:
        return None
    # lateral offsets: every origin from joint 2 to the wrist in the plane of axis 1 and the
    # normal of axes 2/3
    normal = axis[1]
    if any(abs((origin[i] - origin[2]) @ normal) > tol for i in (3, 4, 5, 6)):
        return None
    wrist = origin[5]  # joint 5 origin: on axis 5; check axes 4 and 6 pass through it
    for j in (4, 6):
        r = wrist - origin[j]
        if np.linalg.norm(np.cross(r, axis[j - 1])) > tol:
            return None
    tool0 = data.oMf[tool_id]
    return _ArmGeometry(
        shoulder_offset=float(np.linalg.norm(origin[2][:2])),
        shoulder_height=float(origin[2][2]),
        upper_arm=float(np.linalg.norm(origin[3] - origin[2])),
        forearm=float(np.linalg.norm(wrist - origin[3])),
        wrist_in_tool0=_as_float_array(tool0.actInv(wrist)),
    )


KNOWN_OPW: Final[tuple[opw.OpwParameters, ...]] = (opw.IRB2400,)
"""OPW parameter sets tried against a URDF (``opw_parameters_for``)."""

_OPW_MATCH_TOL: Final = 1e-9  # m and rotation-matrix entries


def _is_rotation(r0: list[float], r1: list[float], r2: list[float]) -> bool:
    """Rows of a proper rotation (orthonormal within ``_ROTATION_TOL``, determinant +1)."""
    a0, a1, a2 = r0
    b0, b1, b2 = r1
    c0, c1, c2 = r2
    tol = _ROTATION_TOL
    if (
        abs(a0 * a0 + a1 * a1 + a2 * a2 - 1.0) > tol
        or abs(b0 * b0 + b1 * b1 + b2 * b2 - 1.0) > tol
        or abs(c0 * c0 + c1 * c1 + c2 * c2 - 1.0) > tol
        or abs(a0 * b0 + a1 * b1 + a2 * b2) > tol
        or abs(a0 * c0 + a1 * c1 + a2 * c2) > tol
        or abs(b0 * c0 + b1 * c1 + b2 * c2) > tol
    ):
        return False
    return a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0) > 0.0


def opw_parameters_for(model: pin.Model, tool_id: int) -> opw.OpwParameters | None:
    """The known OPW parameter set whose flange pose equals the model's ``tool0`` (in the
    URDF root frame) at a spread of configurations, or None.

    The published parameters are trusted only after this check on the very URDF in use.
    """
    data = model.createData()
    rng = np.random.default_rng(0)
    lower, upper = (
        _as_float_array(model.lowerPositionLimit),
        _as_float_array(model.upperPositionLimit),
    )
    samples = [np.zeros(6), *(rng.uniform(lower, upper) for _ in range(16))]
    for params in KNOWN_OPW:
        for q in samples:
            pin.forwardKinematics(model, data, q)
            urdf = _as_float_array(pin.updateFramePlacement(model, data, tool_id).homogeneous)
            if np.abs(urdf - opw.forward(params, q.tolist())).max() > _OPW_MATCH_TOL:
                break
        else:
            return params
    return None


@dataclass(frozen=True)
class _Iteration:
    converged: bool
    q: FloatArray  # the last iterate (data holds its kinematics)
    iterations: int
    position_error: float  # of the last iterate
    rotation_error: float
    best_q: FloatArray  # the iterate with the smallest error
    best_pos: float
    best_rot: float


def _levenberg_marquardt(
    model: pin.Model,
    data: pin.Data,
    fid: int,
    target: pin.SE3,
    q: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    options: IkOptions,
) -> _Iteration:
    """Levenberg-Marquardt on the SE(3) log error of frame ``fid``, from ``q``; the step is
    bounded by ``max_step`` and the joints clamped to the limits after every step."""
    position_tol, rotation_tol = options.position_tol, options.rotation_tol
    max_iterations, max_step = options.max_iterations, options.max_step
    best_q, best_cost = q, math.inf
    best_pos = best_rot = pos_err = rot_err = math.inf
    stall = 0
    iterations = 0
    eye6 = np.eye(6)
    for iterations in range(max_iterations + 1):
        pin.computeJointJacobians(model, data, q)
        i_m_d = pin.updateFramePlacement(model, data, fid).actInv(target)
        err = _as_float_array(pin.log6(i_m_d).vector)
        dp = _as_float_array(i_m_d.translation)
        pos_err = math.sqrt(float(dp @ dp))
        rot_sq = float(err[3:] @ err[3:])
        rot_err = math.sqrt(rot_sq)
        cost = float(err[:3] @ err[:3]) + rot_sq
        if cost < best_cost * (1.0 - 1e-6):
            best_q, best_cost, best_pos, best_rot = q, cost, pos_err, rot_err
            stall = 0
        else:
            stall += 1
        if pos_err < position_tol and rot_err < rotation_tol:
            return _Iteration(True, q, iterations, pos_err, rot_err, best_q, best_pos, best_rot)
        if stall >= _STALL_ITERATIONS or iterations == max_iterations:
            break
        jac = _as_float_array(pin.getFrameJacobian(model, data, fid, pin.LOCAL))
        # d log(M(q)^-1 T) / dq = -Jlog6(T^-1 M) J_local
        a = -_as_float_array(pin.Jlog6(i_m_d.inverse())) @ jac
        lam = cost + _LAMBDA_MIN  # Sugihara's LM damping: ||e||^2 + floor
        dq = -np.linalg.solve(a.T @ a + lam * eye6, a.T @ err)
        step = float(np.abs(dq).max())
        if step > max_step:
            dq *= max_step / step
        q = np.minimum(np.maximum(q + dq, lower), upper)
    return _Iteration(False, q, iterations, pos_err, rot_err, best_q, best_pos, best_rot)


def _model_in_world(model: pin.Model, tool_id: int, base: pin.SE3, tcp: pin.SE3) -> int:
    """Put the base into the model (joint 1 and the frames fixed to the universe move with it,
    so every placement pinocchio computes is in the world frame) and add the TCP frame; its id.
    """
    model.jointPlacements[1] = base * model.jointPlacements[1]
    for frame in model.frames:
        if frame.parentJoint == 0 and frame.name != "universe":
            frame.placement = base * frame.placement
    tool0 = model.frames[tool_id]
    frame = pin.Frame(
        _TCP_FRAME, tool0.parentJoint, tool_id, tool0.placement * tcp, pin.FrameType.OP_FRAME
    )
    return int(model.addFrame(frame))


# long: 425 lines, over the 250 of service/'s rule: FK, Jacobian, the closed-form and the
# iterative IK share one pinocchio model and its data (issue 12's OPW solver was added here, and
# its per-cycle path in floats: ik_pose, the float check, joint_speeds).
class ArmKinematics:
    """Kinematics of one arm in the cell: FK, TCP Jacobian, manipulability and IK.

    Args:
        urdf_path: the robot URDF (6 revolute joints, a ``tool0`` flange frame).
        base: the robot base (URDF root) pose in the world frame; identity if None.
        tcp: the TCP pose in the ``tool0`` frame; identity (TCP = flange) if None.
        singular_sigma_min: threshold on the smallest singular value of the normalised
            Jacobian below which a solution counts as singular.
        closed_form: solve the IK in closed form first when the URDF matches a known OPW
            parameter set (``opw_parameters_for``); False: only the iteration.

    Raises:
        ValueError: the URDF is not a 6-joint arm with a ``tool0`` frame.
    """

    def __init__(
        self,
        urdf_path: Path | str,
        *,
        base: pin.SE3 | None = None,
        tcp: pin.SE3 | None = None,
        singular_sigma_min: float = SINGULAR_SIGMA_MIN,
        closed_form: bool = True,
    ) -> None:
        self._urdf_path = Path(urdf_path)
        model = pin.buildModelFromUrdf(str(self._urdf_path))
        if model.nq != 6 or model.nv != 6:
            raise ValueError(f"{self._urdf_path}: expected a 6-joint arm, got nq={model.nq}")
        if not model.existFrame(_TOOL_FRAME):
            raise ValueError(f"{self._urdf_path}: no {_TOOL_FRAME!r} frame")
        tool_id = int(model.getFrameId(_TOOL_FRAME))
        self._geometry = _arm_geometry(model, tool_id)
        # checked on the URDF's own model, before the base goes in
        self.opw: opw.OpwParameters | None = (
            opw_parameters_for(model, tool_id) if closed_form else None
        )

        self.base: pin.SE3 = pin.SE3(base) if base is not None else pin.SE3.Identity()
        self.tcp: pin.SE3 = pin.SE3(tcp) if tcp is not None else pin.SE3.Identity()
        self._tool_id = tool_id
        self._tcp_id = _model_in_world(model, tool_id, self.base, self.tcp)
        self._model = model
        self._data = model.createData()

        self.nq: int = int(model.nq)
        self.lower: FloatArray = _as_float_array(model.lowerPositionLimit).copy()
        self.upper: FloatArray = _as_float_array(model.upperPositionLimit).copy()
        self.velocity_limit: FloatArray = _as_float_array(model.velocityLimit).copy()
        self.joint_names: tuple[str, ...] = tuple(str(n) for n in model.names[1:])
        self.singular_sigma_min = float(singular_sigma_min)
        geo = self._geometry
        # Length that makes the linear Jacobian rows dimensionless: the arm's reach from the
        # shoulder (1.47 m for the IRB 2400); 1 m if the arm is not of the known kind.
        self.length_scale: float = geo.upper_arm + geo.forearm if geo is not None else 1.0
        self._wrist_in_tcp: FloatArray | None = (
            _as_float_array(self.tcp.actInv(geo.wrist_in_tool0)) if geo is not None else None
        )
        self._row_scale = np.array([1.0 / self.length_scale] * 3 + [1.0] * 3)
        # wrist centre (on the flange axis, c4 behind the flange) to the TCP, for the bound
        c4 = self.opw.c4 if self.opw is not None else 0.0
        self._tcp_reach = float(np.linalg.norm(self.tcp.translation - [0.0, 0.0, -c4]))
        self._lower_list: list[float] = self.lower.tolist()
        self._upper_list: list[float] = self.upper.tolist()
        self._opw_arm = opw.OpwArm(self.opw) if self.opw is not None else None
        self._valid_rotation: list[float] = []  # the last target rotation found valid
        self._placement = ArmPlacement(self.base, self.tcp)  # both in floats, per cycle

    # -- construction helpers ---------------------------------------------------------------

    def with_tcp(self, tcp: pin.SE3) -> ArmKinematics:
        """The same arm and base with another TCP (in the tool0 frame)."""
        return ArmKinematics(
            self._urdf_path,
            base=self.base,
            tcp=tcp,
            singular_sigma_min=self.singular_sigma_min,
            closed_form=self.opw is not None,
        )

    def with_base(self, base: pin.SE3) -> ArmKinematics:
        """The same arm and TCP with another base pose (in the world frame)."""
        return ArmKinematics(
            self._urdf_path,
            base=base,
            tcp=self.tcp,
            singular_sigma_min=self.singular_sigma_min,
            closed_form=self.opw is not None,
        )

    # -- forward kinematics -----------------------------------------------------------------

    def _check_q(self, q: NDArray[np.floating] | list[float]) -> FloatArray:
        qa = np.asarray(q, dtype=np.float64)
        if qa.shape != (self.nq,):
            raise ValueError(f"q must have shape ({self.nq},), got {qa.shape}")
        return qa

    def _frame_pose(self, q: FloatArray, frame_id: int) -> pin.SE3:
        pin.forwardKinematics(self._model, self._data, q)
        # returned by value (a copy, not a view of data.oMf): the next FK leaves it alone
        return pin.updateFramePlacement(self._model, self._data, frame_id)

    def tool0_pose(self, q: NDArray[np.floating] | list[float]) -> pin.SE3:
        """Pose of the flange frame tool0 in the world frame."""
        return self._frame_pose(self._check_q(q), self._tool_id)

    def tcp_pose(self, q: NDArray[np.floating] | list[float]) -> pin.SE3:
        """Pose of the TCP in the world frame."""
        return self._frame_pose(self._check_q(q), self._tcp_id)

    def jacobian(self, q: NDArray[np.floating] | list[float]) -> FloatArray:
        """(6, nq) geometric Jacobian of the TCP in world axes (LOCAL_WORLD_ALIGNED).

        Rows 0-2: linear velocity of the TCP point (m/s per rad/s); rows 3-5: angular velocity.
        """
        qa = self._check_q(q)
        return _as_float_array(
            pin.computeFrameJacobian(
                self._model, self._data, qa, self._tcp_id, pin.LOCAL_WORLD_ALIGNED
            )
        ).copy()

    def joint_speeds(self, q: FloatArray, velocity: FloatArray) -> FloatArray | None:
        """(nq,) rad/s moving the TCP at ``velocity`` (3,) m/s (world axes) without turning it,
        at joints ``q``: the TCP Jacobian's inverse times (velocity, 0). Zero for no velocity;
        None at a singularity or when not finite. In closed form on an OPW arm."""
        v: list[float] = velocity.tolist()
        if not (v[0] or v[1] or v[2]):
            return np.zeros(6)
        if self._opw_arm is None:
            twist = np.concatenate((velocity, np.zeros(3)))
            try:
                speeds = _as_float_array(np.linalg.solve(self.jacobian(q), twist))
            except np.linalg.LinAlgError:
                return None
            return speeds if bool(np.all(np.isfinite(speeds))) else None
        found = self._opw_arm.joint_speeds(q.tolist(), self._placement.to_base(v))
        if found is None or not all(map(math.isfinite, found)):
            return None
        return np.array(found)

    def manipulability(self, q: NDArray[np.floating] | list[float]) -> float:
        """Yoshikawa's measure sqrt(det(J J^T)) of the normalised TCP Jacobian (0 when singular).

        The normalised Jacobian has its linear rows divided by ``length_scale`` (so the value
        does not mix units); it is the product of the singular values.
        """
        s = self._singular_values(self.jacobian(q))
        return float(np.prod(s))

    def singularity_measure(self, q: NDArray[np.floating] | list[float]) -> float:
        """Smallest singular value of the normalised TCP Jacobian (compare with
        ``singular_sigma_min``)."""
        return float(self._singular_values(self.jacobian(q))[-1])

    def _singular_values(self, jacobian: FloatArray) -> FloatArray:
        return _as_float_array(np.linalg.svd(self._row_scale[:, None] * jacobian, compute_uv=False))

    # -- inverse kinematics -----------------------------------------------------------------

    def _wrist_reach(self, target: pin.SE3) -> tuple[float, float] | None:
        """(nearest, farthest) distance from the shoulder (over both axis-1 branches) to the
        target's wrist centre, in m; None if the arm geometry is unknown."""
        geo = self._geometry
        if geo is None or self._wrist_in_tcp is None:
            return None
        wrist = _as_float_array(self.base.actInv(target.act(self._wrist_in_tcp)))
        rho = math.hypot(float(wrist[0]), float(wrist[1]))
        dz = float(wrist[2]) - geo.shoulder_height
        near = math.hypot(rho - geo.shoulder_offset, dz)
        far = math.hypot(rho + geo.shoulder_offset, dz)
        return near, far

    def _unreachable(self, target: pin.SE3) -> bool:
        """The target's wrist centre is outside the shell the arm reaches (checked before
        iterating); False when the arm geometry is unknown."""
        reach = self._wrist_reach(target)
        geo = self._geometry
        if reach is None or geo is None:
            return False
        near, far = reach
        slack = 1e-9
        return (
            near > geo.upper_arm + geo.forearm + slack
            or far < abs(geo.upper_arm - geo.forearm) - slack
        )

    def _elbow_angle(self, target: pin.SE3) -> float | None:
        """Angle (rad) of the elbow away from fully stretched needed to put the target's wrist
        centre at its distance from the shoulder (0: stretched; pi: folded).

        The shoulder is taken from the last forward kinematics run on ``self._data``.
        """
        geo = self._geometry
        if geo is None or self._wrist_in_tcp is None:
            return None
        wrist = _as_float_array(target.act(self._wrist_in_tcp))
        shoulder = _as_float_array(self._data.oMi[2].translation)
        d = float(np.linalg.norm(wrist - shoulder))
        a, b = geo.upper_arm, geo.forearm
        c = (d * d - a * a - b * b) / (2.0 * a * b)
        return math.acos(max(-1.0, min(1.0, c)))

    def ik(
        self,
        target: pin.SE3,
        seed: NDArray[np.floating] | list[float],
        options: IkOptions = _DEFAULT_IK,
    ) -> IkResult:
        """Joint positions putting the TCP at ``target`` (world frame), nearest the seed.

        The closed form (``opw``, when the arm has OPW parameters) answers first: the nearest
        of its solutions to the seed, if that one is within the joint limits and reaches the
        target within the tolerances. Otherwise (the seed's branch blocked by a limit, no
        branch reaching the target, or an arm without a closed form) the iteration answers,
        from the seed, and says why it failed.

        Args:
            target: TCP pose in the world frame.
            seed: (nq,) rad, start of the iteration (normally the current or last commanded
                joints); clamped into the joint limits first.
            options: the tolerances and the iteration's budget.

        Returns:
            An ``IkResult``; never raises for a bad target (only for a seed of the wrong shape).
        """
        return self._ik(
            _as_float_array(target.rotation),
            _as_float_array(target.translation),
            target,
            seed,
            options,
        )

    def ik_pose(
        self,
        rotation: FloatArray,
        translation: FloatArray,
        seed: NDArray[np.floating] | list[float],
        options: IkOptions = _DEFAULT_IK,
    ) -> IkResult:
        """``ik`` for the target given as its rotation matrix (3, 3) and translation (3,) in
        the world frame: the per-cycle entry, which builds no pinocchio pose unless the check
        or the iteration runs."""
        return self._ik(rotation, translation, None, seed, options)

    def _ik(
        self,
        rotation: FloatArray,
        translation: FloatArray,
        target: pin.SE3 | None,
        seed: NDArray[np.floating] | list[float],
        options: IkOptions,
    ) -> IkResult:
        """``ik``'s body; ``target`` is the pose as an SE3 when the caller has one."""
        seed_a = np.asarray(seed, dtype=np.float64)
        if seed_a.shape != (self.nq,):
            raise ValueError(f"q must have shape ({self.nq},), got {seed_a.shape}")
        seed_l: list[float] = seed_a.tolist()
        r0, r1, r2 = rotation.tolist()
        t: list[float] = translation.tolist()
        rows = [*r0, t[0], *r1, t[1], *r2, t[2]]  # (R | t) row-major, as summed before
        if not (math.isfinite(sum(rows)) and math.isfinite(sum(seed_l))):
            q_out = np.clip(np.nan_to_num(seed_a), self.lower, self.upper)
            return IkResult(False, q_out, math.nan, math.nan, 0, "non_finite_target")
        rows_r = [*r0, *r1, *r2]
        if rows_r != self._valid_rotation:  # the same rotation as last time needs no check
            if not _is_rotation(r0, r1, r2):
                q_out = np.clip(seed_a, self.lower, self.upper)
                return IkResult(False, q_out, math.nan, math.nan, 0, "invalid_target")
            self._valid_rotation = rows_r
        if self._opw_arm is not None:
            lower, upper = self._lower_list, self._upper_list
            s0, s1, s2, s3, s4, s5 = seed_l
            if not (
                lower[0] <= s0 <= upper[0]
                and lower[1] <= s1 <= upper[1]
                and lower[2] <= s2 <= upper[2]
                and lower[3] <= s3 <= upper[3]
                and lower[4] <= s4 <= upper[4]
                and lower[5] <= s5 <= upper[5]
            ):
                seed_l = [min(max(v, lower[i]), upper[i]) for i, v in enumerate(seed_l)]
            closed = self._ik_closed_form(rows_r, t, seed_l, options)
            if closed is not None:
                return closed
        return self.ik_iterative(
            pin.SE3(rotation, translation) if target is None else target,
            seed_a,
            options,
        )

    def _check(self, q: FloatArray, r: list[float], t: list[float]) -> tuple[float, float]:
        """(position, rotation) error (m, rad) of the TCP at ``q`` from the target (r, t), by
        forward kinematics on the URDF's model: |t - t_q| and the angle of R_q^T R."""
        pin.forwardKinematics(self._model, self._data, q)
        placed = pin.updateFramePlacement(self._model, self._data, self._tcp_id)
        (m0, m3, m6, p0), (m1, m4, m7, p1), (m2, m5, m8, p2), _ = placed.homogeneous.tolist()
        # m0 ... m8: R_q^T, row-major
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
        # A = R_q^T R: its trace and A - A^T (2 sin(angle) axis)
        trace = (m0 * r0 + m1 * r3 + m2 * r6) + (m3 * r1 + m4 * r4 + m5 * r7)
        trace += m6 * r2 + m7 * r5 + m8 * r8
        wx = (m6 * r1 + m7 * r4 + m8 * r7) - (m3 * r2 + m4 * r5 + m5 * r8)
        wy = (m0 * r2 + m1 * r5 + m2 * r8) - (m6 * r0 + m7 * r3 + m8 * r6)
        wz = (m3 * r0 + m4 * r3 + m5 * r6) - (m0 * r1 + m1 * r4 + m2 * r7)
        angle = math.atan2(0.5 * math.sqrt(wx * wx + wy * wy + wz * wz), 0.5 * (trace - 1.0))
        dx, dy, dz = t[0] - p0, t[1] - p1, t[2] - p2
        return math.sqrt(dx * dx + dy * dy + dz * dz), angle

    def _ik_closed_form(
        self,
        rotation: list[float],
        translation: list[float],
        seed: list[float],
        options: IkOptions,
    ) -> IkResult | None:
        """The OPW solution nearest the (valid, clamped) seed, or None to let the iteration
        answer: the seed's branch is blocked, nothing reaches, or the check fails."""
        arm = self._opw_arm
        assert arm is not None
        flange_r, flange_t = self._placement.flange(rotation, translation)  # tool0, robot base
        choice = arm.seed_branch(flange_r, flange_t, seed, self._lower_list, self._upper_list)
        if choice is None:
            return None
        q_sol = choice[0]
        q = np.array(q_sol)
        pos_err, rot_err = self._check(q, rotation, translation)
        if not (pos_err < options.position_tol and rot_err < options.rotation_tol):
            return None
        # singular: the cheap bound first, the singular values only where it is inconclusive
        sigma_min = self.singular_sigma_min
        bound = arm.sigma_min_bound(q_sol, self._tcp_reach, self.length_scale)
        singular = bound < sigma_min and self.singularity_measure(q) < sigma_min
        elbow = arm.elbow_angle(q_sol)
        if singular or elbow < ELBOW_SINGULAR_ANGLE or elbow > math.pi - ELBOW_SINGULAR_ANGLE:
            return IkResult(False, q, pos_err, rot_err, 0, "singular", "closed_form")
        return IkResult(True, q, pos_err, rot_err, 0, "converged", "closed_form")

    def ik_iterative(
        self,
        target: pin.SE3,
        seed: FloatArray,
        options: IkOptions = _DEFAULT_IK,
    ) -> IkResult:
        """The Levenberg-Marquardt solve alone (the check and the fallback of ``ik``), from a
        finite seed within the limits and a valid target (``ik`` checks both)."""
        model, data, fid = self._model, self._data, self._tcp_id
        q = np.clip(_as_float_array(seed), self.lower, self.upper)
        if self._unreachable(target):
            pos_err, rot_err = self._pose_error(q, target)
            return IkResult(False, q, pos_err, rot_err, 0, "unreachable")
        lm = _levenberg_marquardt(model, data, fid, target, q, self.lower, self.upper, options)
        iterations = lm.iterations
        if lm.converged:
            # data holds the kinematics at q (the converged iterate)
            jac_w = _as_float_array(pin.getFrameJacobian(model, data, fid, pin.LOCAL))
            sigma_min = float(self._singular_values(jac_w)[-1])
            elbow = self._elbow_angle(target)
            q_out = _as_float_array(lm.q).copy()
            pos_err, rot_err = lm.position_error, lm.rotation_error
            if sigma_min < self.singular_sigma_min or self._elbow_singular(elbow):
                return IkResult(False, q_out, pos_err, rot_err, iterations, "singular")
            return IkResult(True, q_out, pos_err, rot_err, iterations, "converged")
        return self._not_converged(target, lm.best_q, lm.best_pos, lm.best_rot, iterations)

    def _not_converged(
        self, target: pin.SE3, best_q: FloatArray, pos: float, rot: float, iterations: int
    ) -> IkResult:
        """Say why the iteration failed, looking at its best iterate."""
        q_out = _as_float_array(best_q).copy()
        pin.forwardKinematics(self._model, self._data, q_out)  # for _elbow_angle
        sigma_min = float(self._singular_values(self.jacobian(q_out))[-1])
        elbow = self._elbow_angle(target)
        if self._elbow_singular(elbow) or sigma_min < self.singular_sigma_min:
            reason: IkReason = "singular"
        elif np.any(q_out <= self.lower + 1e-9) or np.any(q_out >= self.upper - 1e-9):
            reason = "joint_limits"
        else:
            reason = "max_iterations"
        return IkResult(False, q_out, pos, rot, iterations, reason)

    @staticmethod
    def _elbow_singular(elbow: float | None) -> bool:
        if elbow is None:
            return False
        return elbow < ELBOW_SINGULAR_ANGLE or elbow > math.pi - ELBOW_SINGULAR_ANGLE

    def _pose_error(self, q: FloatArray, target: pin.SE3) -> tuple[float, float]:
        current = self._frame_pose(q, self._tcp_id)
        i_m_d = current.actInv(target)
        pos = float(np.linalg.norm(_as_float_array(i_m_d.translation)))
        rot = float(np.linalg.norm(_as_float_array(pin.log3(i_m_d.rotation))))
        return pos, rot
