"""forceplan.service.runtime.rt: options from the environment, and prepare() in a process of
its own (it changes the interpreter and the scheduling of the thread that calls it)."""

from __future__ import annotations

import asyncio
import json
import os
import re
import subprocess
import sys
import time

import pytest

from forceplan.service.runtime.rt import RealtimeOptions, busy_poll
from tests.integration.processes import REPO

PROBE = """
import gc, json, os, sys, weakref
from forceplan.service.runtime.rt import Collector, RealtimeOptions, prepare
junk = [[i] for i in range(10000)]
lines = prepare(RealtimeOptions.from_environ(os.environ))
enabled_after_prepare = gc.isenabled()

class Node:
    pass

def pair():
    a, b = Node(), Node()
    a.other, b.other = b, a  # a cycle: once dropped, freed by a collection only
    return a

collector = Collector(not enabled_after_prepare, now=0.0)
young = weakref.ref(pair())
alive = [Node() for _ in range(gc.get_threshold()[0] + 10)]  # past generation 0's threshold
collector.after_cycle(resting=False, now=1.0)
young_freed = young() is None
held = pair()
gc.collect(1)  # held: now in the oldest generation, where only a full collection looks
old = weakref.ref(held)
del held
collector.after_cycle(resting=False, now=100.0)  # in a task: no full collection
kept_in_task = old() is not None
collector.after_cycle(resting=True, now=100.0)  # at rest, 60 s after the last
print(json.dumps({
    "lines": lines,
    "threshold": gc.get_threshold(),
    "frozen": gc.get_freeze_count(),
    "interval": sys.getswitchinterval(),
    "affinity": sorted(os.sched_getaffinity(0)),
    "policy": os.sched_getscheduler(0),
    "enabled_after_prepare": enabled_after_prepare,
    "young_freed": young_freed,
    "kept_in_task": kept_in_task,
    "old_freed_at_rest": old() is None,
    "collections": [collector.young, collector.full],
    "summary": collector.summary(),
    "enabled_after_close": (collector.close(), gc.isenabled())[1],
}))
"""


def _run(env: dict[str, str]) -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE],
        env={**os.environ, "PYTHONPATH": str(REPO), **env},
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    result: dict[str, object] = json.loads(out.stdout)
    return result


def test_defaults_freeze_the_gc_and_stop_full_collections() -> None:
    got = _run({})
    threshold = got["threshold"]
    assert isinstance(threshold, list) and threshold[2] >= 1 << 30
    assert isinstance(got["frozen"], int) and got["frozen"] > 10000
    assert got["interval"] == pytest.approx(1e-3)
    assert got["policy"] == os.SCHED_OTHER  # nothing asked: normal scheduling


def test_the_loop_collects_young_garbage_after_a_cycle_and_the_rest_only_at_rest() -> None:
    got = _run({})
    assert got["enabled_after_prepare"] is False  # no collection falls inside a step
    assert got["young_freed"] is True
    assert got["kept_in_task"] is True and got["old_freed_at_rest"] is True
    assert got["collections"] == [1, 1]
    assert got["enabled_after_close"] is True
    summary = str(got["summary"])  # what the exit log says the collections took
    assert summary.startswith("gc: 1 young collections after replies (") and "1 full" in summary
    assert re.search(r"the longest \d+\.\d\d ms", summary), summary


def test_without_freezing_python_collects_as_usual() -> None:
    got = _run({"FORCEPLAN_RT_GC": "0"})
    assert got["enabled_after_prepare"] is True
    assert got["collections"] == [0, 0] and got["old_freed_at_rest"] is False


def test_privileged_steps_apply_or_say_why_not() -> None:
    """Affinity to one allowed CPU always works; FIFO and mlockall depend on the machine's
    grants: either applied or skipped with a reason, never an exception."""
    cpu = min(os.sched_getaffinity(0))
    got = _run(
        {
            "FORCEPLAN_RT_PRIORITY": "10",
            "FORCEPLAN_RT_CPUS": str(cpu),
            "FORCEPLAN_RT_MLOCK": "1",
            "FORCEPLAN_RT_GC": "0",
            "FORCEPLAN_RT_SWITCH_INTERVAL_US": "500",
        }
    )
    lines = got["lines"]
    assert isinstance(lines, list)
    assert not any(line.startswith("gc:") for line in lines)
    assert got["affinity"] == [cpu] and got["interval"] == pytest.approx(5e-4)
    fifo = next(line for line in lines if "SCHED_FIFO" in line)
    policy = got["policy"]
    assert isinstance(policy, int)
    reset = getattr(os, "SCHED_RESET_ON_FORK", 0)
    assert ("skipped" in fifo) == (policy & ~reset != os.SCHED_FIFO)
    if "skipped" not in fifo:
        assert policy & reset  # the recorder's writer process will run normally
    assert any(line.startswith("mlockall") for line in lines)


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("FORCEPLAN_RT_PRIORITY", "100", "1-99"),
        ("FORCEPLAN_RT_PRIORITY", "high", "integer"),
        ("FORCEPLAN_RT_CPUS", "1,a", "FORCEPLAN_RT_CPUS"),
        ("FORCEPLAN_RT_MLOCK", "maybe", "0 or 1"),
        ("FORCEPLAN_RT_SWITCH_INTERVAL_US", "0", "> 0"),
    ],
)
def test_bad_environment_values_name_the_variable(name: str, value: str, message: str) -> None:
    with pytest.raises(ValueError, match=message) as info:
        RealtimeOptions.from_environ({name: value})
    assert name in str(info.value)


