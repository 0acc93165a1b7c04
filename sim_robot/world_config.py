"""What only the sim knows about the two-arm world: `[sim.object]` (physics) and `[sim.truth]`.

`[cell.object]`, `[cell.holder]` and `[cell.fixture]` (adapters/cellfile.py) are the world as
drawn, read by both processes. Here: how the pads, the holder, the fixed part and the ball
behave, and how the real cell differs from the drawing. Every number says why it was chosen;
the shipped experiment files repeat them with their reasons. SI units (m, rad, N, s, Pa).

Pad stiffness and the paper's gains. K_p = 0.015 I, K_i = I read as mm/N and mm/(N s) are
k_p = 1.5e-5 m/N, k_i = 1e-3 m/(N s). At T = 40 ms the discrete force loop on a contact of
stiffness k_f contracts by |1 − k_i k_f T / (1 + k_p k_f)| per step: below 1 only for
k_f < 2 / (k_i T − 2 k_p) = 2e5 N/m. With the robot one outer step behind (measure at n, in
place at n + 1) the loop is z² + (a + b − 1) z − a with a = k_p k_f, b = k_i k_f T, stable only
for a < 1 and 2a + b < 2, i.e. k_f < 2.9e4 N/m. A grasp squeezes the object between two pads in
series while each arm moves half of the squeeze, so each arm's loop sees k_f = one pad's
stiffness. We take 2e4 N/m (a 10 mm sponge-rubber layer, Ø60 mm, E ≈ 0.07 MPa, under a thin
solid rubber face): factor 0.38 per step without the lag, poles 0.50 and −0.60 with it.
See sim_robot/README.md for the table.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from forceplan.adapters.cellfile import FileModel, Vec3


class PadConfig(FileModel):
    """The flat rubber-faced gripping pad on each arm's F/T sensor (the tool; TCP at its face)."""

    radius: float = Field(default=0.030, gt=0.0, le=0.2)  # m: Ø60 mm
    # N/m along the normal, the whole series chain (rubber, sensor, wrist): see the module doc
    stiffness: float = Field(default=2.0e4, gt=0.0)
    # N s/m: 3 ms relaxation time (k·τ); the box between two pads rings at ζ ≈ 0.3
    damping: float = Field(default=60.0, ge=0.0)
    # N/m: shear of the sponge layer, G ≈ E/2 for a foam (Poisson's ratio ≈ 0)
    shear_stiffness: float = Field(default=1.0e4, gt=0.0)
    shear_damping: float = Field(default=30.0, ge=0.0)  # N s/m, same 3 ms
    friction_mu: float = Field(default=0.8, gt=0.0, le=2.0)  # rubber on machined aluminium


class HolderPhysics(FileModel):
    """The nest the object rests in: a support face for a box, three pins for a ball."""

    half_size: tuple[float, float] = (0.12, 0.06)  # m: support face half-extents (x, y)
    # N/m per contact point (a box rests on 4 corners: 1e5 N/m, 0.1 mm under 1 kg). Stiffer,
    # the box's fast roll mode (I ≈ 8e-4 kg m² for the exp2 part) rings at ω dt ≈ 1 and the
    # explicit damping makes it unstable at 1 kHz.
    stiffness: float = Field(default=2.5e4, gt=0.0)
    damping: float = Field(default=40.0, ge=0.0)  # N s/m per point: ζ ≈ 0.4 for a 1 kg box
    shear_stiffness: float = Field(default=2.5e4, gt=0.0)  # N/m per point
    friction_mu: float = Field(default=0.3, gt=0.0, le=2.0)  # aluminium on POM
    pin_radius: float = Field(default=0.060, gt=0.0)  # m: a ball's three support pins at 120°


class FixturePhysics(FileModel):
    """The fixed part's slot: stop, breakaway, low-friction slide, bottom; jams if misaligned.

    Breakaway 11.2 N: the paper's insertion profile |F_rx| = 4 + 16 (t − t_2) / 40 N reaches it
    18 s into stage 3, where its Fig. 13 shows the part start to slide (t ≈ 158 s)."""

    breakaway_force_n: float = Field(default=11.2, gt=0.0)
    slide_friction_n: float = Field(default=1.5, ge=0.0)  # N: a greased sliding fit
    slide_v_eps: float = Field(default=1.0e-4, gt=0.0)  # m/s, regularises the slide friction
    # N/m: stop, bottom, jam and side walls (steel, through the part). The walls act 0.1 m from
    # the part's centre: 1e5 N/m keeps its turning mode at ω dt ≈ 0.5 at 1 kHz.
    stiffness: float = Field(default=1.0e5, gt=0.0)
    damping: float = Field(default=100.0, ge=0.0)  # N s/m: ζ ≈ 0.16 against a 1 kg part
    jam_lateral_m: float = Field(default=0.002, gt=0.0)  # m: what the mouth's chamfer catches
    jam_angle_rad: float = Field(default=0.0175, gt=0.0)  # rad (1°): tilt or roll that wedges


