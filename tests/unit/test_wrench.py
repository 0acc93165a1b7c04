"""Unit tests for service.core.wrench: tare, gravity compensation, low-pass, frame transform."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from forceplan.service.core.wrench import ToolLoad, WrenchProcessor

G = np.array([0.0, 0.0, -9.81])
TOOL = ToolLoad(mass=1.2, com=np.array([0.01, -0.02, 0.08]))
BIAS = np.array([3.0, -1.5, 7.0, 0.2, -0.1, 0.05])


def rot(axis: str, angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def sensor_reading(
    R_ws: NDArray[np.float64], contact_sensor: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """What the simulated sensor reports: bias + tool weight + contact (sensor frame)."""
    f = R_ws.T @ (TOOL.mass * G)
    w = BIAS + np.concatenate((f, np.cross(TOOL.com, f)))
    if contact_sensor is not None:
        w = w + contact_sensor
    return w


ORIENTATIONS = [
    np.eye(3),
    rot("x", math.pi),  # tool pointing down, a typical working pose
    rot("x", 0.7) @ rot("y", -1.1),
    rot("z", 2.0) @ rot("x", math.radians(43.5)),
    rot("y", math.pi / 2) @ rot("z", 0.3),
]


def test_tare_then_tilt_compensates_to_zero() -> None:
    wp = WrenchProcessor(TOOL, cutoff_hz=math.inf)
    tare_pose = rot("x", 0.4) @ rot("y", 0.9)  # tare works in any pose
    wp.tare(sensor_reading(tare_pose), tare_pose)
    assert wp.is_tared
    np.testing.assert_allclose(wp.bias, BIAS, atol=1e-12)
    for k, R in enumerate(ORIENTATIONS):
        out = wp.process(sensor_reading(R), R, now=0.004 * k)
        np.testing.assert_allclose(out, np.zeros(6), atol=1e-9)


def test_uncompensated_weight_is_visible_without_tare() -> None:
    wp = WrenchProcessor(TOOL, cutoff_hz=math.inf)
    R = ORIENTATIONS[2]
    out = wp.process(sensor_reading(R), R, now=0.0)
    np.testing.assert_allclose(out, BIAS, atol=1e-9)  # weight removed, bias not
    assert not wp.is_tared


def test_known_contact_is_recovered() -> None:
    wp = WrenchProcessor(TOOL, cutoff_hz=math.inf)
    wp.tare(sensor_reading(np.eye(3)), np.eye(3))
    R = rot("x", math.pi) @ rot("z", 0.5)
    contact = np.array([1.0, -2.0, 10.0, 0.3, 0.1, -0.2])
    out = wp.process(sensor_reading(R, contact), R, now=1.0)
    np.testing.assert_allclose(out, contact, atol=1e-9)


def test_lowpass_step_time_constant() -> None:
    fc = 5.0
    tau = 1.0 / (2 * math.pi * fc)
    wp = WrenchProcessor(ToolLoad(mass=0.0), cutoff_hz=fc)
    assert wp.time_constant == pytest.approx(tau)
    R = np.eye(3)
    wp.process(np.zeros(6), R, now=0.0)  # initialises at 0
    step = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    dt = 0.004
    t, out = 0.0, np.zeros(6)
    while t < tau - 1e-12:
        t += dt
        out = wp.process(step, R, now=t)
    # at t ≈ τ a first-order system has reached 1 − 1/e of the step
    expected = 10.0 * (1.0 - math.exp(-t / tau))
    assert out[2] == pytest.approx(expected, rel=1e-9)
    assert 10.0 * (1 - math.exp(-1)) == pytest.approx(out[2], rel=0.15)
    np.testing.assert_allclose(out[[0, 1, 3, 4, 5]], 0.0)


def test_lowpass_uses_actual_dt() -> None:
    # One call 0.1 s later must equal ten calls 0.01 s apart (exact discretisation).
    tau_fc = 2.0
    R = np.eye(3)
    step = np.ones(6)
    a = WrenchProcessor(ToolLoad(mass=0.0), cutoff_hz=tau_fc)
    b = WrenchProcessor(ToolLoad(mass=0.0), cutoff_hz=tau_fc)
    a.process(np.zeros(6), R, now=0.0)
    b.process(np.zeros(6), R, now=0.0)
    out_a = a.process(step, R, now=0.1)
    out_b = np.zeros(6)
    for k in range(1, 11):
        out_b = b.process(step, R, now=0.01 * k)
    np.testing.assert_allclose(out_a, out_b, rtol=1e-12)
    assert 0.0 < out_a[0] < 1.0


def test_first_call_initialises_and_repeated_time_holds() -> None:
    wp = WrenchProcessor(ToolLoad(mass=0.0), cutoff_hz=1.0)
    R = np.eye(3)
    w = np.arange(6, dtype=float)
    np.testing.assert_allclose(wp.process(w, R, now=5.0), w)
    np.testing.assert_allclose(wp.process(w + 100.0, R, now=5.0), w)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_raises_and_keeps_state(bad: float) -> None:
    wp = WrenchProcessor(ToolLoad(mass=0.0), cutoff_hz=1.0)
    R = np.eye(3)
    first = wp.process(np.ones(6), R, now=0.0)
    raw = np.ones(6)
    raw[4] = bad
    with pytest.raises(ValueError, match="non-finite"):
        wp.process(raw, R, now=0.01)
    R_bad = np.eye(3)
    R_bad[1, 1] = bad
    with pytest.raises(ValueError, match="non-finite"):
        wp.process(np.ones(6), R_bad, now=0.01)
    with pytest.raises(ValueError, match="non-finite"):
        wp.tare(raw, R)
    assert not wp.is_tared
    with pytest.raises(ValueError, match="now"):
        wp.process(np.ones(6), R, now=bad)
    np.testing.assert_allclose(wp.process(np.ones(6), R, now=0.0), first)


def test_bad_shapes_rotation_and_time_raise() -> None:
    wp = WrenchProcessor(TOOL, cutoff_hz=10.0)
    with pytest.raises(ValueError, match="shape"):
        wp.process(np.zeros(5), np.eye(3), now=0.0)
    with pytest.raises(ValueError, match="rotation"):
        wp.process(np.zeros(6), 2.0 * np.eye(3), now=0.0)
    with pytest.raises(ValueError, match="rotation"):
        wp.process(np.zeros(6), -np.eye(3), now=0.0)  # a reflection
    wp.process(np.zeros(6), np.eye(3), now=1.0)
    with pytest.raises(ValueError, match="backwards"):
        wp.process(np.zeros(6), np.eye(3), now=0.5)
    with pytest.raises(ValueError, match="cutoff"):
        WrenchProcessor(TOOL, cutoff_hz=0.0)
    with pytest.raises(ValueError, match="com"):
        ToolLoad(mass=1.0, com=np.zeros(2))


def test_reset_forgets_bias_and_filter() -> None:
    wp = WrenchProcessor(ToolLoad(mass=0.0), cutoff_hz=1.0)
    R = np.eye(3)
    wp.tare(np.ones(6), R)
    wp.process(np.ones(6), R, now=0.0)
    wp.reset()
    assert not wp.is_tared
    np.testing.assert_allclose(wp.bias, 0.0)
    # filter re-initialises on the next call: no memory of the earlier value
    np.testing.assert_allclose(wp.process(np.full(6, 4.0), R, now=0.0), 4.0)


def test_to_frame_hand_example() -> None:
    # Sensor rotated +90° about z relative to the target; sensor origin at p = (0, 0, 0.2)
    # in the target frame (e.g. flange above the TCP). A pure force along sensor x:
    R = rot("z", math.pi / 2)
    w_s = np.array([10.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    p = np.array([0.0, 0.0, 0.2])
    out = WrenchProcessor.to_frame(w_s, R, p)
    # f_t = R (10, 0, 0) = (0, 10, 0); n_t = R (0, 0, 1) + p × f_t = (0,0,1) + (-2, 0, 0)
    np.testing.assert_allclose(out, [0.0, 10.0, 0.0, -2.0, 0.0, 1.0], atol=1e-12)


def test_to_frame_round_trip_and_power_invariance() -> None:
    rng = np.random.default_rng(3)
    R = ORIENTATIONS[3]
    p = rng.normal(size=3)
    w = rng.normal(size=6)
    wt = WrenchProcessor.to_frame(w, R, p)
    # inverse transform: R_st = Rᵀ, sensor-frame position of target origin = −Rᵀ p
    back = WrenchProcessor.to_frame(wt, R.T, -R.T @ p)
    np.testing.assert_allclose(back, w, atol=1e-12)
    # the power of a twist is frame-independent
    v_s = rng.normal(size=3)
    om_s = rng.normal(size=3)
    om_t = R @ om_s
    v_t = R @ v_s - np.cross(om_t, p)  # velocity of the target origin
    assert float(w[:3] @ v_s + w[3:] @ om_s) == pytest.approx(
        float(wt[:3] @ v_t + wt[3:] @ om_t), rel=1e-12
    )


def test_the_float_filter_is_numpys_arithmetic_to_the_bit() -> None:
    """process_at_pose runs in floats for speed; it must give exactly numpy's
    raw - bias - tool and y + alpha (u - y), element by element (lockstep runs replay)."""
    rng = np.random.default_rng(3)
    wp = WrenchProcessor(TOOL, cutoff_hz=30.0)
    wp.tare(sensor_reading(ORIENTATIONS[1]), ORIENTATIONS[1])
    y: NDArray[np.float64] | None = None
    for k in range(50):
        R = ORIENTATIONS[k % len(ORIENTATIONS)]
        raw = sensor_reading(R) + rng.normal(0.0, 3.0, 6)
        u = raw - wp.bias - wp.tool_wrench(R)
        alpha = -math.expm1(-(0.004 * k - 0.004 * (k - 1)) / wp.time_constant)
        y = u if y is None else y + alpha * (u - y)
        got = wp.process_at_pose(raw, R, 0.004 * k)
        assert got.tobytes() == y.tobytes()
