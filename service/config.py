"""The daemon's view of an experiment file, validated with pydantic.

The file has `[cell]` (shared with the sim: `forceplan.adapters.cellfile`), and the daemon's
own `[controller]`, `[task]` and `[safety]`; the sim's `[sim]` table is ignored here. A broken
file raises `ConfigError` naming the file and the field, on one line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Discriminator, Field, Tag, field_validator, model_validator

from forceplan.adapters.cellfile import (
    CellConfig,
    FileModel,
    SurfaceConfig,
    Vec3,
    parse_toml,
    read_text,
    validate,
)
from forceplan.adapters.cellfile import ConfigError as ConfigError
from forceplan.service.baseline_config import AdmittanceLawConfig, LawName, PositionLawConfig
from forceplan.service.cooperative_config import CooperativeTaskConfig
from forceplan.service.profiles import (
    ForceProfile,
    LineMove,
    SinusoidMove,
    Stage,
    in_time_order,
)

ROBOT_CYCLE_HZ = 250.0


Gain = float | Vec3


class NetFtSourceConfig(FileModel):
    """An arm's F/T sensor read as an ATI Net F/T box over RDT (instead of EGM's measuredForce).
    The sensor frame is the flange (tool0), as for the EGM source."""

    kind: Literal["netft"] = "netft"
    host: str = "127.0.0.1"
    port: int = Field(default=49152, ge=1, le=65535)
    counts_per_force: float = Field(default=1.0e6, gt=0.0)  # the box's cfgcpf
    counts_per_torque: float = Field(default=1.0e6, gt=0.0)  # cfgcpt
    rate_hz: float = Field(default=1000.0, ge=0.0)  # the box's output rate (0: unknown)
    use: Literal["newest", "mean"] = "newest"  # or the mean of the samples since the last cycle
    max_age: float = Field(default=0.05, gt=0.0)  # s: an older newest sample is stale


class GainRuleConfig(FileModel):
    """The gain rule's inputs (`forceplan.service.core.gain_rule`): the contact stiffness it
    designs for and the closed controller's lag. Used when estimation adapts the gains; a
    file's own kp and ki are the rule's output for these (written down beside them)."""

    stiffness: float = Field(default=1.0e5, gt=0.0)  # N/m: nominal contact (series) stiffness
    robot_lag_s: float = Field(default=0.2, ge=0.0)  # s: 1/(EGM position gain), ABB default 5
    robot_delay_s: float = Field(default=0.016 + 1.0 / (2.0 * math.pi * 20.0), ge=0.0)  # s
    sensing_delay_s: float = Field(default=1.0 / (2.0 * math.pi * 30.0) + 0.002, ge=0.0)  # s
    margin: float = Field(default=4.0, gt=1.0)  # stable up to this many times k


class EstimationConfig(FileModel):
    """Online estimation of the surface (`forceplan.service.core.surface_estimate`): its
    normal and offset feed the task frame and the path, its stiffness the gain rule."""

    enabled: bool = False
    adapt_gains: bool = False  # gains by the rule from the estimated stiffness (bumpless)
    update_period: float = Field(default=0.5, gt=0.0)  # s between applied estimates
    max_tilt: float = Field(default=0.1, gt=0.0, le=0.5)  # rad from the nominal normal
    max_offset: float = Field(default=0.01, gt=0.0, le=0.1)  # m from the nominal plane
    max_stiffness_ratio: float = Field(default=10.0, gt=1.0)
    min_force: float = Field(default=0.5, gt=0.0)  # N: lighter samples are not used
    min_spread: float = Field(default=0.001, gt=0.0)  # m: the path's spread for its plane
    min_force_std: float = Field(default=1.0, gt=0.0)  # N: the variation for the stiffness


class ControllerConfig(FileModel):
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
    # Per arm: where its force comes from; an arm not named here uses EGM's measuredForce.
    force_sources: dict[str, NetFtSourceConfig] = Field(default_factory=dict)
    gain_rule: GainRuleConfig = GainRuleConfig()
    estimation: EstimationConfig = EstimationConfig()
    # The outer law: the paper's PI, or a baseline (service/baseline_config.py).
    law: LawName = "pi"
    position: PositionLawConfig | None = None
    admittance: AdmittanceLawConfig | None = None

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

    @model_validator(mode="after")
    def _tables_of_the_chosen_law(self) -> ControllerConfig:
        for name in ("position", "admittance"):
            if getattr(self, name) is not None and self.law != name:
                raise ValueError(
                    f"controller.{name} is given but controller.law is {self.law!r}: "
                    f'set law = "{name}" or remove the table'
                )
        return self

    @property
    def position_law(self) -> PositionLawConfig:
        return self.position or PositionLawConfig()

    @property
    def admittance_law(self) -> AdmittanceLawConfig:
        return self.admittance or AdmittanceLawConfig()

    @property
    def divider(self) -> int:
        return round(ROBOT_CYCLE_HZ / self.outer_rate_hz)

    def gain_vector(self, name: Literal["kp", "ki"]) -> np.ndarray[Any, np.dtype[np.float64]]:
        gain = getattr(self, name)
        return np.broadcast_to(np.asarray(gain, dtype=float), (3,)).copy()


class HoldTrajectory(Stage):
    kind: Literal["hold"] = "hold"


class LineTrajectory(LineMove, Stage):  # type: ignore[misc]  # a literal kind narrows str
    """From the task's start point to `start_point + displacement` over `duration` s."""