class BallPhysics(FileModel):
    """A basketball: a pressurised shell. Pressed by a flat pad by δ its contact patch is a disc
    of area ≈ π D δ, so F ≈ p π D δ (k = p π D ≈ 41.5 kN/m at 55.2 kPa, D = 0.239 m); the shell's
    bending adds a little and is left out."""

    pressure_pa: float = Field(default=55.2e3, gt=0.0)  # 8 psi, inside NBA rule 1's 7.5–8.5 psi
    # N s/m: the NBA rebound rule (1.83 m drop → 1.24–1.37 m) gives e ≈ 0.85, ζ ≈ 0.05 on a
    # 0.6 kg ball at 41.5 kN/m: c = 2 ζ sqrt(k m) ≈ 16 N s/m
    damping: float = Field(default=16.0, ge=0.0)


class ObjectPhysics(FileModel):
    """`[sim.object]`: the physics of the object and of what touches it."""

    pad: PadConfig = Field(default_factory=PadConfig)
    holder: HolderPhysics = Field(default_factory=HolderPhysics)
    fixture: FixturePhysics = Field(default_factory=FixturePhysics)
    ball: BallPhysics = Field(default_factory=BallPhysics)
    floor_z: float = 0.0  # m: the cell floor (a dropped object lands there)
    floor_stiffness: float = Field(default=2.5e4, gt=0.0)  # N/m per contact point, as the holder
    floor_damping: float = Field(default=40.0, ge=0.0)
    floor_friction_mu: float = Field(default=0.5, gt=0.0)
    drop_fall_s: float = Field(default=0.05, gt=0.0)  # s of free fall (12 mm) after a lift


class PoseError(FileModel):
    """A small displacement of a frame in its own axes: realistic calibration errors, not moves."""

    xyz: Vec3 = Field(default=(0.0, 0.0, 0.0))  # m
    rpy: Vec3 = Field(default=(0.0, 0.0, 0.0))  # rad

    @model_validator(mode="after")
    def _small(self) -> PoseError:
        if max(abs(c) for c in self.xyz) > 0.05:
            raise ValueError(f"xyz {self.xyz} m: errors above 5 cm are moves, not errors")
        if max(abs(c) for c in self.rpy) > 0.05:
            raise ValueError(f"rpy {self.rpy} rad: above 3°; degrees given instead of radians?")
        return self


class TruthConfig(FileModel):
    """`[sim.truth]`: how the real cell differs from `[cell]` (which is all the service reads).

    `enabled = false` (or the sim's `--ideal-world`) makes the world the drawing: no errors, no
    dead time. Absent, the table means its defaults: no geometric error, the dead time on."""

    enabled: bool = True
    # s: ABB's EGM manual gives 10–20 ms of control lag by robot type; 16 ms on top of the
    # motion layer's own ≈ 9 ms puts the first response ≈ 20 ms after a write, as ABB says
    egm_dead_time_s: float = Field(default=0.016, ge=0.0, le=0.2)
    base_error: dict[str, PoseError] = Field(default_factory=dict)  # per arm name
    object_size_error: Vec3 = (0.0, 0.0, 0.0)  # m, added to the box's size
    object_diameter_error: float = Field(default=0.0, ge=-0.05, le=0.05)  # m, a sphere's
    object_mass_error: float = Field(default=0.0, ge=-5.0, le=5.0)  # kg
    holder_error: PoseError = Field(default_factory=PoseError)
    fixture_error: PoseError = Field(default_factory=PoseError)
    surface_error: PoseError = Field(default_factory=PoseError)  # exp1's plane: point, normal
    surface_stiffness_factor: float = Field(default=1.0, gt=0.1, le=10.0)  # × [sim.contact]

    @model_validator(mode="after")
    def _small(self) -> TruthConfig:
        if max(abs(c) for c in self.object_size_error) > 0.05:
            raise ValueError("object_size_error above 5 cm: a different part, not an error")
        return self


IDEAL = TruthConfig(enabled=False, egm_dead_time_s=0.0)


def effective_truth(truth: TruthConfig | None, *, ideal: bool = False) -> TruthConfig:
    """The errors the sim applies: none when disabled or asked for the ideal world."""
    if ideal or (truth is not None and not truth.enabled):
        return IDEAL
    return truth if truth is not None else TruthConfig()
