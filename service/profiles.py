"""Force profiles F_d(t) for experiment files (the paper's exponential rise and ramp).

Shared by the surface task (`service.config`) and the cooperative task
(`service.cooperative_config`); evaluated by `service.core.tasks.ForceSchedule`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import Field

from forceplan.adapters.cellfile import FileModel


class ConstantForce(FileModel):
    kind: Literal["constant"] = "constant"
    start: float = 0.0
    value: float


class ExponentialForce(FileModel):
    """initial + rise (1 − exp(−rate (t − start))) (the paper's profiles)."""

    kind: Literal["exponential"] = "exponential"
    start: float = 0.0
    initial: float
    rise: float
    rate: float = Field(gt=0.0)


class RampForce(FileModel):
    """initial + slope (t − start) (the paper's insertion profile)."""

    kind: Literal["ramp"] = "ramp"
    start: float = 0.0
    initial: float
    slope: float


ForceProfile = Annotated[ConstantForce | ExponentialForce | RampForce, Field(discriminator="kind")]


def in_time_order(stages: Sequence[Any]) -> Sequence[Any]:
    """Staged profiles or primitives start at 0 and in time order (a pydantic validator)."""
    starts = [stage.start for stage in stages]
    if starts != sorted(starts) or starts[0] != 0.0:
        raise ValueError(f"stages must start at 0 and be in time order, got starts {starts}")
    return stages
