"""The controller daemon: steps the cell on every robot cycle, on one event loop.

The robot is the clock: a step runs when every arm's state for the cycle has arrived, in the
links' arrival callback (`arrival_stepper`), which sends the targets from there; one asyncio
task does the rest of each cycle after the reply (recording, telemetry, transitions, progress,
the end of the task). The daemon owns the links, the recorder, signals and shutdown; operator
commands go through its `control` (`service.runtime.control.CellControl`), the control itself
is the core's `Cell` (service.core.cell).
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from forceplan.service.analysis.telemetry import CycleRecord, Recorder
from forceplan.service.config import ExperimentConfig, with_outer_rate
from forceplan.service.cooperative_config import OBJECT_STREAM, CooperativeTaskConfig
from forceplan.service.core.cell import Cell
from forceplan.service.core.cycle import ArmStep, StepRecord
from forceplan.service.core.robot import RobotState
from forceplan.service.core.supervisor import State
from forceplan.service.errors import UserError
from forceplan.service.runtime.arrival_stepper import ArrivalStepper
from forceplan.service.runtime.control import CellControl
from forceplan.service.runtime.force_sources import NetFtForce
from forceplan.service.runtime.links import (
    KernelStampedLink,
    LinkSettings,
    RobotLink,
    make_link,
    newest_arrival,
)
from forceplan.service.runtime.load_results import event_detail, write_tool_toml
from forceplan.service.runtime.lockstep_spin import LockstepSpin
from forceplan.service.runtime.progress import ProgressLines
from forceplan.service.runtime.rt import Collector, RealtimeOptions, busy_poll, prepare
from forceplan.service.runtime.task_files import TaskFiles, exit_line, task_meta

log = logging.getLogger("forceplan.daemon")

SHUTDOWN_GRACE_S = 10.0  # robot-time seconds allowed to retract on SIGTERM
PROGRESS_PERIOD_S = 0.5  # wall seconds between progress lines


@dataclass(frozen=True)
class DaemonOptions:
    out_dir: Path
    transport: str | None = None  # overrides [controller].transport
    port: int | None = None  # overrides the first arm's port (others follow: +1, +2, ...)
    exit_when_done: bool = False
    feedback_timeout_s: float | None = None  # overrides [safety].feedback_timeout
    progress_json: bool = False
    outer_rate_hz: float | None = None
    # Remote control and telemetry over zenoh (off when no endpoint and no config file).
    zenoh_connect: tuple[str, ...] = ()
    zenoh_config: Path | None = None
    state_decimation: int = 1
    realtime: RealtimeOptions | None = None  # None: from the environment (FORCEPLAN_RT_*)


StateListener = Callable[[str, StepRecord], None]  # (arm, what its step saw and decided)


@dataclass(slots=True)
class SteppedCycle:
    """One robot cycle stepped and answered, for the loop's bookkeeping after the reply."""

    steps: dict[str, ArmStep]
    objects: dict[str, StepRecord]  # a cooperative cell's held object, as of this step
    latency: float  # s, from the first arm's arrival to the last target's send
    received: float  # perf_counter() when the step began
    # per arm, perf_counter() at its feedback's arrival (CLOCK_MONOTONIC, the robot sim's clock)
    arrived: dict[str, float | None]
    kernel_arrived: dict[str, float | None]  # per arm, the kernel's stamp of it, same clock


ARRIVED_KEY = "arrived_mono_s"  # a cycle record's extra: when its feedback arrived (monotonic)
KERNEL_ARRIVED_KEY = "kernel_arrived_mono_s"  # and when it reached the socket (kernel's stamp)
ADMIT_AFTER = 3  # plausible robot feedbacks in a row before the daemon believes a session


