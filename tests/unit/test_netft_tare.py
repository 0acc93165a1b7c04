"""The box's software bias (0x0042) and the daemon's tare compose: the processed wrench is the
contact either way."""

from __future__ import annotations

import math

import numpy as np

from forceplan.adapters.netft import Calibration, Command, RdtBox, build_request
from forceplan.service.core.wrench import ToolLoad, WrenchProcessor

G = np.array([0.0, 0.0, -9.81])
TOOL = ToolLoad(1.2, np.array([0.01, 0.0, 0.07]))
OFFSET = np.array([0.3, -0.2, 0.5, 0.01, -0.01, 0.005])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def reading(r: np.ndarray, contact: np.ndarray) -> np.ndarray:
    f = r.T @ (TOOL.mass * G)
    out: np.ndarray = np.concatenate([f, np.cross(TOOL.com, f)]) + OFFSET + contact
    return out


def test_box_bias_then_tare_leaves_the_contact() -> None:
    cal = Calibration(1e6, 1e6)
    r_bias, r_tare, r_press = rot_x(0.3), rot_x(-0.5), rot_x(0.9)
    press = np.array([0.0, 1.0, 8.0, 0.02, 0.0, 0.0])
    for box_bias in (False, True):
        box = RdtBox(cal)
        box.receive_request(build_request(Command.START_REALTIME), ("127.0.0.1", 1))
        box.sample(reading(r_bias, np.zeros(6)))
        if box_bias:
            box.receive_request(build_request(Command.SET_BIAS), ("127.0.0.1", 1))
        at_tare = box.sample(reading(r_tare, np.zeros(6)))[0].record.wrench(cal)
        pressing = box.sample(reading(r_press, press))[0].record.wrench(cal)
        proc = WrenchProcessor(TOOL, cutoff_hz=math.inf)
        proc.tare(at_tare, r_tare)
        np.testing.assert_allclose(proc.process(pressing, r_press, 0.0), press, atol=3e-6)
