"""The sim's view of an experiment file: `[cell]` (shared with the service) and `[sim]` (ours).

`[cell]` is the one model in `forceplan.adapters.cellfile`; `[sim]` is built on the same
`FileModel`: a misspelt key, a NaN or a wrong value is refused with one line that names the
field. Other top-level tables (`[controller]`, `[task]`, `[safety]`, ...) belong to the service
and are ignored here. SI units throughout (m, rad, N, s).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from forceplan.adapters.cellfile import (
    CellConfig,
    ConfigError,
    FileModel,
    Vec6,
    parse_toml,
    read_text,
    validate,
)
from forceplan.sim_robot.netft_config import NetFtArmConfig, ToolTruthConfig
from forceplan.sim_robot.world_config import ObjectPhysics, TruthConfig

# ------------------------------------------------------------------------------------ [sim]


class MotionConfig(FileModel):
    """The EGM motion layer (EGMActJoint/EGMActPose and EGMRunJoint/EGMRunPose arguments)."""

    gain_k: float = Field(
        default=5.0, ge=0.0, le=20.0
    )  # 1/s, position gain (ABB: 0..20, default 5)
    filter_hz: float = Field(default=20.0, ge=0.0, le=100.0)  # reference LP cut-off; 0 = no filter
    ramp_in_s: float = Field(
        default=0.5, ge=0.0
    )  # gain ramps 0 -> 1 over this time at session start
    pos_corr_gain: float = Field(default=1.0, ge=0.0, le=1.0)  # 0 = pure speed control
    pose_frame: Literal["world", "base"] = "world"  # frame of pose targets and TCP feedback
    ik_max_iter: int = Field(default=30, ge=1, le=200)
    ik_tol_m: float = Field(default=1e-6, gt=0.0)


class FtSensorConfig(FileModel):
    """6-axis F/T sensor at the flange. Defaults: an ATI Gamma class lab sensor."""

    noise_force_std: float = Field(default=0.05, ge=0.0)  # N, per reading (ATI Gamma ~ 1/40 N res.)
    noise_torque_std: float = Field(default=0.002, ge=0.0)  # N·m, per reading
    bias: Vec6 = (0.3, -0.2, 0.5, 0.01, -0.01, 0.005)  # N, N·m: an un-tared sensor's offset
    lowpass_hz: float = Field(default=200.0, ge=0.0)  # first-order LP on the signal; 0 = none
    delay_s: float = Field(default=0.002, ge=0.0, le=0.1)  # transport/processing delay of a sample


class ContactConfig(FileModel):
    """Contact between the probe's spherical tip and `[cell.surface]`.

    `rigid`: a hard plane; the stiffness is the series stiffness of the surface, the probe, the
    F/T sensor and the tip (see sim_robot/contact.py for the numbers, ~1e5 N/m).
    `deformable`: F = K_f (x - x_0) along the normal with K_f = `stiffness`.
    """

    kind: Literal["rigid", "deformable", "none"] = "rigid"
    stiffness: float = Field(default=1.0e5, gt=0.0)  # N/m
    # N·s/m along the normal (Kelvin–Voigt); None: stiffness × 8 ms (800 N·s/m at 1e5 N/m)
    damping: float | None = Field(default=None, ge=0.0)
    friction_mu: float = Field(default=0.15, ge=0.0, le=2.0)  # Coulomb coefficient, tip on surface
    friction_v_eps: float = Field(default=1e-3, gt=0.0)  # m/s, regularisation speed of the friction


class SupervisionConfig(FileModel):
    collision_force_n: float = Field(default=150.0, gt=0.0)  # |contact force| -> protective stop
    collision_torque_nm: float = Field(default=300.0, gt=0.0)  # |J^T F| on any joint -> stop
    joint_margin_rad: float = Field(
        default=0.01, ge=0.0
    )  # measured q beyond limit + margin -> stop
    speed_factor: float = Field(default=1.1, ge=1.0)  # measured |dq| > factor * limit -> stop


class SimArmConfig(FileModel):
    name: str
    initial_joints: Vec6  # rad


class SimConfig(FileModel):
    cycle_ms: int = Field(default=4, ge=4, le=400)  # EGM sample period, a multiple of 4 ms
    physics_hz: int = Field(default=1000, ge=1000, le=20000)  # integrator and servo (PID) rate
    comm_timeout_s: float = Field(default=1.0, gt=0.0)  # no sensor message this long: session ends
    auto_restart: bool = True  # start a new session after `restart_delay_s`
    restart_delay_s: float = Field(default=1.0, ge=0.0)
    # lockstep: advance anyway after this long without a reply; well under the daemon's 0.5 s
    # feedback watchdog, so a lost reply never starves the daemon into a fault
    lockstep_timeout_s: float = Field(default=0.2, gt=0.0)
    # lockstep: the wait for the reply of a sensor that answered each of its last 10 cycles.
    # A sensor stalled by a loaded machine is waited for, so the seeded run stays the same; a
    # daemon in lockstep needs a feedback watchdog longer than this (the demo: 5 s).
    lockstep_stall_s: float = Field(default=2.0, gt=0.0)
    lockstep_spin_s: float = Field(default=0.002, ge=0.0)  # lockstep: busy-poll this long first
    sensor_host: str = "127.0.0.1"  # the service's address (port: [[cell.arms]].egm_port)
    seed: int = 0
    motion: MotionConfig = Field(default_factory=MotionConfig)
    ft: FtSensorConfig = Field(default_factory=FtSensorConfig)
    contact: ContactConfig = Field(default_factory=ContactConfig)
    supervision: SupervisionConfig = Field(default_factory=SupervisionConfig)
    arms: tuple[SimArmConfig, ...] = Field(min_length=1)
    # ---- hook (issue 13): the sim's Net F/T boxes per arm name, and the tool it really
    # carries; both optional, models in sim_robot/netft_config.py.
    netft: dict[str, NetFtArmConfig] = Field(default_factory=dict)
    tool_truth: ToolTruthConfig | None = None
    # hooks for the two-arm world and the real cell's errors (sim_robot/world_config.py)
    object: ObjectPhysics | None = None  # physics of [cell.object]; None: the defaults
    truth: TruthConfig | None = None  # None: no geometric errors, the EGM dead time on

    @field_validator("cycle_ms")
    @classmethod
    def _multiple_of_4(cls, v: int) -> int:
        if v % 4:
            raise ValueError("must be a multiple of 4 ms (EGM sample rates)")
        return v

    @model_validator(mode="after")
    def _steps_per_cycle(self) -> SimConfig:
        steps = self.physics_hz * self.cycle_ms
        if steps % 1000:
            raise ValueError(
                f"physics_hz * cycle_ms / 1000 must be an integer (got {steps / 1000})"
            )
        return self

    @property
    def steps_per_cycle(self) -> int:
        return self.physics_hz * self.cycle_ms // 1000


class SimFile(BaseModel):
    """The parts of an experiment file the sim reads; other tables are ignored."""

    model_config = ConfigDict(extra="ignore", frozen=True, allow_inf_nan=False)
    cell: CellConfig
    sim: SimConfig

    @model_validator(mode="after")
    def _arms_match(self) -> SimFile:
        cell_names = [a.name for a in self.cell.arms]
        sim_names = [a.name for a in self.sim.arms]
        if sorted(cell_names) != sorted(sim_names):
            raise ValueError(f"sim.arms {sim_names} must name the cell's arms {cell_names}")
        return self


def load_config(path: str | Path) -> tuple[SimFile, Path]:
    """Read and validate; returns the config and the resolved URDF path."""
    p = Path(path)
    return parse_config(parse_toml(read_text(p), p), p.parent, source=p)


def parse_config(
    raw: dict[str, object], folder: Path, source: Path | str = "<config>"
) -> tuple[SimFile, Path]:
    cfg = validate(SimFile, dict(raw), source)
    urdf = (folder / cfg.cell.urdf).resolve()
    if not urdf.is_file():
        raise ConfigError(f"{source}: cell.urdf: no such file {urdf}")
    return cfg, urdf


def arm_config(cfg: SimFile, name: str) -> SimArmConfig:
    for a in cfg.sim.arms:
        if a.name == name:
            return a
    raise KeyError(name)