class Daemon:
    """Runs the cell until stopped: links, the loop, the recording, signals and shutdown.
    Operator commands go through `control` (a `ControlApi`)."""

    def __init__(self, config: ExperimentConfig, options: DaemonOptions) -> None:
        config = with_overrides(config, options)
        self.options = options
        self.transport = options.transport or config.controller.transport
        self.links = make_links(config, self.transport, options.port)
        self._stamped = _kernel_stamped(self.links)
        self.forces = {
            arm: NetFtForce(source) for arm, source in config.controller.force_sources.items()
        }
        self.control = CellControl(
            config,
            self._operator_event,
            self._link_drops,
            lambda: self._task_files.status(self._recorder),
        )
        self.listeners: list[StateListener] = []
        self._stopping = asyncio.Event()
        self._shutting_down = False
        self._shutdown_robot_t: float | None = None
        self._ran_task = False
        self._recorder: Recorder | None = None
        self._collector = Collector(False, 0.0)  # until the loop's start-up is over
        self._spin = LockstepSpin("off")
        self._task_files = TaskFiles()
        self._robot_t = 0.0  # robot time of the newest step
        self._progress = ProgressLines()
        self.recording_path = options.out_dir / "run.mcap"

    @property
    def config(self) -> ExperimentConfig:
        return self.control.config

    @property
    def cell(self) -> Cell:
        return self.control.cell

    def _link_drops(self, arm: str) -> dict[str, int]:
        drops = self.links[arm].drops()
        if arm in self.forces:
            drops.update(self.forces[arm].drops())
        return drops

    def _operator_event(self, kind: str, detail: str) -> None:
        if self._recorder is not None:
            # The loop's robot time: a loaded task's fresh arms have not stepped yet.
            self._recorder.write_event(self._robot_t, "cell", kind, detail)

    def request_shutdown(self) -> None:
        self._stopping.set()

    # -- the loop ------------------------------------------------------------------------------

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self.request_shutdown)
        self.options.out_dir.mkdir(parents=True, exist_ok=True)
        recording: dict[str, Any] = {}
        try:
            for link in self.links.values():
                await link.open()
            for force in self.forces.values():
                await force.open()
            with Recorder(self.recording_path, meta=self._meta()) as recorder, self._remote(loop):
                self._recorder = recorder
                realtime = self.options.realtime or RealtimeOptions.from_environ(os.environ)
                writer = [] if recorder.writer_pid is None else [recorder.writer_pid]
                prepare(realtime, others=writer)  # GC frozen, RT if granted
                self._collector = Collector(realtime.freeze_gc, time.monotonic())
                self._spin = LockstepSpin("off" if realtime.busy_poll else realtime.lockstep_spin)
                spinner = asyncio.create_task(busy_poll()) if realtime.busy_poll else None
                self._announce_ready()
                try:
                    await self._loop(recorder)
                finally:
                    if spinner is not None:
                        spinner.cancel()
                    self._collector.close()
                    self._spin.log_summary()
                    recording = self._task_files.status(recorder)
                    self._recorder = None
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            self._recorder = None
            for line in exit_lines(self.cell, self.control.cycles, self._link_drops, recording):
                log.info("%s", line)
            for link in self.links.values():
                await link.close()
            for force in self.forces.values():
                force.close()
            if self._progress.dropped:
                log.warning("%d progress lines dropped: stdout not read", self._progress.dropped)
        faulted = any(arm.state is State.FAULT for arm in self.cell.arms.values())
        return 1 if faulted else 0

    def _meta(self) -> dict[str, Any]:
        return task_meta(self.config, self.transport)

    @contextmanager
    def _remote(self, loop: asyncio.AbstractEventLoop) -> Iterator[None]:
        """Serve the ControlApi and publish state over zenoh, when configured."""
        if not self.options.zenoh_connect and self.options.zenoh_config is None:
            yield
            return
        from forceplan.adapters.zenoh.config import SessionSettings, open_session
        from forceplan.service.remote.remote import serve_control

        settings = SessionSettings(
            connect=self.options.zenoh_connect, config_path=self.options.zenoh_config
        )
        with open_session(settings) as session:
            remote = serve_control(
                self.control,
                loop,
                session,
                self.config.cell.name,
                tuple(self.cell.arms),
                decimation=self.options.state_decimation,
                objects=self._object_streams(),
            )
            self.listeners.append(remote.on_step)
            try:
                yield
            finally:
                self.listeners.remove(remote.on_step)
                remote.close()

    def _object_streams(self) -> tuple[str, ...]:
        """A cooperative cell also publishes the held object's state, as one more stream."""
        return (OBJECT_STREAM,) if isinstance(self.config.task, CooperativeTaskConfig) else ()

    def _announce_ready(self) -> None:
        where = ", ".join(f"{arm} on {link.name}" for arm, link in self.links.items())
        print(f"forceplan daemon: {self.config.experiment} ({where})", flush=True)
        print("READY", flush=True)

    async def _loop(self, recorder: Recorder) -> None:
        timeout = self.config.safety.feedback_timeout
        last_progress = 0.0
        have_feedback = False
        stepper = ArrivalStepper(self.links, self._step)
        stepper.start()
        try:
            while True:
                if self._stopping.is_set() and not self._shutting_down:
                    self._begin_shutdown()
                    if not have_feedback:
                        return
                self._collector.after_cycle(self.cell.resting, time.monotonic())
                # Polls only for a lockstep robot, and only when asked for; a cycle the links'
                # callbacks stepped already needs no wait.
                if self._spin.spin_s > 0.0 and not stepper.pending:
                    await self._spin.until_arrival(lambda: newest_arrival(self.links.values()))
                cycles = await stepper.next(timeout if have_feedback else 0.25)
                self._record_link_events(recorder)
                if not cycles:
                    silent = stepper.take_silent()
                    if have_feedback:
                        self.cell.feedback_lost(silent)
                        have_feedback = False
                        self._record_transitions(recorder)
                    if self._shutting_down or self._task_over():
                        return
                    continue
                have_feedback = True
                for cycle in cycles:
                    self._record_cycle(recorder, cycle)
                steps, received = cycles[-1].steps, cycles[-1].received
                if self.options.progress_json and received - last_progress > PROGRESS_PERIOD_S:
                    last_progress = received
                    self._progress.write(progress_line(steps, self.cell, self.config.task.duration))
                if self._finished(steps):
                    return
        finally:
            stepper.stop()

    def _step(self, states: dict[str, RobotState]) -> SteppedCycle:
        """One robot cycle: the step and its targets onto the wire (the reply's whole path)."""
        received = time.perf_counter()
        if self._recorder is not None:  # stamped before the step, as the loop always did
            self._record_link_events(self._recorder)
        self.control.cycles += 1
        for name, force in self.forces.items():
            states[name] = force.apply(states[name])
        steps = self.cell.step(states)
        self._robot_t = max(step.record.t for step in steps.values())
        for name, step in steps.items():
            self.links[name].send(step.target)
        arrived = {name: link.arrival_time() for name, link in self.links.items()}
        arrivals = [a for a in arrived.values() if a]
        latency = time.perf_counter() - min(arrivals, default=received)
        self._spin.saw(max(arrivals, default=received))
        kernel = {name: link.kernel_arrival_time() for name, link in self._stamped.items()}
        objects = self.cell.object_records()
        return SteppedCycle(steps, objects, latency, received, arrived, kernel)

    def _record_cycle(self, recorder: Recorder, cycle: SteppedCycle) -> None:
        records = {name: step.record for name, step in cycle.steps.items()}
        for name, record in (records | cycle.objects).items():
            arrived = (cycle.arrived.get(name), cycle.kernel_arrived.get(name))  # object: None
            recorder.write_cycle(_record(name, record, cycle.latency, *arrived))
            for listener in self.listeners:
                listener(name, record)
        self._record_transitions(recorder)
        self._record_loads(recorder)  # load identification (branch loadid): event and file

    def _record_transitions(self, recorder: Recorder) -> None:
        arms = self.cell.arms.values()
        transitions = [tr for arm in arms for tr in arm.supervisor.take_transitions()]
        self._task_files.record(recorder, transitions, self._meta)
        self._ran_task = self._ran_task or any(tr.target is State.APPROACH for tr in transitions)

    def _record_loads(self, recorder: Recorder) -> None:
        for result in self.control.take_load_results():
            recorder.write_event(result.t, result.arm, "load_identified", event_detail(result))
            write_tool_toml(self.options.out_dir, result, self.config.cell.tool)

    def _record_link_events(self, recorder: Recorder) -> None:
        for name, link in self.links.items():
            t = self.cell.arms[name].last_t
            for event in link.take_events():
                log.info("%s: link %s: %s", name, event.kind, event.detail)
                recorder.write_event(t, name, f"link:{event.kind}", event.detail)

    def _begin_shutdown(self) -> None:
        log.info("shutdown requested: retracting any arm in contact, then holding")
        self._shutting_down = True
        self.cell.request_stop()

    def _finished(self, steps: dict[str, ArmStep]) -> bool:
        resting = self.cell.resting
        if self._shutting_down:
            if resting:
                return True
            robot_time = max(step.record.t for step in steps.values())
            if self._shutdown_robot_t is None:
                self._shutdown_robot_t = robot_time
            return robot_time - self._shutdown_robot_t > SHUTDOWN_GRACE_S
        return self._task_over()

    def _task_over(self) -> bool:
        """With `--exit-when-done`, a task that ran and ended (done or faulted, nothing owed) is
        over, whether the robot still speaks or went silent: nobody is left to start another."""
        return self.options.exit_when_done and self._ran_task and self.cell.resting