class CircleTrajectory(Stage):
    """The paper's circle on the surface plane: x0 + r sin(2πt/T) e1 + r cos(2πt/T) e2, where
    e1 and e2 span the plane (e1 = `axis_1`, e2 = n × e1)."""

    kind: Literal["circle"] = "circle"
    center: Vec3
    radius: float = Field(gt=0.0)
    period: float = Field(gt=0.0)
    axis_1: Vec3 = (1.0, 0.0, 0.0)


class SinusoidTrajectory(SinusoidMove, Stage):  # type: ignore[misc]  # a literal kind narrows str
    """offset + amplitude (1 − cos(ω (t − start))) along `direction` (paper eq. 54)."""


Primitive = Annotated[
    HoldTrajectory | LineTrajectory | CircleTrajectory | SinusoidTrajectory,
    Field(discriminator="kind"),
]


class ApproachConfig(FileModel):
    clearance: float = Field(default=0.02, gt=0.0, le=0.5)  # m above the start point
    transfer_speed: float = Field(default=0.05, gt=0.0, le=0.5)  # m/s to the pre-contact point
    approach_speed: float = Field(default=0.005, gt=0.0, le=0.05)  # m/s along −n
    # The designed impact: the descent slows from approach_speed to contact_speed between
    # slow_band + slow_ramp and slow_band above the expected surface (None: approach_speed
    # all the way down, as before).
    contact_speed: float | None = Field(default=None, gt=0.0, le=0.05)  # m/s
    slow_band: float = Field(default=0.005, ge=0.0, le=0.1)  # m: surface uncertainty
    slow_ramp: float = Field(default=0.005, gt=0.0, le=0.1)  # m of deceleration
    # After contact the setpoint rises from the force at detection to F_d(0) over this time
    # (0: a step, as before), so the law's own overshoot stays small.
    build_up_time: float = Field(default=0.0, ge=0.0)  # s
    contact_force: float = Field(default=0.5, gt=0.0)  # N along n that means "in contact"
    # Contact is believed only when the force stays above contact_force this many robot
    # cycles in a row and the TCP is this near the nominal surface (else: fault).
    contact_cycles: int = Field(default=2, ge=1, le=25)
    contact_tolerance: float = Field(default=0.01, gt=0.0, le=0.1)  # m
    settle_time: float = Field(default=0.5, ge=0.0)  # s at F_d(0) before the task clock runs
    max_travel: float = Field(default=0.06, gt=0.0)  # m of descent without contact ⇒ fault


class RetractConfig(FileModel):
    distance: float = Field(default=0.03, gt=0.0)
    speed: float = Field(default=0.02, gt=0.0)


class TaskConfig(FileModel):
    """One arm on a surface (experiment 1): a path on the plane and a normal force."""

    kind: Literal["surface"] = "surface"
    name: str = "task"
    duration: float = Field(gt=0.0)
    trajectory: list[Primitive] = Field(min_length=1)
    force: list[ForceProfile] = Field(min_length=1)
    approach: ApproachConfig = ApproachConfig()
    retract: RetractConfig = RetractConfig()
    autostart: bool = True

    @field_validator("trajectory", "force")
    @classmethod
    def _ordered(cls, stages: list[Any]) -> Sequence[Any]:
        return in_time_order(stages)


