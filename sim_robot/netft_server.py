"""The sim's ATI Net F/T boxes: each arm's F/T sensor served over RDT on its own UDP port.

`[sim.netft.<arm>]` (sim_robot/netft_config.py) enables a box. The runner calls
:meth:`NetFtServer.after_cycle` once per robot cycle, after the physics and before the EGM
feedback; the box then takes its samples for the cycle (sample k at k / rate_hz simulated s,
so rate × 4 ms per cycle, in lockstep and in real time alike), answers the requests that came
in (start, stop, bias, sample_count: adapters/netft/box.py) and sends the records to the
source address of the start request.

A sample is the `[sim.ft]` sensor model: the contact wrench through the sensor's low-pass and
delay at that physics step (`FtSensor.take_steps`), plus the tool's weight at the cycle's
pose, the sensor's bias and fresh white noise (its own random stream, so the EGM reading's
noise is unchanged). Datagram loss and the configured faults are applied on the way out.
The physics advances one cycle at a time, so a cycle's records leave together right after it
(a real box spaces them 1 ms apart): on the client their arrival times bunch every 4 ms.
"""

from __future__ import annotations

import socket
from collections import Counter, deque

import numpy as np
from numpy.typing import NDArray

from forceplan.adapters.cellfile import ConfigError
from forceplan.adapters.netft import Calibration, RdtBox
from forceplan.sim_robot.arm import Arm
from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.config import SimConfig
from forceplan.sim_robot.netft_config import NetFtArmConfig

F64 = NDArray[np.float64]
_MAX_REQUESTS = 64  # per box per cycle: a flood cannot starve the physics
_TRUTH = 65536  # samples of truth kept per box (tests compare the stream with it)


