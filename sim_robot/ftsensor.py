"""6-axis force/torque sensor at the flange (sensor frame = tool0).

Sign convention: the reading is the wrench the ENVIRONMENT (surface and gravity) exerts on the
tool, reduced to the tool0 origin and expressed in tool0 axes: pressing the tool into a surface
with normal n reads +F n (rotated into tool0). At rest in free space it reads the tool's weight
m g (pointing down in the world), so it changes with orientation; inertial forces of the tool
are neglected (quasi-static). Then: first-order low-pass (the sensor's filter), a pure delay,
then a constant bias and white noise per reading (std as configured = std of a reading).
Sampled once per physics step; the newest delayed sample is what EGM reports.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sim_robot.config import FtSensorConfig

F64 = NDArray[np.float64]
_BLOCK = 4096


class FtSensor:
    def __init__(self, cfg: FtSensorConfig, dt: float, rng: np.random.Generator) -> None:
        self._alpha = (
            1.0 - math.exp(-2.0 * math.pi * cfg.lowpass_hz * dt) if cfg.lowpass_hz else 1.0
        )
        self._delay = round(cfg.delay_s / dt)
        self._ring = np.zeros((self._delay + 1, 6))
        self._head = 0
        self._state = np.zeros(6)
        self._bias = np.array(cfg.bias, dtype=np.float64)
        self._std = np.array([cfg.noise_force_std] * 3 + [cfg.noise_torque_std] * 3)
        self._rng = rng
        self._noise = np.zeros((_BLOCK, 6))
        self._k = _BLOCK
        self.reading = self._bias.copy()
        self._primed = False

    def sample(self, wrench: F64) -> None:
        """Feed the true wrench (tool0 frame) of this step."""
        if not self._primed:  # start settled, not from zero
            self._state[:] = wrench
            self._ring[:] = wrench
            self._primed = True
        self._state += self._alpha * (wrench - self._state)
        self._ring[self._head] = self._state
        self._head = (self._head + 1) % len(self._ring)
        if self._k == _BLOCK:
            self._noise = self._rng.standard_normal((_BLOCK, 6)) * self._std
            self._k = 0
        # oldest entry = the sample from `delay` steps ago
        self.reading = self._ring[self._head] + self._bias + self._noise[self._k]
        self._k += 1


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
