"""The service's view of an experiment file, validated with pydantic.

The file has `[cell]` (shared with the sim), `[controller]`, `[task]` and `[safety]`; the sim's
`[sim]` table is ignored here. A broken file raises `ConfigError` naming the field.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

Vec3 = tuple[float, float, float]
ROBOT_CYCLE_HZ = 250.0


class ConfigError(ValueError):
    """An experiment file that cannot be used; the message names the file and the field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ArmConfig(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_-]+$")
    base_xyz: Vec3 = (0.0, 0.0, 0.0)
    base_rpy: Vec3 = (0.0, 0.0, 0.0)
    egm_port: int = Field(ge=1, le=65535)
    # ABB measures axis 3 from the horizontal on parallel-linkage arms (IRB 2400): EGM joints
    # are then converted at the wire (adapters/egm/axes.py).
    j23_coupled: bool = False


class ToolConfig(_Strict):
    tcp_xyz: Vec3
    tcp_rpy: Vec3 = (0.0, 0.0, 0.0)
    mass: float = Field(ge=0.0, le=50.0)
    com_xyz: Vec3 = (0.0, 0.0, 0.0)
    tip_radius: float = Field(default=0.0, ge=0.0)


class SurfaceConfig(_Strict):
    """A plane through `point` with outward unit `normal` (towards the robot)."""

    point: Vec3
    normal: Vec3

    @field_validator("normal")
    @classmethod
    def _unit(cls, value: Vec3) -> Vec3:
        norm = math.sqrt(sum(c * c for c in value))
        if not math.isfinite(norm) or norm < 1e-9:
            raise ValueError("normal must be a non-zero finite vector")
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"normal must be a unit vector (its norm is {norm:.6f})")
        x, y, z = (c / norm for c in value)
        return (x, y, z)


class CellConfig(BaseModel):
    # extra="ignore": the sim may keep its own keys in [cell] (e.g. surface kind).
    model_config = ConfigDict(extra="ignore", frozen=True)
    name: str = Field(pattern=r"^[A-Za-z0-9_-]+$")
    urdf: str
    arms: list[ArmConfig] = Field(min_length=1)
    tool: ToolConfig
    surface: SurfaceConfig | None = None

    @model_validator(mode="after")
    def _unique_arms(self) -> CellConfig:
        names = [arm.name for arm in self.arms]
        if len(set(names)) != len(names):
            raise ValueError(f"arm names must be unique, got {names}")
        return self


Gain = float | Vec3


class ControllerConfig(_Strict):
    """The outer force/motion loop (paper eq. 22–24). Gains in SI: m/N and m/(N·s).

    Per-axis gains are given in the task frame (t1, t2, n): the contact normal is the third.
    """

    outer_rate_hz: float = Field(default=25.0, gt=0.0, le=ROBOT_CYCLE_HZ)
    kp: Gain = 2.0e-7
    ki: Gain = 3.0e-5
    force_axes: tuple[bool, bool, bool] = (False, False, True)
    transport: str = "egm"
    host: str = "127.0.0.1"
    command_mode: Literal["joint", "pose"] = "joint"
    speed_feedforward: bool = True
    wrench_cutoff_hz: float = Field(default=30.0, gt=0.0)
    zenoh_endpoints: tuple[str, ...] = ()

    @field_validator("outer_rate_hz")
    @classmethod
    def _divides_robot_rate(cls, rate: float) -> float:
        divider = ROBOT_CYCLE_HZ / rate
        if abs(divider - round(divider)) > 1e-6:
            raise ValueError(
                f"outer_rate_hz must divide the robot's {ROBOT_CYCLE_HZ:g} Hz "
                f"(250, 125, 83.33.., 62.5, 50, 25, ...), got {rate:g}"
            )
        return rate

    @field_validator("kp", "ki")
    @classmethod
    def _non_negative(cls, gain: Gain) -> Gain:
        values = (gain,) if isinstance(gain, float | int) else gain
        if any(not math.isfinite(v) or v < 0.0 for v in values):
            raise ValueError("gains must be finite and non-negative")
        return gain

    @property
    def divider(self) -> int:
        return round(ROBOT_CYCLE_HZ / self.outer_rate_hz)

    def gain_vector(self, name: Literal["kp", "ki"]) -> np.ndarray[Any, np.dtype[np.float64]]:
        gain = getattr(self, name)
        return np.broadcast_to(np.asarray(gain, dtype=float), (3,)).copy()


class HoldTrajectory(_Strict):
    kind: Literal["hold"] = "hold"
    start: float = 0.0


class LineTrajectory(_Strict):
    """From the task's start point to `start_point + displacement` over `duration` s."""

    kind: Literal["line"] = "line"
    start: float = 0.0
    displacement: Vec3
    duration: float = Field(gt=0.0)


