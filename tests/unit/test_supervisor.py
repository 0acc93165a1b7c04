"""The supervisor alone: its transition log, the reference rate limit and the workspace box,
with numbers from the safety section (no cycle, no robot), so mutmut's tests for it are fast."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from forceplan.service.config import SafetyConfig
from forceplan.service.core.supervisor import IN_CONTACT, State, Supervisor, Transition

# A box that is not symmetric on any axis, so a swapped bound or axis shows.
SAFETY = SafetyConfig(
    max_force=40.0,
    max_reference_step=0.002,
    max_reference_speed=0.1,
    workspace_min=(0.3, -0.8, 0.1),
    workspace_max=(1.5, 0.7, 1.2),
)
CENTRE = np.array([0.9, 0.0, 0.6])


def _supervisor() -> Supervisor:
    return Supervisor("rob2", SAFETY)


def test_the_states_and_which_of_them_may_touch_the_surface() -> None:
    """The names are the wire and recording vocabulary; approach, contact and track may be
    touching (leaving them goes through retract), the others not."""
    assert [s.value for s in State] == [
        "idle", "approach", "contact", "track", "retract", "done", "fault", "identify",
    ]  # fmt: skip
    assert {State.APPROACH, State.CONTACT, State.TRACK} == IN_CONTACT


def test_a_new_supervisor_is_idle_with_nothing_logged() -> None:
    sup = _supervisor()
    assert sup.state is State.IDLE
    assert sup.fault_reason is None
    assert sup.take_transitions() == []
    assert sup.arm == "rob2"


def test_every_transition_is_logged_once_with_its_time_arm_and_reason() -> None:
    sup = _supervisor()
    sup.go(State.APPROACH, "start", 1.5)
    sup.go(State.APPROACH, "again", 1.6)  # no change of state: nothing logged
    sup.go(State.CONTACT, "touched", 2.25)
    assert sup.state is State.CONTACT
    assert sup.take_transitions() == [
        Transition(1.5, "rob2", State.IDLE, State.APPROACH, "start"),
        Transition(2.25, "rob2", State.APPROACH, State.CONTACT, "touched"),
    ]
    assert sup.take_transitions() == []  # taken: the log starts empty again
    sup.go(State.TRACK, "settled", 3.0)
    assert sup.take_transitions() == [
        Transition(3.0, "rob2", State.CONTACT, State.TRACK, "settled")
    ]


def test_each_transition_is_logged_for_the_operator(caplog: pytest.LogCaptureFixture) -> None:
    sup = _supervisor()
    with caplog.at_level(logging.INFO, logger="forceplan.supervisor"):
        sup.go(State.APPROACH, "start", 0.0)
        sup.go(State.APPROACH, "again", 0.1)
    assert [(r.name, r.levelno, r.getMessage()) for r in caplog.records] == [
        ("forceplan.supervisor", logging.INFO, "rob2: idle -> approach (start)")
    ]


def test_only_a_fault_sets_the_fault_reason_and_only_clear_fault_clears_it() -> None:
    sup = _supervisor()
    sup.go(State.APPROACH, "start", 0.0)
    assert sup.fault_reason is None
    sup.go(State.FAULT, "force too high", 1.0)
    assert sup.fault_reason == "force too high"
    sup.go(State.IDLE, "operator", 2.0)  # leaving fault keeps the reason until it is cleared
    assert sup.fault_reason == "force too high"
    sup.clear_fault()
    assert sup.fault_reason is None
    assert sup.state is State.IDLE


def test_a_step_within_the_limits_is_passed_through_unchanged() -> None:
    """bound = min(2 mm, 0.1 m/s · 0.04 s = 4 mm) = 2 mm; a 1.5 mm step is the same object."""
    sup = _supervisor()
    proposed = CENTRE + np.array([0.0009, -0.0012, 0.0])  # 1.5 mm (3-4-5)
    assert sup.limit_step(CENTRE, proposed, 0.04) is proposed
    origin, exactly = np.zeros(3), np.array([0.0, 0.0, 0.002])  # exactly 2 mm in floats
    assert sup.limit_step(origin, exactly, 0.04) is exactly
    assert sup.limit_step(CENTRE, CENTRE, 0.0) is CENTRE  # no motion, even with dt = 0


def test_a_long_step_is_cut_to_the_bound_along_its_own_direction() -> None:
    """A (3, −4, 12)·1 mm step is 13 mm; cut to 2 mm it is (3, −4, 12)·(2/13) mm. With
    dt = 8 ms the speed bound 0.1 · 0.008 = 0.8 mm is the smaller one."""
    sup = _supervisor()
    step = np.array([0.003, -0.004, 0.012])
    cut = sup.limit_step(CENTRE, CENTRE + step, 0.04)
    assert cut - CENTRE == pytest.approx(step * (2.0 / 13.0), abs=1e-12)
    slow = sup.limit_step(CENTRE, CENTRE + step, 0.008)
    assert slow - CENTRE == pytest.approx(step * (0.0008 / 0.013), abs=1e-12)
    assert math.dist(slow.tolist(), CENTRE.tolist()) == pytest.approx(0.0008)


def test_a_one_metre_jump_is_cut_too() -> None:
    """A target in mm read as m (a 1 m jump) must be cut to 2 mm like any long step."""
    sup = _supervisor()
    cut = sup.limit_step(np.zeros(3), np.array([1.0, 0.0, 0.0]), 0.04)
    assert cut == pytest.approx([0.002, 0.0, 0.0], abs=1e-15)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_each_axis_counts_in_the_step_length(axis: int) -> None:
    """A 3 mm step along one axis alone is over the 2 mm bound, whichever axis it is."""
    sup = _supervisor()
    step = np.zeros(3)
    step[axis] = -0.003
    cut = sup.limit_step(CENTRE, CENTRE + step, 0.04)
    assert cut - CENTRE == pytest.approx(step * (2.0 / 3.0), abs=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_workspace_box_is_closed_and_checked_on_every_face(axis: int) -> None:
    sup = _supervisor()
    lo, hi = SAFETY.workspace_min[axis], SAFETY.workspace_max[axis]
    for inside in (lo, hi, (lo + hi) / 2):
        point = CENTRE.copy()
        point[axis] = inside
        assert sup.outside_workspace(point) is None, point
    for outside in (lo - 1e-6, hi + 1e-6):
        point = CENTRE.copy()
        point[axis] = outside
        assert "outside the workspace box" in (sup.outside_workspace(point) or ""), point


def test_the_workspace_message_names_the_reference_to_a_tenth_of_a_millimetre() -> None:
    sup = _supervisor()
    assert sup.outside_workspace(np.array([1.61234, 0.0, 0.6])) == (
        "reference [1.6123, 0.0, 0.6] outside the workspace box"
    )


def test_the_force_limit_message_names_the_force_and_the_limit() -> None:
    sup = _supervisor()
    assert sup.force_exceeded(40.0) is None
    assert sup.force_exceeded(-100.0) is None  # pulling away is not pressing too hard
    assert sup.force_exceeded(52.34) == "normal force 52.3 N above the 40 N limit"
