"""ArrivalStepper: a cycle is stepped in the links' arrival callbacks once every arm's state is
in; the loop's task gets the cycles in order, a step's error, or the silent arms."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import numpy as np
import pytest

from forceplan.service.core.robot import ArmTarget, LinkEvent, RobotState
from forceplan.service.runtime.arrival_stepper import ArrivalStepper
from forceplan.service.runtime.links import HookedLink, RobotLink


def _state(t: float) -> RobotState:
    return RobotState(t=t, epoch=1, joints=np.zeros(6), wrench=None)


class PulledLink:
    """A link without a callback: states only through `next_state`."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.queue: list[RobotState] = []

    async def open(self) -> None:
        pass

    async def close(self) -> None:
        pass

    async def next_state(self, timeout: float | None) -> RobotState | None:
        await asyncio.sleep(0)
        return self.queue.pop(0) if self.queue else None

    def send(self, target: ArmTarget) -> bool:
        return True

    def take_events(self) -> list[LinkEvent]:
        return []

    def drops(self) -> dict[str, int]:
        return {}

    def arrival_time(self) -> float | None:
        return None


class CallingLink(PulledLink):
    """A link that calls back on arrival, as the EGM and zenoh links do."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.newest: RobotState | None = None
        self.hook: Callable[[], None] | None = None

    def arrive(self, state: RobotState) -> None:
        self.newest = state
        if self.hook is not None:
            self.hook()

    def take_state(self) -> RobotState | None:
        state, self.newest = self.newest, None
        return state

    def on_arrival(self, hook: Callable[[], None] | None) -> None:
        self.hook = hook


def _stepper(
    links: dict[str, RobotLink], fail_at: float | None = None
) -> tuple[ArrivalStepper[dict[str, float]], list[dict[str, float]]]:
    stepped: list[dict[str, float]] = []

    def step(states: dict[str, RobotState]) -> dict[str, float]:
        times = {name: state.t for name, state in states.items()}
        if fail_at is not None and fail_at in times.values():
            raise ValueError(f"a step failed at {fail_at}")
        stepped.append(times)
        return times

    return ArrivalStepper(links, step), stepped


def test_the_links_ship_the_callback() -> None:
    from forceplan.service.runtime.link_egm import EgmLink
    from forceplan.service.runtime.link_zenoh import ZenohLink

    for link in (EgmLink, ZenohLink):
        assert issubclass(link, HookedLink), link


async def test_a_cycle_is_stepped_in_the_callback_once_every_arm_is_in() -> None:
    a, b = CallingLink("a"), CallingLink("b")
    stepper, stepped = _stepper({"a": a, "b": b})
    assert stepper.active
    stepper.start()
    a.arrive(_state(0.004))
    assert stepped == []  # b's state for the cycle is not in yet
    a.arrive(_state(0.008))  # newest wins
    b.arrive(_state(0.008))
    assert stepped == [{"a": 0.008, "b": 0.008}]  # stepped here, not in the task
    a.arrive(_state(0.012))
    b.arrive(_state(0.012))
    assert await stepper.next(1.0) == [{"a": 0.008, "b": 0.008}, {"a": 0.012, "b": 0.012}]
    assert not stepper.pending


async def test_a_state_that_came_before_the_start_is_stepped_at_the_start() -> None:
    link = CallingLink("a")
    stepper, stepped = _stepper({"a": link})
    link.arrive(_state(0.004))  # no hook yet: it waits in the link
    assert stepped == []
    stepper.start()
    assert stepped == [{"a": 0.004}]


async def test_a_state_taken_at_the_start_waits_for_the_other_arm_s() -> None:
    a, b = CallingLink("a"), CallingLink("b")
    stepper, stepped = _stepper({"a": a, "b": b})
    a.arrive(_state(0.004))
    stepper.start()  # a's is taken, b has none: no step, and a's is not lost
    assert stepped == []
    b.arrive(_state(0.004))
    assert stepped == [{"a": 0.004, "b": 0.004}]


async def test_a_timeout_names_the_silent_arms_and_drops_the_others_states() -> None:
    a, b = CallingLink("a"), CallingLink("b")
    stepper, stepped = _stepper({"a": a, "b": b})
    stepper.start()
    a.arrive(_state(0.004))
    assert await stepper.next(0.01) == []
    assert stepper.take_silent() == ["b"]
    b.arrive(_state(0.008))  # a's old state was dropped: no cycle of mixed times
    assert stepped == []
    a.arrive(_state(0.008))
    assert stepped == [{"a": 0.008, "b": 0.008}]


async def test_a_step_that_raises_stops_the_stepping_and_the_task_gets_the_error() -> None:
    link = CallingLink("a")
    stepper, stepped = _stepper({"a": link}, fail_at=0.008)
    stepper.start()
    link.arrive(_state(0.004))
    link.arrive(_state(0.008))  # raises inside the callback: not lost there
    link.arrive(_state(0.012))  # nobody steps after a failure
    assert stepped == [{"a": 0.004}]
    with pytest.raises(ValueError, match=r"failed at 0\.008"):
        await stepper.next(1.0)
    assert link.hook is None


async def test_after_stop_a_late_state_is_not_stepped() -> None:
    link = CallingLink("a")
    stepper, stepped = _stepper({"a": link})
    stepper.start()
    stepper.stop()
    link.arrive(_state(0.004))
    assert stepped == [] and link.hook is None


async def test_the_task_wakes_when_a_cycle_is_stepped() -> None:
    link = CallingLink("a")
    stepper, _ = _stepper({"a": link})
    stepper.start()
    loop = asyncio.get_running_loop()
    loop.call_later(0.01, link.arrive, _state(0.004))
    started = loop.time()
    assert await stepper.next(5.0) == [{"a": 0.004}]
    assert loop.time() - started < 2.5  # woken by the step, not by the timeout


async def test_links_without_the_callback_are_pulled_and_stepped_by_the_task() -> None:
    a, b = PulledLink("a"), CallingLink("b")  # one without: all are pulled
    stepper, stepped = _stepper({"a": a, "b": b})
    assert not stepper.active
    stepper.start()
    a.queue.append(_state(0.004))
    b.queue.append(_state(0.004))
    assert await stepper.next(0.01) == [{"a": 0.004, "b": 0.004}]
    a.queue.append(_state(0.008))
    assert await stepper.next(0.01) == []
    assert stepper.take_silent() == ["b"]
    assert stepped == [{"a": 0.004, "b": 0.004}]