class CircleTrajectory(_Strict):
    """The paper's circle on the surface plane: x0 + r sin(2πt/T) e1 + r cos(2πt/T) e2, where
    e1 and e2 span the plane (e1 = `axis_1`, e2 = n × e1)."""

    kind: Literal["circle"] = "circle"
    start: float = 0.0
    center: Vec3
    radius: float = Field(gt=0.0)
    period: float = Field(gt=0.0)
    axis_1: Vec3 = (1.0, 0.0, 0.0)


class SinusoidTrajectory(_Strict):
    """offset + amplitude (1 − cos(ω (t − start))) along `direction` (paper eq. 54)."""

    kind: Literal["sinusoid"] = "sinusoid"
    start: float = 0.0
    direction: Vec3
    amplitude: float
    omega: float = Field(gt=0.0)


Primitive = Annotated[
    HoldTrajectory | LineTrajectory | CircleTrajectory | SinusoidTrajectory,
    Field(discriminator="kind"),
]


class ConstantForce(_Strict):
    kind: Literal["constant"] = "constant"
    start: float = 0.0
    value: float


class ExponentialForce(_Strict):
    """initial + rise (1 − exp(−rate (t − start))) (the paper's profiles)."""

    kind: Literal["exponential"] = "exponential"
    start: float = 0.0
    initial: float
    rise: float
    rate: float = Field(gt=0.0)


class RampForce(_Strict):
    """initial + slope (t − start) (the paper's insertion profile)."""

    kind: Literal["ramp"] = "ramp"
    start: float = 0.0
    initial: float
    slope: float


ForceProfile = Annotated[ConstantForce | ExponentialForce | RampForce, Field(discriminator="kind")]


class ApproachConfig(_Strict):
    clearance: float = Field(default=0.02, gt=0.0, le=0.5)  # m above the start point
    transfer_speed: float = Field(default=0.05, gt=0.0, le=0.5)  # m/s to the pre-contact point
    approach_speed: float = Field(default=0.005, gt=0.0, le=0.05)  # m/s along −n
    contact_force: float = Field(default=0.5, gt=0.0)  # N along n that means "in contact"
    settle_time: float = Field(default=0.5, ge=0.0)  # s at F_d(0) before the task clock runs
    max_travel: float = Field(default=0.06, gt=0.0)  # m of descent without contact ⇒ fault


class RetractConfig(_Strict):
    distance: float = Field(default=0.03, gt=0.0)
    speed: float = Field(default=0.02, gt=0.0)


class TaskConfig(_Strict):
    name: str = "task"
    duration: float = Field(gt=0.0)
    trajectory: list[Primitive] = Field(min_length=1)
    force: list[ForceProfile] = Field(min_length=1)
    approach: ApproachConfig = ApproachConfig()
    retract: RetractConfig = RetractConfig()
    autostart: bool = True

    @field_validator("trajectory", "force")
    @classmethod
    def _ordered(cls, stages: list[Any]) -> list[Any]:
        starts = [stage.start for stage in stages]
        if starts != sorted(starts) or starts[0] != 0.0:
            raise ValueError(f"stages must start at 0 and be in time order, got starts {starts}")
        return stages


class SafetyConfig(_Strict):
    max_force: float = Field(default=40.0, gt=0.0)  # N along the normal ⇒ retract + fault
    max_correction: float = Field(default=0.005, gt=0.0)  # m, |x_f| (anti-windup bound)
    max_reference_step: float = Field(default=0.002, gt=0.0)  # m per outer step
    max_reference_speed: float = Field(default=0.1, gt=0.0)  # m/s
    workspace_min: Vec3 = (-2.0, -2.0, -0.2)
    workspace_max: Vec3 = (2.0, 2.0, 2.5)
    feedback_timeout: float = Field(default=0.5, gt=0.0)  # s without robot feedback ⇒ fault
    force_timeout: float = Field(default=0.05, gt=0.0)  # s without a valid force sample
    max_ik_failures: int = Field(default=5, ge=1)  # consecutive, then fault


class ExperimentConfig(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True)
    experiment: str
    cell: CellConfig
    controller: ControllerConfig = ControllerConfig()
    task: TaskConfig
    safety: SafetyConfig = SafetyConfig()
    source: Path = Path(".")
    text: str = ""

    @model_validator(mode="after")
    def _needs_surface(self) -> ExperimentConfig:
        if self.cell.surface is None:
            raise ValueError("cell.surface is required: the task is defined on a surface")
        return self

    @property
    def urdf_path(self) -> Path:
        return (self.source.parent / self.cell.urdf).resolve()


def parse_experiment(text: str, source: Path = Path("<text>")) -> ExperimentConfig:
    """Validate an experiment file's text. Raises ConfigError naming the bad field."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    data.pop("sim", None)
    try:
        return ExperimentConfig.model_validate({**data, "source": source, "text": text})
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in err['loc'])}: {err['msg']}" for err in exc.errors()
        )
        raise ConfigError(f"{source}: {problems}") from exc


def load_experiment(path: Path | str) -> ExperimentConfig:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from exc
    return parse_experiment(text, path.resolve())
