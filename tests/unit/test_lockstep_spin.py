"""Polling between a lockstep sim's cycles: only for a fast robot, and (auto) only while no
other task waits for a CPU."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest

from forceplan.service.runtime.lockstep_spin import LockstepSpin, SpinChooser, cpu_stall_seconds
from forceplan.service.runtime.rt import RealtimeOptions


def test_lockstep_spin_only_for_a_robot_faster_than_any_real_one() -> None:
    spin = LockstepSpin("on")
    spin.saw(10.000)
    assert spin.spin_s == 0.0  # one arrival: no pace yet
    spin.saw(10.004)
    assert spin.spin_s == 0.0  # a 4 ms robot: sleep as usual
    spin.saw(10.0045)
    assert spin.spin_s == pytest.approx(0.001)  # two gaps of 0.5 ms
    spin.saw(10.0060)
    assert spin.spin_s == pytest.approx(0.002)  # 1.5 ms gap: capped at 2 ms
    off = LockstepSpin("off")
    off.saw(1.0)
    off.saw(1.0005)
    assert off.spin_s == 0.0
    assert off.summary() is None
    assert spin.summary() == "lockstep: polled between 2 of 4 cycles (on)"


def test_the_mode_comes_from_the_environment_and_a_bad_one_is_named() -> None:
    def mode(text: str) -> str:
        return RealtimeOptions.from_environ({"FORCEPLAN_RT_LOCKSTEP_SPIN": text}).lockstep_spin

    assert RealtimeOptions.from_environ({}).lockstep_spin == "auto"
    assert (mode("1"), mode("0"), mode("auto"), mode(" On ")) == ("on", "off", "auto", "on")
    with pytest.raises(ValueError, match="FORCEPLAN_RT_LOCKSTEP_SPIN must be auto, 0 or 1"):
        mode("sometimes")


def test_lockstep_spin_returns_on_an_arrival_or_after_its_time() -> None:
    async def main() -> tuple[bool, bool, float]:
        spin = LockstepSpin("on")
        spin.saw(1.0)
        spin.saw(1.001)
        spin.spin_s = 5.0  # long enough that only the arrival can end it, however busy
        newest = [1.001]
        loop = asyncio.get_running_loop()
        loop.call_soon(lambda: newest.__setitem__(0, 1.0015))  # an arrival, one pass later
        woken = await spin.until_arrival(lambda: newest[0])
        spin.saw(newest[0])  # 0.5 ms gap: spin up to 1 ms, and nothing arrives
        start = time.perf_counter()
        arrived = await spin.until_arrival(lambda: newest[0])
        return woken, arrived, time.perf_counter() - start

    woken, arrived, gave_up = asyncio.run(main())
    assert woken and not arrived
    assert 0.0009 < gave_up < 0.5  # polled its 1 ms, then returned (generous on a busy machine)


class Machine:
    """A lockstep robot and the kernel's CPU pressure: cycles of `cycle_s`, during which other
    tasks wait for a CPU `pressure` (polling) or `idle_pressure` (sleeping) of the time."""

    def __init__(self, pressure: float, idle_pressure: float = 0.01) -> None:
        self.pressure, self.idle_pressure = pressure, idle_pressure
        self.t, self.stalled = 100.0, 0.0
        self.chooser = SpinChooser(lambda: self.stalled, window=10)
        self.modes: list[bool] = []  # the mode of each cycle

    def run(self, cycles: int, cycle_s: float = 0.001) -> None:
        for _ in range(cycles):
            self.modes.append(self.chooser.spin)
            self.t += cycle_s
            self.stalled += cycle_s * (self.pressure if self.chooser.spin else self.idle_pressure)
            self.chooser.saw(self.t)


def test_auto_polls_while_nothing_waits_for_a_cpu() -> None:
    quiet = Machine(pressure=0.04)
    quiet.run(1 + 10)  # the first window sleeps and measures
    assert quiet.chooser.spin
    quiet.run(500)
    assert all(quiet.modes[11:]) and quiet.chooser.tries == 1


def test_auto_backs_off_when_polling_makes_others_wait() -> None:
    loaded = Machine(pressure=0.9)  # a test run beside us: polling takes its core
    loaded.run(1 + 10)
    assert loaded.chooser.spin  # tried, since sleeping left the CPUs free
    loaded.run(10)
    assert not loaded.chooser.spin  # one window of polling showed the pressure
    loaded.run(10 * 140)
    # tried again after 2, 4, 8, ... 64 windows of sleep: few polling windows in all
    assert loaded.chooser.tries == 7
    assert sum(loaded.modes) == 7 * 10


def test_auto_stays_asleep_on_a_busy_machine_and_never_polls_without_psi() -> None:
    busy = Machine(pressure=0.9, idle_pressure=0.3)
    busy.run(500)
    assert not any(busy.modes)
    spin = LockstepSpin("auto", busy.chooser)
    spin.saw(1.0)
    assert spin.summary() is None  # not a lockstep run: nothing to say
    spin.saw(1.0005)
    assert spin.summary() == (
        "lockstep: polled between 0 of 2 cycles (auto, 0 tries; CPU pressure n/a polling, "
        "30% sleeping)"
    )
    reads: list[float] = []
    blind = SpinChooser(lambda: reads.append(1.0), window=10)  # a kernel without PSI
    assert not reads  # nothing read before the loop's first cycle (nor for "off" and "on")
    for i in range(100):
        blind.saw(1.0 + i * 0.001)
    assert not blind.available and not blind.spin
    assert len(reads) == 1  # asked once, then never again


def test_cpu_stall_seconds_reads_linux_psi(tmp_path: Path) -> None:
    psi = tmp_path / "cpu"
    psi.write_text(
        "some avg10=1.93 avg60=10.12 avg300=9.22 total=14962405395\n"
        "full avg10=0.00 avg60=0.00 avg300=0.00 total=0\n"
    )
    assert cpu_stall_seconds(psi) == pytest.approx(14962.405395)
    psi.write_text("garbage\n")
    assert cpu_stall_seconds(psi) is None
    assert cpu_stall_seconds(tmp_path / "absent") is None


def test_auto_spins_only_in_its_polling_windows() -> None:
    stalled = [0.0]
    spin = LockstepSpin("auto", SpinChooser(lambda: stalled[0], window=2))
    t = 1.0
    polled = []
    for _ in range(1 + 2 + 4):
        t += 0.0005
        spin.saw(t)
        polled.append(spin.spin_s > 0.0)
    assert polled == [False, False, True, True, True, True, True]
    stalled[0] += 0.01  # others waited 10 ms in a 1 ms window
    for _ in range(2):
        t += 0.0005
        spin.saw(t)
        polled.append(spin.spin_s > 0.0)
    assert polled[-2:] == [True, False]
    # pressure: polling 10 ms stalled in 3 ms measured, sleeping none in 1 ms
    assert spin.summary() == (
        "lockstep: polled between 6 of 9 cycles (auto, 1 tries; CPU pressure 333% polling, "
        "0% sleeping)"
    )
