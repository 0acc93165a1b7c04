"""The EGM motion layer of the closed controller (see /work/shared/EGM.md).

Per cycle the newest sensor message wins (`accept`); per servo tick (`tick`) the reference is
low-pass filtered and turned into a joint speed with ABB's position guidance law

    speed = ramp(t) · (k · PosCorrGain · (q_ref − q) + q̇_ref),

which is integrated into the PID's set-point q_sp (clamped to the joint limits); the PID
tracks q_sp. Pose targets are solved by the robot's own IK (`ik.py`), cartesian speed
references mapped through the Jacobian. The session state is the MCI state.

Dead time: ABB documents 10–20 ms of control lag between an EGM reference and the robot's
response, on top of the filter. A message is checked (and can end the session) when it arrives,
but its target reaches the guidance law only `dead_time_s` later (`release`, every servo tick).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.sim_robot.config import MotionConfig
from forceplan.sim_robot.ik import DlsIk

F64 = NDArray[np.float64]


class Mci(IntEnum):
    """Same numbers as EgmMCIState."""

    ERROR = 1
    STOPPED = 2
    RUNNING = 3


class Command(Protocol):
    """What a transport hands over (SI, pose in `pose_frame`); adapters.egm.SensorCommand fits."""

    @property
    def joints(self) -> F64 | None: ...
    @property
    def position(self) -> F64 | None: ...
    @property
    def quaternion(self) -> F64 | None: ...
    @property
    def joint_speeds(self) -> F64 | None: ...
    @property
    def cartesian_speeds(self) -> F64 | None: ...


@dataclass(frozen=True)
class SimpleCommand:
    joints: F64 | None = None
    position: F64 | None = None
    quaternion: F64 | None = None
    joint_speeds: F64 | None = None
    cartesian_speeds: F64 | None = None


def _finite(x: F64 | None) -> bool:
    return x is None or bool(np.isfinite(x).all())


class MotionLayer:
    def __init__(
        self,
        cfg: MotionConfig,
        dt: float,
        lower: F64,
        upper: F64,
        vmax: F64,
        q0: F64,
        ik: DlsIk,
        frame_to_base: pin.SE3,
        state: F64 | None = None,
        dead_time_s: float = 0.0,
    ) -> None:
        """`state`: optional (≥6, 6) storage shared with `kernel.ControllerKernel`: rows 0–1
        q_ref/q̇_ref, 2 q_sp, 4–5 q_target/q̇_target."""
        self.dead_time = dead_time_s
        self._queue: deque[tuple[float, F64 | None, F64 | None]] = deque()
        self.cfg = cfg
        self.dt = dt
        self.lower, self.upper, self.vmax = lower, upper, vmax
        self.ik = ik
        self.frame_to_base = frame_to_base  # pose_frame -> base
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * cfg.filter_hz * dt) if cfg.filter_hz else 1.0
        self._kgain = cfg.gain_k * cfg.pos_corr_gain
        self.mci = Mci.STOPPED
        self.reason = ""
        x = np.zeros((6, 6)) if state is None else state
        self._tgt = x[4:6]  # rows: q_target, q̇_target (views below)
        self._ref = x[0:2]  # rows: q_ref, q̇_ref (filtered)
        self._q_sp: F64 = x[2]
        self.q_target, self.v_target = self._tgt[0], self._tgt[1]
        self.q_ref, self.v_ref = self._ref[0], self._ref[1]
        self.q_target[:] = q0
        self.q_ref[:] = q0
        self._newest_q = q0.copy()  # the newest accepted target, applied or still delayed
        self._tmp2 = np.zeros((2, 6))
        self._speed = np.zeros(6)
        self._nvmax = -vmax
        self._inv_dt = 1.0 / dt
        self._q_sp[:] = q0
        self.v_sp = np.zeros(6)
        self.session_t = 0.0
        self.session_started_at = 0.0
        self.stopped_at = 0.0
        self.last_msg_at: float | None = None
        self.messages = 0
        self.rejected: dict[str, int] = {}

    @property
    def q_sp(self) -> F64:
        """The PID's set-point (a view: write with `q_sp[:] = ...`)."""
        return self._q_sp

    @property
    def alpha(self) -> float:
        """Reference filter coefficient per servo tick."""
        return self._alpha

    @property
    def running(self) -> bool:
        return self.mci == Mci.RUNNING

    @property
    def ramping(self) -> bool:
        return self.session_t < self.cfg.ramp_in_s

    # ------------------------------------------------------------------ session (cycle rate)
    def start_session(self, now: float, q: F64) -> None:
        self.mci = Mci.RUNNING
        self.reason = ""
        self.q_target[:] = q
        self.q_ref[:] = q
        self.q_sp[:] = q
        self.v_target[:] = 0.0
        self.v_ref[:] = 0.0
        self.v_sp[:] = 0.0
        self.session_t = 0.0
        self.session_started_at = now
        self.last_msg_at = None
        self._queue.clear()
        self._newest_q = q.copy()

    def stop(self, now: float, reason: str, *, error: bool) -> None:
        """End the session; the arm holds where it is (EGM_STOP_HOLD)."""
        if self.mci == Mci.RUNNING:
            self.stopped_at = now
        self.mci = Mci.ERROR if error else Mci.STOPPED
        self.reason = reason
        self.v_sp[:] = 0.0
        self._queue.clear()

    def _reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def accept(self, cmd: Command, now: float) -> None:
        """The newest sensor message of this cycle."""
        if self.mci != Mci.RUNNING:
            self._reject("not_running")
            return
        for x in (cmd.joints, cmd.position, cmd.quaternion, cmd.joint_speeds, cmd.cartesian_speeds):
            if not _finite(x):
                self._reject("non_finite")  # ignored: neither moves the arm nor feeds the timeout
                return
        self.last_msg_at = now
        self.messages += 1
        q_new: F64 | None = None
        if cmd.joints is not None:
            if len(cmd.joints) != 6:
                self._reject("wrong_size")
                return
            q_new = np.array(cmd.joints, dtype=np.float64)
        elif cmd.position is not None:
            q_new = self._solve_pose(cmd.position, cmd.quaternion)
            if q_new is None:
                return
        if q_new is not None:
            if (q_new < self.lower).any() or (q_new > self.upper).any():
                self.stop(now, "joint_target_out_of_bounds", error=True)
                return
            self._newest_q = q_new
        v_new: F64 | None = None
        if cmd.joint_speeds is not None and len(cmd.joint_speeds) == 6:
            v_new = np.asarray(cmd.joint_speeds, dtype=np.float64)
        elif cmd.cartesian_speeds is not None and len(cmd.cartesian_speeds) == 6:
            tw = np.asarray(cmd.cartesian_speeds, dtype=np.float64)
            r = self.frame_to_base.rotation
            tw_b = np.concatenate([r @ tw[:3], r @ tw[3:]])
            v_new = self.ik.joint_speeds(self._newest_q, tw_b)
        if v_new is not None and (np.abs(v_new) > self.vmax).any():
            self.stop(now, "speed_reference_out_of_bounds", error=True)
            return
        if v_new is None and q_new is not None:
            v_new = np.zeros(6)
        if self.dead_time > 0.0:
            self._queue.append((now + self.dead_time, q_new, v_new))
        else:
            self._apply(q_new, v_new)

    def _apply(self, q_new: F64 | None, v_new: F64 | None) -> None:
        if q_new is not None:
            self.q_target[:] = q_new
        if v_new is not None:
            self.v_target[:] = v_new

    @property
    def delayed(self) -> bool:
        """Targets wait in the dead-time queue."""
        return bool(self._queue)

    def release(self, now: float) -> None:
        """Hand the targets whose dead time has passed to the guidance law (every servo tick)."""
        queue = self._queue
        while queue and queue[0][0] <= now + 1e-9:
            _, q_new, v_new = queue.popleft()
            self._apply(q_new, v_new)

    def _solve_pose(self, pos: F64, quat: F64 | None) -> F64 | None:
        if len(pos) != 3 or (quat is not None and len(quat) != 4):
            self._reject("wrong_size")
            return None
        if quat is None:
            pin.forwardKinematics(self.ik.model, self.ik.data, self._newest_q)
            rot = pin.updateFramePlacement(self.ik.model, self.ik.data, self.ik.fid).rotation
            target = pin.SE3(rot, self.frame_to_base.act(np.asarray(pos, dtype=np.float64)))
        else:
            n = float(np.linalg.norm(quat))
            if not 0.5 < n < 2.0:
                self._reject("bad_quaternion")
                return None
            w, x, y, z = (float(c) / n for c in quat)
            local = pin.SE3(pin.Quaternion(w, x, y, z).matrix(), np.asarray(pos, dtype=np.float64))
            target = self.frame_to_base * local
        q, ok = self.ik.solve(target, self._newest_q)
        if not ok:
            self._reject("ik_not_converged")
            return None
        return q

    # ------------------------------------------------------------------ servo rate
    def tick(self, q: F64) -> None:
        """One servo tick: filter the reference, apply the guidance law, move q_sp."""
        if self.mci != Mci.RUNNING:
            return
        ref, tmp = self._ref, self._tmp2
        np.subtract(self._tgt, ref, out=tmp)
        tmp *= self._alpha
        ref += tmp  # rows: q_ref, q̇_ref
        speed = np.subtract(ref[0], q, out=self._speed)
        speed *= self._kgain
        speed += ref[1]
        if self.session_t < self.cfg.ramp_in_s:
            self.session_t += self.dt
            speed *= self.session_t / self.cfg.ramp_in_s
        np.minimum(speed, self.vmax, out=speed)  # (np.clip's wrapper costs 4x a ufunc)
        np.maximum(speed, self._nvmax, out=speed)
        q_sp = self._q_sp + speed * self.dt
        np.minimum(q_sp, self.upper, out=q_sp)
        np.maximum(q_sp, self.lower, out=q_sp)
        np.subtract(q_sp, self._q_sp, out=self.v_sp)
        self.v_sp *= self._inv_dt
        self._q_sp[:] = q_sp
