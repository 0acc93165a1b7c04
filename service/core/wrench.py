"""F/T sensor processing: tare, tool-gravity compensation, low-pass, frame transforms.

Pure numpy; time is passed in. Wrenches are ``[fx, fy, fz, nx, ny, nz]`` (N, N·m).

Sign convention: the sensor reports the wrench the *environment* exerts on the tool, about the
sensor origin, in sensor axes (sensor frame = tool0). The tool's own weight then shows up as the
force ``R_world_sensorᵀ · m · g`` applied at the tool's centre of mass ``com``, i.e. torque
``com × f``; compensation subtracts both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from forceplan.service.core.vec import cross3

__all__ = ["ToolLoad", "WrenchProcessor"]

FloatArray = NDArray[np.float64]

#: Tolerance on ``RᵀR − I`` (max abs entry) when checking a rotation matrix.
ROTATION_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class ToolLoad:
    """The sensor-side tool: mass (kg) and centre of mass (m, in the sensor frame).

    Compared by identity (it holds an array).
    """

    mass: float
    com: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        com = np.asarray(self.com, dtype=np.float64).reshape(-1)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ValueError(f"ToolLoad.com must be 3 finite values, got {self.com!r}")
        if not math.isfinite(self.mass) or self.mass < 0.0:
            raise ValueError(f"ToolLoad.mass must be finite and >= 0, got {self.mass!r}")
        com.setflags(write=False)
        object.__setattr__(self, "com", com)


def _vector(value: ArrayLike, n: int, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} has non-finite values: {arr.tolist()}")
    return arr


def _rotation(value: ArrayLike, name: str) -> FloatArray:
    R = np.asarray(value, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"{name} must have shape (3, 3), got {R.shape}")
    if not np.isfinite(R).all():
        raise ValueError(f"{name} has non-finite values")
    gram = R.T @ R
    gram[0, 0] -= 1.0
    gram[1, 1] -= 1.0
    gram[2, 2] -= 1.0
    # det = (r0 × r1) · r2, cheaper than np.linalg.det at this rate (250 Hz per arm).
    determinant = float(cross3(R[0], R[1]) @ R[2])
    if float(np.abs(gram).max()) > ROTATION_TOL or determinant <= 0.0:
        raise ValueError(f"{name} is not a rotation matrix")
    return R


class WrenchProcessor:
    """Bias removal, tool-weight compensation and a first-order low-pass, in the sensor frame.

    ``cutoff_hz=math.inf`` disables the filter. Not thread-safe: use from the control loop.
    """

    def __init__(
        self,
        tool: ToolLoad,
        *,
        cutoff_hz: float,
        gravity: ArrayLike = (0.0, 0.0, -9.81),
    ) -> None:
        if not cutoff_hz > 0.0:  # also rejects NaN
            raise ValueError(f"cutoff_hz must be > 0, got {cutoff_hz!r}")
        self._tool = tool
        self._com = tuple(tool.com.tolist())
        self._tau = 0.0 if math.isinf(cutoff_hz) else 1.0 / (2.0 * math.pi * cutoff_hz)
        self._gravity = _vector(gravity, 3, "gravity")
        self._weight_world = tool.mass * self._gravity
        self._bias = [0.0] * 6  # floats: see process_at_pose
        self._tared = False
        self._y: list[float] | None = None  # the filter's state
        self._last_t = 0.0

    @property
    def tool(self) -> ToolLoad:
        """The tool load being compensated."""
        return self._tool

    @property
    def time_constant(self) -> float:
        """Low-pass time constant τ = 1 / (2π f_c), s (0 when unfiltered)."""
        return self._tau

    @property
    def bias(self) -> FloatArray:
        """Sensor bias recorded by :meth:`tare` (a copy; zeros before any tare)."""
        return np.array(self._bias)

    @property
    def is_tared(self) -> bool:
        """True once :meth:`tare` has succeeded (until :meth:`reset`)."""
        return self._tared

    def tool_wrench(self, R_world_sensor: ArrayLike) -> FloatArray:
        """The tool's weight as the sensor sees it at this orientation (sensor frame)."""
        R = _rotation(R_world_sensor, "R_world_sensor")
        return self._tool_wrench(R)

    def _tool_wrench(self, R: FloatArray) -> FloatArray:
        return np.array(self._tool_wrench_floats(R))

    def _tool_wrench_floats(self, R: FloatArray) -> list[float]:
        f = R.T @ self._weight_world
        (cx, cy, cz), (fx, fy, fz) = self._com, f.tolist()  # com × f, in floats
        return [fx, fy, fz, cy * fz - cz * fy, cz * fx - cx * fz, cx * fy - cy * fx]

    def tare(self, raw: ArrayLike, R_world_sensor: ArrayLike) -> None:
        """Record bias = raw − tool weight at this orientation; restarts the filter.

        Call it out of contact. Raises ``ValueError`` on malformed or non-finite input.
        """
        w = _vector(raw, 6, "raw wrench")
        R = _rotation(R_world_sensor, "R_world_sensor")
        self._bias = (w - self._tool_wrench(R)).tolist()
        self._tared = True
        self._y = None

    def use_load(self, tool: ToolLoad, bias: ArrayLike) -> None:
        """Compensate `tool` from now on, with `bias` as the sensor's bias (an identified
        load: `LoadFit.tool`, `LoadFit.bias`); restarts the filter. A later tare measures
        the bias again with this tool."""
        b = _vector(bias, 6, "bias")
        self._tool = tool
        self._com = tuple(tool.com.tolist())
        self._weight_world = tool.mass * self._gravity
        self._bias = b.tolist()
        self._tared = True
        self._y = None

    def process(self, raw: ArrayLike, R_world_sensor: ArrayLike, now: float) -> FloatArray:
        """Return the filtered contact wrench (sensor frame): bias and tool weight removed.

        The low-pass is discretised exactly for the actual ``dt`` since the previous call;
        the first call (and the first after :meth:`tare`/:meth:`reset`) initialises it. A call
        with the same ``now`` returns the held value. Raises ``ValueError`` on malformed or
        non-finite input or time going backwards; the filter state is then left unchanged.
        """
        w = _vector(raw, 6, "raw wrench")
        R = _rotation(R_world_sensor, "R_world_sensor")
        return self.process_at_pose(w, R, now)

    def process_at_pose(
        self, raw: FloatArray, R_world_sensor: FloatArray, now: float
    ) -> FloatArray:
        """`process` for the control loop: `raw` already checked (6 finite values, float) and
        `R_world_sensor` from the arm's own forward kinematics (a rotation by construction), so
        neither is checked again. Raises ``ValueError`` when time is not finite or goes back."""
        if not math.isfinite(now):
            raise ValueError(f"now must be finite, got {now!r}")
        # In floats, element by element as numpy's (raw - bias - tool) and y + alpha (u - y) did
        # (the same bits): six values are cheaper as floats than as five ufunc calls.
        r0, r1, r2, r3, r4, r5 = raw.tolist()
        b0, b1, b2, b3, b4, b5 = self._bias
        w0, w1, w2, w3, w4, w5 = self._tool_wrench_floats(R_world_sensor)
        u = [r0 - b0 - w0, r1 - b1 - w1, r2 - b2 - w2, r3 - b3 - w3, r4 - b4 - w4, r5 - b5 - w5]
        if self._y is None:
            self._y = u
        else:
            dt = now - self._last_t
            if dt < 0.0:
                raise ValueError(f"time went backwards: now={now} < previous {self._last_t}")
            alpha = 1.0 if self._tau == 0.0 else -math.expm1(-dt / self._tau)
            self._y = [y + alpha * (x - y) for y, x in zip(self._y, u, strict=True)]
        self._last_t = now
        return np.array(self._y)

    def restart_filter(self) -> None:
        """Forget the filter state, keep the bias: the next sample passes unfiltered (a new
        robot session: the last one's force says nothing about this one)."""
        self._y = None

    def reset(self) -> None:
        """Forget the bias and the filter state (back to as constructed)."""
        self._bias = [0.0] * 6
        self._tared = False
        self._y = None
        self._last_t = 0.0

    @staticmethod
    def to_frame(
        wrench_sensor: ArrayLike,
        R_target_sensor: ArrayLike,
        p_target_sensor_in_target: ArrayLike,
    ) -> FloatArray:
        """Express a sensor-frame wrench in a target frame, about the target's origin.

        ``f_t = R f_s``, ``n_t = R n_s + p × f_t`` with ``p`` the sensor origin relative to the
        target origin, in target axes. For the wrench at the TCP in world axes use
        ``R = R_world_sensor`` and ``p = p_world_sensor − p_world_tcp``.
        """
        w = np.asarray(wrench_sensor, dtype=np.float64)
        if w.shape != (6,):
            raise ValueError(f"wrench must have shape (6,), got {w.shape}")
        R = np.asarray(R_target_sensor, dtype=np.float64)
        if R.shape != (3, 3):
            raise ValueError(f"R_target_sensor must have shape (3, 3), got {R.shape}")
        p = np.asarray(p_target_sensor_in_target, dtype=np.float64)
        if p.shape != (3,):
            raise ValueError(f"p_target_sensor_in_target must have shape (3,), got {p.shape}")
        f = R @ w[:3]
        n = R @ w[3:] + cross3(p, f)
        return np.concatenate((f, n))
