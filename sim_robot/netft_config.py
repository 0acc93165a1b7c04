"""`[sim.netft.<arm>]` (the sim's Net F/T boxes) and `[sim.tool_truth]` (the real tool).

Each arm may serve its F/T sensor as an ATI Net F/T box over RDT on its own UDP port
(sim_robot/netft_server.py), at `rate_hz` in simulated time, with the sensor model of
`[sim.ft]` (noise, bias, low-pass, delay) and optional datagram loss and faults:

    [sim.netft.rob1]
    host = "127.0.0.1"
    port = 49152
    rate_hz = 1000
    counts_per_force = 1.0e6            # counts per N
    counts_per_torque = 1.0e6           # counts per N·m
    loss = 0.0                          # fraction of datagrams lost
    [[sim.netft.rob1.faults]]           # optional: the stream stops at t = 5 s for 1 s
    kind = "stop"
    at_s = 5.0
    duration_s = 1.0

`[sim.tool_truth]` gives the tool's true mass and centre of mass when they differ from the
nominal `[cell.tool]` the service is told (as a real tool's do): the sim's dynamics and its
F/T sensor then use the true ones.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from forceplan.adapters.cellfile import FileModel as _Strict
from forceplan.adapters.cellfile import Vec3


class NetFtFault(_Strict):
    """A sensor fault from `at_s` (simulated s) for `duration_s` (None: to the end).

    `stop`: no datagram leaves the box (it keeps sampling). `freeze`: the box's sampling is
    stuck, records repeat their `ft_sequence` and values. `status`: records carry `status`.
    `delay`: datagrams leave `delay_s` late.
    """

    kind: Literal["stop", "freeze", "status", "delay"]
    at_s: float = Field(ge=0.0)
    duration_s: float | None = Field(default=None, gt=0.0)
    status: int = Field(default=0x8000_0000, ge=1, lt=2**32)  # `status`: the bits to set
    delay_s: float = Field(default=0.05, gt=0.0, le=10.0)  # `delay`: how late

    def active(self, t: float) -> bool:
        return t >= self.at_s and (self.duration_s is None or t < self.at_s + self.duration_s)


class NetFtArmConfig(_Strict):
    enabled: bool = True
    host: str = "127.0.0.1"  # the address the box listens on
    port: int = Field(default=49152, ge=0, le=65535)  # RDT's port; 0: any free port
    rate_hz: int = Field(default=1000, gt=0, le=7000)  # samples (and records) per sim second
    counts_per_force: float = Field(default=1.0e6, gt=0.0)  # counts per N
    counts_per_torque: float = Field(default=1.0e6, gt=0.0)  # counts per N·m
    loss: float = Field(default=0.0, ge=0.0, lt=1.0)  # fraction of datagrams lost
    records_per_packet: int = Field(default=8, ge=1, le=256)  # buffered mode (0x0003)
    faults: list[NetFtFault] = Field(default_factory=list)


class ToolTruthConfig(_Strict):
    """The tool the sim really carries; unset fields are the nominal `[cell.tool]` ones."""

    mass: float | None = Field(default=None, ge=0.0, le=50.0)  # kg
    com_xyz: Vec3 | None = None  # m, in tool0

    @model_validator(mode="after")
    def _something(self) -> ToolTruthConfig:
        if self.mass is None and self.com_xyz is None:
            raise ValueError("give mass and/or com_xyz (or leave [sim.tool_truth] out)")
        return self
