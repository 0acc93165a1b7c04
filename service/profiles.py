"""Force profiles F_d(t) for experiment files (the paper's exponential rise and ramp), and the
moves that a surface path and an object's motion both take.

Shared by the surface task (`service.config`) and the cooperative task
(`service.cooperative_config`); profiles are evaluated by `service.core.tasks.ForceSchedule`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import Field

from forceplan.adapters.cellfile import FileModel, Vec3


class Stage(FileModel):
    """One stage of a staged force profile or path: its kind (a literal in each subclass, the
    discriminator) and its start (s on the task clock)."""

    kind: str
    start: float = 0.0


class ConstantForce(Stage):
    kind: Literal["constant"] = "constant"
    value: float


class ExponentialForce(Stage):
    """initial + rise (1 − exp(−rate (t − start))) (the paper's profiles)."""

    kind: Literal["exponential"] = "exponential"
    initial: float
    rise: float
    rate: float = Field(gt=0.0)


class RampForce(Stage):
    """initial + slope (t − start) (the paper's insertion profile)."""

    kind: Literal["ramp"] = "ramp"
    initial: float
    slope: float


class LineMove(FileModel):
    """A straight move by `displacement` (m) in `duration` s."""

    kind: Literal["line"] = "line"
    displacement: Vec3
    duration: float = Field(gt=0.0)


class SinusoidMove(FileModel):
    """amplitude (1 − cos(ω τ)) along `direction`, τ from the stage's start (paper eq. 54)."""

    kind: Literal["sinusoid"] = "sinusoid"
    direction: Vec3
    amplitude: float
    omega: float = Field(gt=0.0)


ForceProfile = Annotated[ConstantForce | ExponentialForce | RampForce, Field(discriminator="kind")]


def in_time_order(stages: Sequence[Any]) -> Sequence[Any]:
    """Staged profiles or primitives start at 0 and in time order (a pydantic validator)."""
    starts = [stage.start for stage in stages]
    if starts != sorted(starts) or starts[0] != 0.0:
        raise ValueError(f"stages must start at 0 and be in time order, got starts {starts}")
    return stages