class SafetyConfig(FileModel):
    max_force: float = Field(default=40.0, gt=0.0)  # N along the normal ⇒ retract + fault
    # Setpoints (task profiles, set-force) stay this far below max_force.
    setpoint_margin: float = Field(default=5.0, ge=0.0)  # N
    max_force_noise: float = Field(default=0.5, gt=0.0)  # N std at rest before the descent
    # Two arms holding an object: the grasp force is kept between a slip limit (from friction
    # and the object's weight: m g / (2 μ) and a margin) and a crush limit; outside ⇒ fault.
    min_grasp_force: float = Field(default=0.0, ge=0.0)  # N
    max_grasp_force: float = Field(default=60.0, gt=0.0)  # N
    max_correction: float = Field(default=0.005, gt=0.0)  # m, |x_f| (anti-windup bound)
    max_reference_step: float = Field(default=0.002, gt=0.0)  # m per outer step
    max_reference_speed: float = Field(default=0.1, gt=0.0)  # m/s
    # A task's path x_0(t) may accelerate at most this much (checked at load, for each stage):
    # a bound for a tool in contact, far below what the arm itself can do, so that the sealed
    # controller's lag (dead time, low-pass) stays small against the force loop. The paper's
    # circle needs 4.4e-5 m/s².
    max_path_acceleration: float = Field(default=1.0, gt=0.0)  # m/s²
    workspace_min: Vec3 = (-2.0, -2.0, -0.2)
    workspace_max: Vec3 = (2.0, 2.0, 2.5)
    feedback_timeout: float = Field(default=0.5, gt=0.0)  # s without robot feedback ⇒ fault
    force_timeout: float = Field(default=0.05, gt=0.0)  # s without a valid force sample
    max_ik_failures: int = Field(default=5, ge=1)  # consecutive, then fault


def _task_kind(value: Any) -> str:
    kind = value.get("kind", "surface") if isinstance(value, dict) else getattr(value, "kind", "")
    return kind if kind in ("surface", "cooperative") else "surface"


AnyTask = Annotated[
    Annotated[TaskConfig, Tag("surface")] | Annotated[CooperativeTaskConfig, Tag("cooperative")],
    Discriminator(_task_kind),
]


class ExperimentConfig(FileModel):
    experiment: str
    cell: CellConfig
    controller: ControllerConfig = ControllerConfig()
    task: Annotated[
        Annotated[TaskConfig, Tag("surface")]
        | Annotated[CooperativeTaskConfig, Tag("cooperative")],
        Discriminator(_task_kind),
    ]
    safety: SafetyConfig = SafetyConfig()
    source: Path = Path(".")
    text: str = ""

    @model_validator(mode="after")
    def _force_sources_name_arms(self) -> ExperimentConfig:
        names = {arm.name for arm in self.cell.arms}
        unknown = sorted(set(self.controller.force_sources) - names)
        if unknown:
            raise ValueError(f"controller.force_sources: {unknown} are not arms of the cell")
        return self

    @model_validator(mode="after")
    def _task_fits_the_cell(self) -> ExperimentConfig:
        if isinstance(self.task, TaskConfig):
            if self.cell.surface is None:
                raise ValueError("cell.surface is required: the task is defined on a surface")
            check_task(self.task, self.safety)
            check_motion(self.task, self.cell.surface, self.safety, self.controller)
        else:
            check_cooperative_task(self.task, self.cell, self.safety)
            check_cooperative_motion(self.task, self.cell, self.safety, self.controller)
        return self

    @property
    def surface_task(self) -> TaskConfig:
        """The task, which the caller knows to be a surface task."""
        if not isinstance(self.task, TaskConfig):
            raise TypeError(f"{self.experiment} is not a surface task")
        return self.task

    @property
    def force_setpoint_range(self) -> tuple[float, float]:
        """(exclusive low, inclusive high) N: above the contact threshold (a force that
        pushes), and the force limit less its margin."""
        if isinstance(self.task, TaskConfig):
            return setpoint_range(self.task, self.safety)
        return self.task.grasp.contact_force, self.safety.max_force - self.safety.setpoint_margin

    @property
    def urdf_path(self) -> Path:
        return (self.source.parent / self.cell.urdf).resolve()


def setpoint_range(task: TaskConfig, safety: SafetyConfig) -> tuple[float, float]:
    return task.approach.contact_force, safety.max_force - safety.setpoint_margin