def progress_line(steps: dict[str, ArmStep], cell: Cell, duration: float) -> str:
    """`--progress-json`'s line: per arm robot time, state, task time and normal force."""
    arms = {
        name: {
            "t": round(step.record.t, 3),
            "state": str(step.record.state),
            "task_t": round(cell.arms[name].task_time, 3),
            "force": round(float(step.record.f[2]), 3),
        }
        for name, step in steps.items()
    }
    return json.dumps({"progress": arms, "duration": duration})


def with_overrides(config: ExperimentConfig, options: DaemonOptions) -> ExperimentConfig:
    """The experiment file with the command line's `--rate` and `--feedback-timeout`."""
    if options.outer_rate_hz is not None:
        # Checked as the file's own value: it divides the robot's rate; the task's speeds pass.
        config = with_outer_rate(config, options.outer_rate_hz)
    if options.feedback_timeout_s is not None:
        safety = config.safety.model_copy(update={"feedback_timeout": options.feedback_timeout_s})
        config = config.model_copy(update={"safety": safety})
    return config


def exit_lines(
    cell: Cell, cycles: int, drops: Callable[[str], dict[str, int]], recording: dict[str, Any]
) -> list[str]:
    """The exit lines: per arm what its link dropped and the cell counted; the recording's
    records that could not be handed to its writer (dropped and counted, never waited for)."""
    lines = [
        f"{name}: {cycles} cycles; dropped {drops(name) or 'nothing'}; "
        f"counted {dict(arm.counters) or 'nothing'}"
        for name, arm in cell.arms.items()
    ]
    return [*lines, exit_line(recording)] if recording else lines


