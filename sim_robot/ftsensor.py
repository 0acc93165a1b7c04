"""6-axis force/torque sensor at the flange (sensor frame = tool0).

Sign convention: the reading is the wrench the ENVIRONMENT (surface and gravity) exerts on the
tool, reduced to the tool0 origin and expressed in tool0 axes: pressing the tool into a surface
with normal n reads +F n (rotated into tool0). At rest in free space it reads the tool's weight
m g (pointing down in the world), so it changes with orientation; inertial forces of the tool
are neglected (quasi-static). Then: first-order low-pass (the sensor's filter), a pure delay,
then a constant bias and white noise per reading (std as configured = std of a reading).
The weight term is added at the reading's pose without filter or delay: it changes with the
orientation only, far slower than the 200 Hz filter and 2 ms delay.
Sampled every physics step; read (with fresh noise) once per EGM cycle for the feedback.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from forceplan.sim_robot.config import FtSensorConfig

F64 = NDArray[np.float64]


class FtSensor:
    """`sample` the contact wrench once per physics step (cheap: stores the row); `read` once per
    cycle filters the stored block in one matrix product, applies the delay, adds the tool's
    weight, bias and noise."""

    _CAP = 64

    def __init__(self, cfg: FtSensorConfig, dt: float, rng: np.random.Generator) -> None:
        self._a = 1.0 - math.exp(-2.0 * math.pi * cfg.lowpass_hz * dt) if cfg.lowpass_hz else 1.0
        self._delay = round(cfg.delay_s / dt)
        self._x = np.zeros((self._CAP, 6))
        self._n = 0
        self._y = np.zeros(6)  # filter state
        self._hist: F64 | None = None  # last delay+1 filtered samples, oldest first
        self._bias = np.array(cfg.bias, dtype=np.float64)
        self._std = np.array([cfg.noise_force_std] * 3 + [cfg.noise_torque_std] * 3)
        self._rng = rng
        self._mats: dict[int, tuple[F64, F64]] = {}
        self.reading = self._bias.copy()
        self.keep_steps = False  # the Net F/T box reads every step's output (`take_steps`)
        self._steps: list[F64] = []

    def sample(self, wrench: F64) -> None:
        """Feed the true wrench (tool0 frame) of this step."""
        self._x[self._n] = wrench
        self._n += 1
        if self._n == self._CAP:
            self._flush()

    def _filter_mats(self, n: int) -> tuple[F64, F64]:
        """y_k = (1−a) y_{k−1} + a x_k for k = 0..n−1 as Y = p y_prev + B X."""
        if n not in self._mats:
            b = 1.0 - self._a
            k = np.arange(n)
            p = b ** (k + 1.0)
            diff = k[:, None] - k[None, :]
            bm = np.where(diff >= 0, self._a * b ** np.maximum(diff, 0), 0.0)
            self._mats[n] = (p[:, None].astype(np.float64), bm.astype(np.float64))
        return self._mats[n]

    def _flush(self) -> None:
        n = self._n
        if n == 0:
            return
        x = self._x[:n]
        if self._hist is None:  # start settled, not from zero
            self._y[:] = x[0]
            self._hist = np.repeat(x[:1], self._delay + 1, axis=0)
        p, bm = self._filter_mats(n)
        ys = p * self._y + bm @ x
        self._y[:] = ys[-1]
        if self.keep_steps:  # step j's output is the filtered sample `delay` steps before it
            self._steps.append(np.vstack([self._hist, ys])[1 : n + 1])
        keep = self._delay + 1
        self._hist = ys[-keep:] if n >= keep else np.vstack([self._hist, ys])[-keep:]
        self._n = 0

    def take_steps(self) -> F64:
        """The filtered, delayed contact wrench of each physics step since the last call,
        oldest first, (n, 6), without weight, bias or noise (`keep_steps` must be on)."""
        self._flush()
        out = np.vstack(self._steps) if self._steps else np.zeros((0, 6))
        self._steps = []
        return out

    def read(self, weight: F64) -> F64:
        """The reading now: the filtered contact sample from `delay` steps ago, plus the tool's
        weight at the current pose (it changes slowly: not filtered or delayed), bias, noise."""
        self._flush()
        noise = self._rng.standard_normal(6) * self._std
        contact = self._hist[0] if self._hist is not None else 0.0
        self.reading = contact + weight + self._bias + noise
        return self.reading.copy()


def tool_wrench(
    r_tool0: F64,
    p_tool0: F64,
    gravity: F64,
    mass: float,
    com: F64,
    contact: tuple[F64, F64] | None,
) -> F64:
    """True wrench on the tool at the tool0 origin in tool0 axes (inputs in the base frame)."""
    fg = r_tool0.T @ (mass * gravity)
    w = np.empty(6)
    w[:3] = fg
    w[3:] = np.cross(com, fg)
    if contact is not None:
        f, pc = contact
        w[:3] += r_tool0.T @ f
        w[3:] += r_tool0.T @ np.cross(pc - p_tool0, f)
    return w