def check_task(task: TaskConfig, safety: SafetyConfig) -> None:
    """A task the arm can do safely: its force profile pushes (above the contact threshold)
    and stays under the limit with its margin over the whole task, sampled every 10 ms."""
    from forceplan.service.core.tasks import ForceSchedule  # (tasks imports this module)

    low, high = setpoint_range(task, safety)
    if high <= low:
        raise ValueError(
            f"safety.max_force {safety.max_force:g} N less setpoint_margin "
            f"{safety.setpoint_margin:g} N leaves no setpoint above the contact threshold"
        )
    schedule = ForceSchedule(task.force)
    times = np.linspace(0.0, task.duration, max(2, int(task.duration * 100) + 1))
    forces = np.array([schedule(float(t))[0] for t in times])
    for t, force in (
        (times[forces.argmin()], forces.min()),
        (times[forces.argmax()], forces.max()),
    ):
        if not low < force <= high:
            raise ValueError(
                f"task.force: F_d({t:.2f} s) = {force:.2f} N is outside ({low:g}, {high:g}] N: "
                "a setpoint must push harder than approach.contact_force and stay "
                "setpoint_margin below safety.max_force"
            )


def check_motion(
    task: TaskConfig, surface: SurfaceConfig, safety: SafetyConfig, controller: ControllerConfig
) -> None:
    """Speeds the reference limits pass, accelerations in bound, a path in the workspace
    (``service.task_physics``)."""
    from forceplan.service.task_physics import task_problem  # (it imports this module)

    problem = task_problem(task, surface, safety, controller)
    if problem:
        raise ValueError(problem)


def check_cooperative_motion(
    task: CooperativeTaskConfig,
    cell: CellConfig,
    safety: SafetyConfig,
    controller: ControllerConfig,
) -> None:
    """The pads' speeds and the object's path (``service.task_physics``)."""
    from forceplan.service.task_physics import cooperative_problem  # (it imports this module)

    problem = cooperative_problem(task, cell, safety, controller)
    if problem:
        raise ValueError(problem)


def check_cooperative_task(
    task: CooperativeTaskConfig, cell: CellConfig, safety: SafetyConfig
) -> None:
    """Both arms in the cell, an object to hold, grasp forces inside the safe range."""
    from forceplan.service.core.tasks import ForceSchedule  # (tasks imports this module)

    names = [arm.name for arm in cell.arms]
    if any(arm not in names for arm in task.arms) or task.arms[0] == task.arms[1]:
        raise ValueError(f"task.arms {list(task.arms)} must be two of the cell's arms {names}")
    if cell.object is None:
        raise ValueError("cell.object is required: a cooperative task holds an object")
    high = safety.max_force - safety.setpoint_margin
    schedule = ForceSchedule(
        [stage.grasp_force.model_copy(update={"start": stage.start}) for stage in task.stages]
    )
    times = np.linspace(0.0, task.duration, max(2, int(task.duration * 100) + 1))
    forces = np.array([schedule(float(t))[0] for t in times])
    if forces.max() > high or forces.min() < 0.0:
        raise ValueError(
            f"task.stages: the grasp force spans {forces.min():.2f}..{forces.max():.2f} N; it "
            f"must stay in [0, {high:g}] N (safety.max_force less setpoint_margin)"
        )


def with_outer_rate(config: ExperimentConfig, rate: float) -> ExperimentConfig:
    """The config at another outer-loop rate (`--rate`), checked as the file's own value is:
    it must divide the robot's rate, and the task's speeds must pass the step limit at it."""
    controller = validate(
        ControllerConfig, {**config.controller.model_dump(), "outer_rate_hz": rate}, "--rate"
    )
    if isinstance(config.task, TaskConfig) and config.cell.surface is not None:
        try:
            check_motion(config.task, config.cell.surface, config.safety, controller)
        except ValueError as exc:
            raise ConfigError(f"--rate {rate:g}: {exc}") from None
    return config.model_copy(update={"controller": controller})


def parse_experiment(text: str, source: Path = Path("<text>")) -> ExperimentConfig:
    """Validate an experiment file's text. Raises ConfigError naming the bad field."""
    data = parse_toml(text, source)
    data.pop("sim", None)
    return validate(ExperimentConfig, {**data, "source": source, "text": text}, source)


def load_experiment(path: Path | str) -> ExperimentConfig:
    return parse_experiment(read_text(path), Path(path).resolve())
