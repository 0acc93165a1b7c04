"""The task clock over more than one pause, and the reason a finished task retracts with,
against the in-memory robot (robot time). Survivors of the mutation pass on phases.Track."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forceplan.service.core.supervisor import State

from .test_cycle import _config, _robot

OUTER_S = 0.04  # exp1's outer period: the clock is read on outer steps


def test_two_pauses_both_stop_the_task_clock() -> None:
    """τ = robot time since track − (time paused): 12 s in, two pauses of 1 s and 1.5 s with
    1 s of tracking between and after them give τ = τ₀ + 2 s."""
    robot = _robot(_config(duration=30.0))
    robot.run(12.0)
    controller = robot.controller
    assert controller.state is State.TRACK
    before = controller.task_time
    for pause in (1.0, 1.5):
        controller.task.paused = True
        robot.run(pause)
        controller.task.paused = False
        robot.run(1.0)
    assert controller.task_time == pytest.approx(before + 2.0, abs=3 * OUTER_S)


def test_a_finished_task_retracts_with_its_reason() -> None:
    robot = _robot(_config(duration=2.0))
    robot.run(14.0)
    transitions = robot.controller.supervisor.take_transitions()
    [finished] = [t for t in transitions if (t.source, t.target) == (State.TRACK, State.RETRACT)]
    assert finished.reason == "task finished"


def test_tracking_feeds_forward_the_paths_speed_and_a_pause_none() -> None:
    """exp1's circle x_0 = c + r sin(2πτ/T) e1 + r cos(2πτ/T) e2 (r = 40 mm, T = 60 s) moves
    at r 2π/T = 4.19 mm/s along x_0' = r ω (cos(ωτ) e1 − sin(ωτ) e2); paused, nothing."""
    robot = _robot(_config(duration=30.0))
    robot.run(12.0)
    controller = robot.controller
    assert controller.state is State.TRACK
    step = robot.step()
    while not step.record.outer:
        step = robot.step()
    radius, omega = 0.040, 2.0 * math.pi / 60.0
    tau = controller.task_time
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(robot.normal, e1)
    expected = radius * omega * (math.cos(omega * tau) * e1 - math.sin(omega * tau) * e2)
    speeds = step.target.cartesian_speeds
    assert speeds is not None
    assert speeds[:3] == pytest.approx(expected, abs=2e-5)
    controller.task.paused = True
    robot.run(0.2)
    paused = robot.step().target.cartesian_speeds
    assert paused is not None and not paused.any()


def test_the_descent_slows_to_the_contact_speed_near_the_surface() -> None:
    """approach_speed 10 mm/s, contact_speed 2 mm/s, slow band 5 mm, ramp 5 mm, from 20 mm
    above the plane: the reference moves along −n at 10 mm/s until 10 mm above it, and at
    2 mm/s over the last 5 mm, where it touches."""
    config = _config(duration=30.0)
    approach = config.surface_task.approach.model_copy(
        update={"approach_speed": 0.01, "contact_speed": 0.002, "slow_band": 0.005}
    )
    config = config.model_copy(
        update={"task": config.task.model_copy(update={"approach": approach})}
    )
    robot = _robot(config)
    speeds: list[float] = []
    for _ in range(round(20.0 / 0.004)):
        step = robot.step()
        if step.record.state is State.CONTACT:
            break
        v = step.target.cartesian_speeds
        if step.record.outer and v is not None and v[:3].any():
            speeds.append(float(-(v[:3] @ robot.normal)))  # along −n
    else:
        pytest.fail("no contact")
    assert max(speeds) == pytest.approx(0.01)
    assert speeds[-1] == pytest.approx(0.002)


def test_contact_is_confirmed_on_the_second_cycle_above_the_threshold() -> None:
    """exp1: contact_force 0.5 N, contact_cycles 2 (the default): the first robot cycle above
    0.5 N is still the approach, the second is contact. The descent's reference is its own
    nominal (x_0 = x_d)."""
    robot = _robot(_config(duration=30.0))
    records = robot.run(12.0)
    first = next(i for i, r in enumerate(records) if r.f[2] > 0.5)
    assert records[first].state is State.APPROACH
    assert records[first + 1].f[2] > 0.5
    assert records[first + 1].state is State.CONTACT
    descent = [r for r in records[:first] if r.outer and r.state is State.APPROACH]
    assert np.array_equal(descent[-1].x_0, descent[-1].x_d)


def test_no_contact_faults_after_clearance_and_max_travel() -> None:
    """20 mm of clearance + 60 mm of max_travel (the default) without a surface."""
    robot = _robot(_config())
    robot.surface_present = False
    robot.run(40.0)
    assert robot.controller.state is State.FAULT
    assert robot.controller.supervisor.fault_reason == "no contact after 80 mm of descent"


def test_contact_claimed_far_below_the_nominal_surface_says_below() -> None:
    robot = _robot(_config())
    robot.point = robot.point - robot.normal * 0.015  # the real surface is 15 mm lower
    robot.run(20.0)
    assert robot.controller.state is State.FAULT
    reason = robot.controller.supervisor.fault_reason or ""
    assert " mm below the nominal surface" in reason, reason