class ArmBox:
    """One arm's box: socket, RDT state, sensor model, faults."""

    def __init__(self, arm: Arm, index: int, cfg: NetFtArmConfig, sim: SimConfig, seed: int):
        self.name = arm.name
        self.arm = arm
        self.cfg = cfg
        self.rate = cfg.rate_hz
        self.physics_hz = sim.physics_hz
        self.box = RdtBox(
            Calibration(cfg.counts_per_force, cfg.counts_per_torque),
            records_per_packet=cfg.records_per_packet,
        )
        self._bias = np.array(sim.ft.bias, dtype=np.float64)
        self._std = np.array([sim.ft.noise_force_std] * 3 + [sim.ft.noise_torque_std] * 3)
        self._rng = np.random.default_rng([seed, index, 0x4E4654])  # "NFT": its own stream
        self.k = 0  # samples taken; sample k is at k / rate simulated s
        self._held: deque[tuple[float, bytes, tuple[str, int]]] = deque()
        self.truth: deque[tuple[int, F64]] = deque(maxlen=_TRUTH)
        """(ft_sequence, the SI value the box encoded before rounding), oldest first."""
        self.drops: Counter[str] = Counter()
        self.sent = 0
        arm.sensor.keep_steps = True
        arm.sensor.take_steps()  # from now on every step's output is kept
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((cfg.host, cfg.port))
            self.sock.setblocking(False)
        except OSError:
            self.sock.close()
            raise

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def after_cycle(self, t: float, steps_done: int) -> None:
        """Take the cycle's samples (simulated time now `t`, `steps_done` physics steps)."""
        self._requests()
        rows = self.arm.sensor.take_steps()
        first = steps_done - len(rows)  # physics steps before the first row
        # samples k with floor(k · physics_hz / rate) <= steps_done are due
        last = ((steps_done + 1) * self.rate - 1) // self.physics_hz
        if last > self.k and len(rows):
            ks = np.arange(self.k + 1, last + 1)
            self.k = last
            idx = np.minimum(
                np.maximum(ks * self.physics_hz // self.rate - first - 1, 0), len(rows) - 1
            )
            noise = self._rng.standard_normal((len(ks), 6)) * self._std
            readings = rows[idx] + (self.arm.tool_weight() + self._bias) + noise
            self._samples((ks / self.rate).tolist(), readings)
        self._release(t)

    def _samples(self, times: list[float], readings: F64) -> None:
        faults = self.cfg.faults
        status = [0] * len(times)
        frozen = [False] * len(times)
        delay = [0.0] * len(times)
        stop = [False] * len(times)
        for i, tk in enumerate(times):
            for f in faults:
                if f.active(tk):
                    status[i] |= f.status if f.kind == "status" else 0
                    frozen[i] = frozen[i] or f.kind == "freeze"
                    stop[i] = stop[i] or f.kind == "stop"
                    delay[i] = max(delay[i], f.delay_s if f.kind == "delay" else 0.0)
        samples, out = self.box.sample_block(readings, status, frozen)
        self.truth.extend((s.record.ft_sequence, s.wrench) for s in samples)
        # datagrams go out with their newest record: match them to it by rdt_sequence
        when = {s.record.rdt_sequence: i for i, s in enumerate(samples) if s.record.rdt_sequence}
        for data, addr in out:
            i = when[int.from_bytes(data[-36:-32], "big")]
            if stop[i]:
                self.drops["fault_stop"] += 1
            elif self.cfg.loss and self._rng.random() < self.cfg.loss:
                self.drops["loss"] += 1
            else:
                self._held.append((times[i] + delay[i], data, (str(addr[0]), int(addr[1]))))

    def _release(self, t: float) -> None:
        """Send what is due, oldest first (a late datagram holds back the ones after it)."""
        eps = 0.25 / self.rate
        while self._held and self._held[0][0] <= t + eps:
            _, data, addr = self._held.popleft()
            try:
                self.sock.sendto(data, addr)
                self.sent += 1
            except OSError:  # e.g. ICMP port unreachable from a client gone: keep going
                self.drops["send_error"] += 1

    def _requests(self) -> None:
        for _ in range(_MAX_REQUESTS):
            try:
                data, addr = self.sock.recvfrom(64)
            except BlockingIOError:
                return
            except OSError:
                self.drops["recv_error"] += 1
                continue
            self.box.receive_request(data, addr)

    def close(self) -> None:
        self.sock.close()


class NetFtServer:
    """Every enabled box of the cell; :meth:`after_cycle` is the runner's per-cycle hook."""

    def __init__(self, cell: Cell, seed: int | None = None) -> None:
        sim = cell.cfg.sim
        names = [a.name for a in cell.arms]
        unknown = sorted(set(sim.netft) - set(names))
        if unknown:
            raise ConfigError(f"sim.netft: no arm named {unknown} (arms: {names})")
        self.cell = cell
        self.boxes: list[ArmBox] = []
        try:
            for i, arm in enumerate(cell.arms):
                cfg = sim.netft.get(arm.name)
                if cfg is None or not cfg.enabled:
                    continue
                if cfg.rate_hz > sim.physics_hz:
                    raise ConfigError(
                        f"sim.netft.{arm.name}.rate_hz: {cfg.rate_hz} Hz is above the"
                        f" physics rate {sim.physics_hz} Hz"
                    )
                self.boxes.append(ArmBox(arm, i, cfg, sim, sim.seed if seed is None else seed))
        except (OSError, ConfigError):
            self.close()
            raise

    def after_cycle(self) -> None:
        cell = self.cell
        for b in self.boxes:
            b.after_cycle(cell.t, cell.cycle * cell.steps)

    def box(self, arm: str) -> ArmBox:
        for b in self.boxes:
            if b.name == arm:
                return b
        raise KeyError(arm)

    def describe(self) -> list[str]:
        return [
            f"arm {b.name}: Net F/T box (RDT) udp://{b.address[0]}:{b.address[1]},"
            f" {b.rate} Hz, loss {b.cfg.loss:g}, faults {len(b.cfg.faults)}"
            for b in self.boxes
        ]

    @property
    def drops(self) -> Counter[str]:
        total: Counter[str] = Counter()
        for b in self.boxes:
            total.update(b.drops)
            total.update({f"request_{k}": v for k, v in b.box.drops.items()})
        return total

    def close(self) -> None:
        for b in self.boxes:
            b.close()
        self.boxes = []
