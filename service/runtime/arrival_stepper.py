"""Step a cell from its links' arrival callbacks: the reply leaves with no task to wake.

The daemon's loop task used to wait for each arm's next state, which the socket's callback
handed it through a future: the loop then ran a pass to resume the task (about 17 µs at p50,
50 µs at p99 on this project's CI kind, polling; 47 and 92 µs sleeping; see
`bench/bench_daemon_segments.py`). With links that call back (`HookedLink`), the step runs in
that callback as soon as every arm's state for the cycle is in, and its target is sent from
there. What the loop's task still does per cycle (the recording, telemetry, transitions,
progress) waits for it in `next`, in the order the cycles were stepped.

Everything runs on the loop's thread: a command from the operator runs between two callbacks,
never inside a step.
"""

from __future__ import annotations

import asyncio
import functools
from collections import deque
from collections.abc import Callable, Mapping
from typing import Generic, TypeVar

from forceplan.service.core.robot import RobotState
from forceplan.service.runtime.links import HookedLink, RobotLink

Stepped = TypeVar("Stepped")


def _resolve(waiter: asyncio.Future[None]) -> None:
    if not waiter.done():
        waiter.set_result(None)


class ArrivalStepper(Generic[Stepped]):
    """Calls `step(states)` once every arm has a state newer than its last stepped one; the
    results queue for `next`. A step that raises stops the stepping; `next` raises it."""

    def __init__(
        self, links: Mapping[str, RobotLink], step: Callable[[dict[str, RobotState]], Stepped]
    ) -> None:
        self._all = dict(links)
        self._links = {name: link for name, link in links.items() if isinstance(link, HookedLink)}
        self.active = len(self._links) == len(links) > 0  # else `next` pulls the states
        self._step = step
        self._arrived: set[str] = set()  # hooked arms with a state not yet stepped
        self._fresh: dict[str, RobotState] = {}  # taken while another arm's was not in
        self._pulled: dict[str, RobotState] = {}  # the pulled arms' states, last `next`
        self._stepped: deque[Stepped] = deque()
        self._error: Exception | None = None
        self._waiter: asyncio.Future[None] | None = None
        self._running = False

    def start(self) -> None:
        """Install the hooks, and step on what has arrived already."""
        if not self.active:
            return
        self._running = True
        for name, link in self._links.items():
            link.on_arrival(functools.partial(self._on_arrival, name))
        for name in self._links:
            self._on_arrival(name)

    def stop(self) -> None:
        """No step after this: a datagram that comes late finds nobody to step it."""
        self._running = False
        for link in self._links.values():
            link.on_arrival(None)

    @property
    def pending(self) -> bool:
        """Cycles stepped (or a step's error) that `next` would return without waiting."""
        return bool(self._stepped) or self._error is not None

    def take_silent(self) -> list[str]:
        """After `next` found no cycle: the arms whose state did not come. The states of the
        others are dropped (a cell steps only when all its arms' have arrived)."""
        heard = set(self._pulled) | self._arrived | set(self._fresh)
        for name in self._arrived:
            self._links[name].take_state()
        self._arrived, self._fresh, self._pulled = set(), {}, {}
        return [name for name in self._all if name not in heard]

    async def next(self, timeout: float) -> list[Stepped]:
        """The cycles stepped since the last call, oldest first; waits up to `timeout` s for
        one ([]: none came). Links that do not call back are read and stepped here."""
        if not self.active:
            self._pulled = await next_states(self._all, timeout)
            if len(self._pulled) < len(self._all):
                return []
            states, self._pulled = self._pulled, {}
            return [self._step(states)]
        if not self._stepped and self._error is None:
            loop = asyncio.get_running_loop()
            waiter = self._waiter = loop.create_future()
            timer = loop.call_later(timeout, _resolve, waiter)
            try:
                await waiter
            finally:
                timer.cancel()
                self._waiter = None
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        stepped = list(self._stepped)
        self._stepped.clear()
        return stepped

    def _on_arrival(self, name: str) -> None:
        if not self._running:
            return
        self._arrived.add(name)
        if len(self._arrived) < len(self._links):
            return
        # Taken only now, each link's newest: one that came twice meanwhile counts the older
        # as superseded, as the link's own `next_state` would.
        for arm, link in self._links.items():
            state = link.take_state()
            if state is not None:
                self._fresh[arm] = state
        if len(self._fresh) < len(self._links):  # at the start: not every arm had a state
            self._arrived = set(self._fresh)
            return
        states, self._fresh, self._arrived = self._fresh, {}, set()
        try:
            self._stepped.append(self._step(states))
        except Exception as exc:  # raised by `next` in the loop's task, not lost in a callback
            self._error = exc
            self.stop()
        if self._waiter is not None:
            _resolve(self._waiter)


async def next_states(links: Mapping[str, RobotLink], timeout: float) -> dict[str, RobotState]:
    """The arms' next states, pulled; an arm silent for `timeout` is missing."""
    if len(links) == 1:  # the common case, without a task per arm per cycle
        name, link = next(iter(links.items()))
        state = await link.next_state(timeout)
        return {} if state is None else {name: state}
    results = await asyncio.gather(*(link.next_state(timeout) for link in links.values()))
    return {name: state for name, state in zip(links, results, strict=True) if state}