def make_links(config: ExperimentConfig, transport: str, port: int | None) -> dict[str, RobotLink]:
    """One link per arm; `port` overrides the first arm's (the others follow: +1, +2, ...)."""
    links: dict[str, RobotLink] = {}
    for index, arm in enumerate(config.cell.arms):
        settings = LinkSettings(
            cell=config.cell.name,
            arm=arm.name,
            host=config.controller.host,
            port=arm.egm_port if port is None else port + index,
            zenoh_endpoints=config.controller.zenoh_endpoints,
            j23_coupled=arm.j23_coupled,
            robot=arm.robot,
            admit_after=ADMIT_AFTER,
            command_mode=config.controller.command_mode,
        )
        links[arm.name] = make_link(transport, settings)
    return links


def _kernel_stamped(links: dict[str, RobotLink]) -> dict[str, KernelStampedLink]:
    """The links that know when a state reached the socket (EGM)."""
    return {name: link for name, link in links.items() if isinstance(link, KernelStampedLink)}


def _record(
    arm: str, out: StepRecord, latency: float, arrived: float | None, kernel: float | None
) -> CycleRecord:
    """An arm's record also holds ``arrived_mono_s``, the monotonic time its feedback reached
    the loop, and where the OS stamps it ``kernel_arrived_mono_s``, when it reached the
    socket: to put the cycle beside the robot's own clock (the sim's reply statistics)."""
    extra = out.extra
    if arrived is not None:
        extra = {**extra, ARRIVED_KEY: arrived}
        if kernel is not None:
            extra[KERNEL_ARRIVED_KEY] = kernel
    return CycleRecord(
        t=out.t,
        arm=arm,
        state=str(out.state),
        q=out.q.tolist(),
        q_d=out.q_d.tolist(),
        x=out.x.tolist(),
        x_0=out.x_0.tolist(),
        x_d=out.x_d.tolist(),
        f=out.f.tolist(),
        f_d=out.f_d.tolist(),
        e_f=out.e_f.tolist(),
        x_f=out.x_f.tolist(),
        outer=out.outer,
        latency_s=latency,
        extra=extra,
    )


def run_daemon(config: ExperimentConfig, options: DaemonOptions) -> int:
    """Run the daemon on uvloop when it is installed. The FORCEPLAN_RT_* settings are read
    first: a bad one stops it before any port or file is opened."""
    try:
        realtime = RealtimeOptions.from_environ(os.environ)
    except ValueError as exc:
        hint = "the FORCEPLAN_RT_* settings are described in deploy/forceplan@.service"
        raise UserError(str(exc), hint) from None
    daemon = Daemon(config, replace(options, realtime=realtime))
    try:
        import uvloop

        return int(uvloop.run(daemon.run()))
    except ImportError:
        return asyncio.run(daemon.run())
