"""`[task]` of a cooperative experiment: two arms hold one object (paper eq. 40–54).

The object's absolute motion comes from staged primitives in the object's own terms (hold, a
line, waypoints, a rotation about an object axis with eq. 52–53's profiles, eq. 54's
sinusoid), the grasp (relative) force from staged profiles along the grasp axis, and a stage
may push the object along one of its axes with a force profile (exp 2's insertion), which
makes that direction force-controlled. Forces follow the reaction convention of
`service.core.cooperative`: a squeezing grasp is a positive relative force, and pushing the
object along +x into a fixed part is a negative absolute force F_ax (the paper's
F_rxd = −4 − 16 (t − t_2)/40 N).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from forceplan.adapters.cellfile import FileModel, Vec3
from forceplan.service.profiles import ForceProfile, LineMove, SinusoidMove, in_time_order

Axis = Literal["x", "y", "z"]
AXES: dict[str, int] = {"x": 0, "y": 1, "z": 2}


class ObjectHold(FileModel):
    kind: Literal["hold"] = "hold"


class ObjectLine(LineMove):
    """A straight move of the object's centre by `displacement` (world) in `duration` s."""


class ObjectWaypoints(FileModel):
    """Through world displacements from the stage's start, each reached at its time, with a
    smooth (quintic) blend per leg; optional turns (rad, about the object's x) at each point."""

    kind: Literal["waypoints"] = "waypoints"
    points: list[Vec3] = Field(min_length=1)
    times: list[float] = Field(min_length=1)
    turns: list[float] | None = None

    @model_validator(mode="after")
    def _lengths(self) -> ObjectWaypoints:
        if len(self.times) != len(self.points) or (
            self.turns is not None and len(self.turns) != len(self.points)
        ):
            raise ValueError("points, times (and turns) need one entry per waypoint")
        if any(b <= a for a, b in zip([0.0, *self.times], self.times, strict=False)):
            raise ValueError(f"times must increase from 0, got {self.times}")
        return self


class ObjectRotation(FileModel):
    """ϑ(τ) about the object's `axis`, from the stage's start: `rate` (eq. 52: ϑ = rate τ)
    or, with `omega`, eq. 53: ϑ = amplitude (1 − cos(ω τ)). Angles in rad."""

    kind: Literal["rotation"] = "rotation"
    axis: Axis = "x"
    rate: float = 0.0  # rad/s
    amplitude: float = 0.0  # rad
    omega: float = Field(default=0.0, ge=0.0)  # rad/s


class ObjectSinusoid(SinusoidMove):
    """Eq. 54: the centre moves by amplitude (1 − cos(ω τ)) along a world `direction`."""


ObjectMotion = Annotated[
    ObjectHold | ObjectLine | ObjectWaypoints | ObjectRotation | ObjectSinusoid,
    Field(discriminator="kind"),
]


class CooperativeStage(FileModel):
    start: float = Field(ge=0.0)  # s on the task clock (0 = both pads touching)
    motion: ObjectMotion = ObjectHold()
    grasp_force: ForceProfile  # N, relative force along the grasp axis (squeeze > 0)
    push: ForceProfile | None = None  # N, absolute force along push_axis (force-controlled)
    push_axis: Axis = "x"


class GraspConfig(FileModel):
    axis: Axis = "z"  # the object axis that points from arm 1's pad to arm 2's
    # The relative directions (object axes) whose force the grasp controls: all three by
    # default, so an error between the arms' bases is absorbed and builds no internal force;
    # the grasp axis alone leaves the other two position-controlled (bench_coop_calibration).
    force_axes: tuple[Axis, ...] = ("x", "y", "z")
    clearance: float = Field(default=0.01, gt=0.0, le=0.2)  # m, pad to face before closing
    transfer_speed: float = Field(default=0.03, gt=0.0, le=0.3)  # m/s to the pre-grasp poses
    close_speed: float = Field(default=0.003, gt=0.0, le=0.02)  # m/s per pad, along the axis
    contact_force: float = Field(default=1.0, gt=0.0)  # N on a pad that means touching
    contact_cycles: int = Field(default=2, ge=1, le=25)
    contact_tolerance: float = Field(default=0.01, gt=0.0, le=0.05)  # m from the nominal face
    max_travel: float = Field(default=0.02, gt=0.0)  # m beyond the clearance ⇒ fault
    settle_time: float = Field(default=0.3, ge=0.0)  # s at rest before taring
    release_distance: float = Field(default=0.02, gt=0.0)  # m each pad opens at the end
    release_speed: float = Field(default=0.01, gt=0.0)  # m/s


OBJECT_STREAM = "object"  # forceplan/<cell>/object/state: the held object's state


class CooperativeTaskConfig(FileModel):
    kind: Literal["cooperative"]
    name: str = "cooperative task"
    duration: float = Field(gt=0.0)  # s on the task clock, then release
    arms: tuple[str, str] = ("rob1", "rob2")
    grasp: GraspConfig = GraspConfig()
    stages: list[CooperativeStage] = Field(min_length=1)
    autostart: bool = True

    @model_validator(mode="after")
    def _grasp_axis_controlled(self) -> CooperativeTaskConfig:
        grasp = self.grasp
        if grasp.axis not in grasp.force_axes:
            raise ValueError(
                f"grasp.force_axes {list(grasp.force_axes)} must include the grasp axis "
                f"{grasp.axis!r}: the grasp force is what holds the object"
            )
        return self

    @field_validator("stages")
    @classmethod
    def _ordered(cls, stages: list[Any]) -> Sequence[Any]:
        return in_time_order(stages)

    @field_validator("arms")
    @classmethod
    def _two_arms(cls, arms: tuple[str, str]) -> tuple[str, str]:
        if arms[0] == arms[1]:
            raise ValueError(f"two different arms hold the object, not {arms[0]!r} twice")
        if OBJECT_STREAM in arms:  # its key would collide with the object's state stream
            raise ValueError(f"an arm may not be named {OBJECT_STREAM!r} (the object's stream)")
        return arms