def test_cpu_lists_and_ranges() -> None:
    options = RealtimeOptions.from_environ({"FORCEPLAN_RT_CPUS": "0, 2-3"})
    assert options.cpus == frozenset({0, 2, 3})
    assert RealtimeOptions.from_environ({}) == RealtimeOptions()


def test_busy_polling_under_sched_fifo_is_refused_naming_both() -> None:
    """A real-time thread that never sleeps starves the kernel's own threads on its CPU."""
    env = {"FORCEPLAN_RT_BUSY_POLL": "1", "FORCEPLAN_RT_PRIORITY": "50"}
    with pytest.raises(ValueError, match="FORCEPLAN_RT_BUSY_POLL=1 with FORCEPLAN_RT_PRIORITY"):
        RealtimeOptions.from_environ(env)
    assert RealtimeOptions.from_environ({**env, "FORCEPLAN_RT_BUSY_POLL": "0"}).fifo_priority == 50


def test_busy_poll_is_off_unless_asked_and_parsed_as_a_flag() -> None:
    assert not RealtimeOptions.from_environ({}).busy_poll
    assert RealtimeOptions.from_environ({"FORCEPLAN_RT_BUSY_POLL": "1"}).busy_poll
    with pytest.raises(ValueError, match="FORCEPLAN_RT_BUSY_POLL must be 0 or 1"):
        RealtimeOptions.from_environ({"FORCEPLAN_RT_BUSY_POLL": "spin"})


def _cpu_seconds_while_waiting(spin: bool, wait_s: float) -> tuple[float, bool]:
    """CPU time this thread spends in an event loop awaiting `wait_s`, and whether a timer
    due half-way fired (busy polling must not starve the loop's own timers)."""

    async def wait() -> tuple[float, bool]:
        fired = asyncio.Event()
        asyncio.get_running_loop().call_later(wait_s / 2, fired.set)
        spinner = asyncio.create_task(busy_poll()) if spin else None
        start = time.thread_time()
        await asyncio.sleep(wait_s)
        used = time.thread_time() - start
        if spinner is not None:
            spinner.cancel()
        return used, fired.is_set()

    return asyncio.run(wait())


def test_busy_poll_keeps_the_loop_awake_and_its_timers_running() -> None:
    idle, idle_fired = _cpu_seconds_while_waiting(spin=False, wait_s=0.4)
    busy, busy_fired = _cpu_seconds_while_waiting(spin=True, wait_s=0.4)
    assert idle_fired and busy_fired
    assert idle < 0.05  # a sleeping loop costs nothing
    assert busy > 0.1 and busy > 4 * idle  # a polling one spends the core (even when shared)


def test_busy_poll_hands_the_core_over_on_each_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    """A task the kernel wakes on the polling core (ksoftirqd) runs at the next pass, not at
    the next scheduler tick."""
    yields = 0

    def count() -> None:
        nonlocal yields
        yields += 1

    monkeypatch.setattr(os, "sched_yield", count)

    async def poll_a_while() -> None:
        spinner = asyncio.create_task(busy_poll())
        for _ in range(50):
            await asyncio.sleep(0)
        spinner.cancel()

    asyncio.run(poll_a_while())
    assert yields >= 40


KEEP_OFF_PROBE = """
import json, os, subprocess, sys, threading, time
from forceplan.service.runtime.rt import RealtimeOptions, prepare
stop = threading.Event()
worker = threading.Thread(target=stop.wait, daemon=True)
worker.start()
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
lines = prepare(RealtimeOptions.from_environ(os.environ), others=[child.pid])
got = {
    "lines": lines,
    "loop": sorted(os.sched_getaffinity(0)),
    "thread": sorted(os.sched_getaffinity(worker.native_id)),
    "child": sorted(os.sched_getaffinity(child.pid)),
}
child.kill()
print(json.dumps(got))
"""


def test_the_loop_s_cpus_are_left_to_the_loop() -> None:
    """With the loop pinned, this process's other threads and its writer process move to the
    other CPUs (with one CPU only, nothing is left to move them to: they stay)."""
    allowed = sorted(os.sched_getaffinity(0))
    loop_cpu = allowed[-1]
    out = subprocess.run(
        [sys.executable, "-c", KEEP_OFF_PROBE],
        env={**os.environ, "PYTHONPATH": str(REPO), "FORCEPLAN_RT_CPUS": str(loop_cpu)},
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    got = json.loads(out.stdout)
    assert got["loop"] == [loop_cpu]
    rest = [cpu for cpu in allowed if cpu != loop_cpu]
    if rest:
        assert got["thread"] == rest and got["child"] == rest
        assert any("off the loop's" in line for line in got["lines"]), got["lines"]
    else:
        assert got["thread"] == allowed and got["child"] == allowed
        assert any("no CPU left" in line for line in got["lines"]), got["lines"]
