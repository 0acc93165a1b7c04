"""The controller daemon: one asyncio task that steps the cell on every robot cycle.

The robot is the clock: a step runs when every arm's feedback for the cycle has arrived.
The daemon owns the links, the recorder and the remote-control surface (`ControlApi`).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forceplan.adapters.egm.messages import RobotFeedback
from forceplan.service.analysis.telemetry import CycleRecord, Recorder
from forceplan.service.config import ControllerConfig, ExperimentConfig, parse_experiment
from forceplan.service.core.cycle import ArmController, StepOutput
from forceplan.service.core.supervisor import IN_CONTACT, State
from forceplan.service.remote.control_api import CommandRejected
from forceplan.service.runtime.links import LinkSettings, RobotLink, make_link

log = logging.getLogger("forceplan.daemon")

SHUTDOWN_GRACE_S = 10.0  # robot-time seconds allowed to retract on SIGTERM
PROGRESS_PERIOD_S = 0.5  # wall seconds between progress lines


@dataclass(frozen=True)
class DaemonOptions:
    out_dir: Path
    transport: str | None = None  # overrides [controller].transport
    port: int | None = None  # overrides the first arm's port (others follow: +1, +2, ...)
    exit_when_done: bool = False
    progress_json: bool = False
    outer_rate_hz: float | None = None
    # Remote control and telemetry over zenoh (off when no endpoint and no config file).
    zenoh_connect: tuple[str, ...] = ()
    zenoh_config: Path | None = None
    state_decimation: int = 1


StateListener = Callable[[str, StepOutput, ArmController], None]


class Daemon:
    """Runs the cell until stopped; implements `service.control_api.ControlApi`."""

    def __init__(self, config: ExperimentConfig, options: DaemonOptions) -> None:
        if options.outer_rate_hz is not None:
            # Validated like the file's own value: the rate must divide the robot's.
            controller = ControllerConfig.model_validate(
                {**config.controller.model_dump(), "outer_rate_hz": options.outer_rate_hz}
            )
            config = config.model_copy(update={"controller": controller})
        self.config = config
        self.options = options
        self.controllers = {arm.name: ArmController(config, arm.name) for arm in config.cell.arms}
        self.links: dict[str, RobotLink] = {}
        transport = options.transport or config.controller.transport
        for index, arm in enumerate(config.cell.arms):
            port = arm.egm_port if options.port is None else options.port + index
            settings = LinkSettings(
                cell=config.cell.name,
                arm=arm.name,
                host=config.controller.host,
                port=port,
                zenoh_endpoints=config.controller.zenoh_endpoints,
                j23_coupled=arm.j23_coupled,
            )
            self.links[arm.name] = make_link(transport, settings)
        self.transport = transport
        self.listeners: list[StateListener] = []
        self._stopping = asyncio.Event()
        self._shutting_down = False
        self._shutdown_robot_t: float | None = None
        self._ran_task = False
        self.cycles = 0
        self.recording_path = options.out_dir / "run.mcap"

    # -- ControlApi ----------------------------------------------------------------------------

    def status(self) -> dict[str, Any]:
        return {
            "experiment": self.config.experiment,
            "cell": self.config.cell.name,
            "task": self.config.task.name,
            "cycles": self.cycles,
            "arms": {
                name: {
                    "state": str(c.supervisor.state),
                    "fault": c.supervisor.fault_reason,
                    "paused": c.paused,
                    "normal_force": c.normal_force,
                    "counters": dict(c.counters),
                    "drops": self.links[name].drops(),
                }
                for name, c in self.controllers.items()
            },
        }

    def start_task(self) -> None:
        for name, c in self.controllers.items():
            if c.supervisor.state is State.FAULT:
                raise CommandRejected(
                    f"{name} is faulted ({c.supervisor.fault_reason}); stop to acknowledge first"
                )
            if c.supervisor.state not in (State.IDLE, State.DONE):
                raise CommandRejected(f"{name} is busy ({c.supervisor.state})")
        for c in self.controllers.values():
            c.request_start()

    def stop(self) -> None:
        for c in self.controllers.values():
            if c.supervisor.state is State.FAULT:
                c.supervisor.go(State.DONE, "fault acknowledged by stop", c.last_t)
            else:
                c.request_stop()

    def pause(self) -> None:
        self._require_any(IN_CONTACT, "pause")
        for c in self.controllers.values():
            c.set_paused(True)

    def resume(self) -> None:
        if not any(c.paused for c in self.controllers.values()):
            raise CommandRejected("not paused")
        for c in self.controllers.values():
            c.set_paused(False)

    def tare(self) -> None:
        for name, c in self.controllers.items():
            if c.supervisor.state in IN_CONTACT or c.supervisor.state is State.RETRACT:
                raise CommandRejected(
                    f"{name} may be in contact ({c.supervisor.state}): not taring"
                )
        for c in self.controllers.values():
            c.request_tare()

    def set_force(self, newtons: float) -> None:
        limit = self.config.safety.max_force
        if not math.isfinite(newtons) or newtons < 0.0:
            raise CommandRejected(f"force setpoint must be a finite value >= 0 N, got {newtons}")
        if newtons > limit:
            raise CommandRejected(f"force setpoint {newtons:g} N is above the {limit:g} N limit")
        for c in self.controllers.values():
            c.forces.override = newtons

    def load_task(self, toml_text: str) -> None:
        for name, c in self.controllers.items():
            if c.supervisor.state not in (State.IDLE, State.DONE):
                raise CommandRejected(f"{name} is {c.supervisor.state}: load a task when idle")
        try:
            config = parse_experiment(toml_text, self.config.source)
        except ValueError as exc:
            raise CommandRejected(str(exc)) from exc
        if config.cell != self.config.cell:
            raise CommandRejected("the new task is for another cell ([cell] differs)")
        # Fresh controllers take the new task, gains and limits; they hold where the robot is.
        self.controllers = {arm.name: ArmController(config, arm.name) for arm in config.cell.arms}
        self.config = config

    def _require_any(self, states: frozenset[State], what: str) -> None:
        if not any(c.supervisor.state in states for c in self.controllers.values()):
            raise CommandRejected(f"nothing to {what}: no arm is in a task")

    # -- the loop ------------------------------------------------------------------------------

    def request_shutdown(self) -> None:
        self._stopping.set()

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self.request_shutdown)
        self.options.out_dir.mkdir(parents=True, exist_ok=True)
        meta = {
            "experiment": self.config.experiment,
            "outer_rate_hz": self.config.controller.outer_rate_hz,
            "transport": self.transport,
            "arms": list(self.controllers),
            "config_text": self.config.text,
            "config_path": str(self.config.source),
            "surface_normal": list(self.config.cell.surface.normal)
            if self.config.cell.surface
            else None,
        }
        try:
            for link in self.links.values():
                await link.open()
            with Recorder(self.recording_path, meta=meta) as recorder, self._remote(loop):
                self._announce_ready()
                await self._loop(recorder)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            for name, link in self.links.items():
                counters = self.controllers[name].counters
                log.info(
                    "%s: %d cycles; dropped %s; counted %s",
                    name,
                    self.cycles,
                    link.drops() or "nothing",
                    counters or "nothing",
                )
                await link.close()
        faulted = any(c.supervisor.state is State.FAULT for c in self.controllers.values())
        return 1 if faulted else 0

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
                self,
                loop,
                session,
                self.config.cell.name,
                tuple(self.controllers),
                decimation=self.options.state_decimation,
            )
            self.listeners.append(remote.on_step)
            try:
                yield
            finally:
                self.listeners.remove(remote.on_step)
                remote.close()

    def _announce_ready(self) -> None:
        where = ", ".join(f"{arm} on {link.name}" for arm, link in self.links.items())
        print(f"forceplan daemon: {self.config.experiment} ({where})", flush=True)
        print("READY", flush=True)

    async def _loop(self, recorder: Recorder) -> None:
        timeout = self.config.safety.feedback_timeout
        last_progress = 0.0
        have_feedback = False
        while True:
            if self._stopping.is_set() and not self._shutting_down:
                self._begin_shutdown()
                if not have_feedback:
                    return
            feedbacks = await self._next_feedbacks(timeout if have_feedback else 0.25)
            received = time.perf_counter()
            arrivals = [a for a in (link.arrival_time() for link in self.links.values()) if a]
            first_arrival = min(arrivals, default=received)
            if any(fb is None for fb in feedbacks):
                if have_feedback:
                    self._feedback_lost(recorder)
                if self._shutting_down:
                    return
                continue
            have_feedback = True
            self.cycles += 1
            outputs: dict[str, StepOutput] = {}
            for (name, link), feedback in zip(self.links.items(), feedbacks, strict=True):
                assert feedback is not None
                controller = self.controllers[name]
                out = controller.step(feedback)
                outputs[name] = out
                if self.config.controller.command_mode == "pose":
                    link.send_pose_target(out.position, out.quaternion, out.cartesian_speeds)
                else:
                    link.send_joint_target(out.joints, out.joint_speeds)
            latency = time.perf_counter() - first_arrival
            for name, out in outputs.items():
                controller = self.controllers[name]
                recorder.write_cycle(_record(name, out, latency))
                for tr in controller.supervisor.take_transitions():
                    recorder.write_event(tr.t, tr.arm, f"{tr.source}->{tr.target}", tr.reason)
                    self._ran_task = self._ran_task or tr.target is State.APPROACH
                for listener in self.listeners:
                    listener(name, out, controller)
            if self.options.progress_json and received - last_progress > PROGRESS_PERIOD_S:
                last_progress = received
                self._print_progress(outputs)
            if self._finished(outputs):
                return

    async def _next_feedbacks(self, timeout: float) -> list[RobotFeedback | None]:
        """Every arm's next feedback (a cell steps when all have arrived, or on timeout)."""
        links = list(self.links.values())
        if len(links) == 1:  # the common case, without a task per arm per cycle
            return [await links[0].next_feedback(timeout)]
        return list(await asyncio.gather(*(link.next_feedback(timeout) for link in links)))

    def _begin_shutdown(self) -> None:
        log.info("shutdown requested: retracting any arm in contact, then holding")
        self._shutting_down = True
        for c in self.controllers.values():
            c.request_stop()

    def _finished(self, outputs: dict[str, StepOutput]) -> bool:
        resting = all(
            c.supervisor.state in (State.IDLE, State.DONE, State.FAULT)
            for c in self.controllers.values()
        )
        if self._shutting_down:
            if resting:
                return True
            robot_time = max(out.t for out in outputs.values())
            if self._shutdown_robot_t is None:
                self._shutdown_robot_t = robot_time
            return robot_time - self._shutdown_robot_t > SHUTDOWN_GRACE_S
        return self.options.exit_when_done and self._ran_task and resting

    def _feedback_lost(self, recorder: Recorder) -> None:
        for name, c in self.controllers.items():
            if c.supervisor.state is not State.FAULT:
                c.supervisor.go(State.FAULT, "robot feedback lost (watchdog)", c.last_t)
                for tr in c.supervisor.take_transitions():
                    recorder.write_event(tr.t, name, f"{tr.source}->{tr.target}", tr.reason)

    def _print_progress(self, outputs: dict[str, StepOutput]) -> None:
        arms = {
            name: {
                "t": round(out.t, 3),
                "state": str(out.state),
                "task_t": round(self.controllers[name].task_time, 3),
                "force": round(float(out.f[2]), 3),
            }
            for name, out in outputs.items()
        }
        line = {"progress": arms, "duration": self.config.task.duration}
        sys.stdout.write(json.dumps(line) + "\n")
        sys.stdout.flush()


def _record(arm: str, out: StepOutput, latency: float) -> CycleRecord:
    return CycleRecord(
        t=out.t,
        arm=arm,
        state=str(out.state),
        q=out.q.tolist(),
        q_d=out.joints.tolist(),
        x=out.x.tolist(),
        x_0=out.x_0.tolist(),
        x_d=out.x_d.tolist(),
        f=out.f.tolist(),
        f_d=out.f_d.tolist(),
        e_f=out.e_f.tolist(),
        x_f=out.x_f.tolist(),
        outer=out.outer,
        latency_s=latency,
        extra=out.extra,
    )


def run_daemon(config: ExperimentConfig, options: DaemonOptions) -> int:
    """Run the daemon on uvloop when it is installed."""
    daemon = Daemon(config, options)
    try:
        import uvloop

        return int(uvloop.run(daemon.run()))
    except ImportError:
        return asyncio.run(daemon.run())
