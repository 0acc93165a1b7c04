"""What the recording adds for a 3D viewer (Foxglove), computed in the writer process from the
cycle records it is writing anyway, so the control loop does nothing more.

Per arm, decimated on robot time:
  ``/tf``                    foxglove.FrameTransforms at 25 Hz: world → base, every URDF joint
                             (parent link → child link, from the measured joints by pinocchio's
                             forward kinematics) and tool0 → tcp;
  ``/<arm>/force``           foxglove.SceneUpdate at 25 Hz: the measured force (orange) and the
                             desired force (green) as arrows at the TCP, 1 cm per N;
  ``/<arm>/path``            foxglove.SceneUpdate at 1 Hz: the TCP's path so far (blue) and the
                             nominal path x_0 in contact (green), points 1 mm apart, at most
                             2000 per line (past that every other point is dropped);
and once per file: ``/robot_description`` (std_msgs/String: the cell's URDF, ``cell_urdf``;
Foxglove's 3D panel draws it by itself) and ``/cell/surface`` (the surface as a thin plate).
Forces are drawn for a surface task, whose records hold them in the task frame of the
surface's normal. Sans-I/O: records and robot time in, encoded messages out.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.adapters.cellfile import CellConfig, ConfigError, parse_toml, validate
from forceplan.service.analysis.cell_urdf import WORLD, cell_urdf, frame, robot_joints, root_link
from forceplan.service.analysis.cycle_codec import decode_cycle
from forceplan.service.analysis.foxglove_schemas import (
    FRAME_TRANSFORMS,
    ROBOT_DESCRIPTION,
    SCENE_UPDATE,
    Schema,
)
from forceplan.service.core.phases import task_frame

__all__ = ["ROBOT_DESCRIPTION_TOPIC", "TF_TOPIC", "FoxgloveScene", "SceneMessage"]

FloatArray = NDArray[np.float64]
TF_TOPIC: Final = "/tf"
ROBOT_DESCRIPTION_TOPIC: Final = "/robot_description"
SURFACE_TOPIC: Final = "/cell/surface"
SCENE_HZ: Final = 25.0
PATH_HZ: Final = 1.0
PATH_STEP: Final = 0.001  # m between kept path points
PATH_POINTS: Final = 2000
FORCE_SCALE: Final = 0.01  # m of arrow per N
_IN_CONTACT: Final = frozenset({"contact", "track"})
_ORANGE: Final = {"r": 0.95, "g": 0.45, "b": 0.05, "a": 1.0}
_GREEN: Final = {"r": 0.1, "g": 0.75, "b": 0.3, "a": 0.7}
_BLUE: Final = {"r": 0.15, "g": 0.45, "b": 0.95, "a": 1.0}
_GREY: Final = {"r": 0.6, "g": 0.62, "b": 0.65, "a": 0.5}


@dataclass(frozen=True)
class SceneMessage:
    topic: str
    schema: Schema
    t: float  # robot time, s
    data: bytes


def _time(t: float) -> dict[str, int]:
    ns = max(round(t * 1e9), 0)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


# Decimals kept in the viewer's JSON: 1 µm, and a quaternion to 1e-7 (both below what a
# viewer can show); the dict builders and the hand-built fragments round alike.
_M: Final = 6
_Q: Final = 7


def _xyz(v: Sequence[float] | FloatArray) -> dict[str, float]:
    return {"x": round(float(v[0]), _M), "y": round(float(v[1]), _M), "z": round(float(v[2]), _M)}


def _quaternion(rotation: FloatArray) -> dict[str, float]:
    q = pin.Quaternion(rotation)
    q.normalize()
    return {k: round(float(getattr(q, k)), _Q) for k in "xyzw"}


# A placement as the JSON of a transform's "translation" and "rotation" members. The /tf
# messages are built from such fragments: the same bytes json.dumps gives (`repr` of the
# rounded floats, in the same order), at a third of its cost.
_Placement = str


def _placement(placement: pin.SE3) -> _Placement:
    x, y, z = placement.translation.tolist()
    q = pin.Quaternion(placement.rotation)
    q.normalize()
    qx, qy, qz, qw = q.coeffs().tolist()  # pinocchio's (Eigen's) order: x, y, z, w
    translation = f'{{"x":{round(x, _M)!r},"y":{round(y, _M)!r},"z":{round(z, _M)!r}}}'
    rotation = f'"x":{round(qx, _Q)!r},"y":{round(qy, _Q)!r},"z":{round(qz, _Q)!r}'
    return f'"translation":{translation},"rotation":{{{rotation},"w":{round(qw, _Q)!r}}}'


def _frame_ids(parent: str, child: str) -> str:
    return f'"parent_frame_id":{json.dumps(parent)},"child_frame_id":{json.dumps(child)}'


def _stamp(t: float) -> str:
    """`_time` as JSON."""
    stamp = _time(t)
    return f'{{"sec":{stamp["sec"]},"nsec":{stamp["nsec"]}}}'


def _pose(position: FloatArray, rotation: FloatArray) -> dict[str, Any]:
    return {"position": _xyz(position), "orientation": _quaternion(rotation)}


def _entity(t: float, entity_id: str, **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "timestamp": _time(t),
        "frame_id": WORLD,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},  # until replaced by the next one with this id
        "frame_locked": False,
        **primitives,
    }


def _json(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


@dataclass
class _PathLine:
    """Points at least ``PATH_STEP`` apart, thinned to every other past ``PATH_POINTS``; each
    point is encoded once (the line is sent again every second)."""

    points: list[FloatArray] = field(default_factory=list)
    encoded: list[bytes] = field(default_factory=list)

    def add(self, point: FloatArray) -> None:
        if self.points and float(np.linalg.norm(point - self.points[-1])) < PATH_STEP:
            return
        self.points.append(point)
        self.encoded.append(_json(_xyz(point)))
        if len(self.points) > PATH_POINTS:
            self.points, self.encoded = self.points[::2], self.encoded[::2]

    def primitive(self, color: dict[str, float]) -> bytes:
        """The line as a JSON ``foxglove.LinePrimitive`` (a LINE_STRIP in the world frame)."""
        head = {"type": 0, "pose": _pose(np.zeros(3), np.eye(3)), "thickness": 0.002}
        head |= {"scale_invariant": False, "color": color}
        return _json(head)[:-1] + b',"points":[' + b",".join(self.encoded) + b"]}"


def _se3(xyz: Sequence[float], rpy: Sequence[float]) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, dtype=float))


class _ArmScene:
    """One arm: its kinematics (a plain pinocchio model of the URDF, rooted at its root link),
    its decimation clocks and its paths."""

    def __init__(self, name: str, cell: CellConfig, urdf_path: Path, urdf_text: str) -> None:
        arm = cell.arm(name)
        self.name = name
        self.model = pin.buildModelFromUrdf(str(urdf_path))
        self.data = self.model.createData()
        self.root = root_link(urdf_text)
        self.base = _se3(arm.base_xyz, arm.base_rpy)
        self.tcp = _se3(cell.tool.tcp_xyz, cell.tool.tcp_rpy)
        # (the frame ids' JSON, parent id, child id, the fixed placement or None)
        self.links: list[tuple[str, int, int, _Placement | None]] = []
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        for joint in robot_joints(urdf_text):
            ids = [self.model.getFrameId(link) for link in (joint.parent, joint.child)]
            if any(i >= self.model.nframes for i in ids):
                raise ValueError(f"{urdf_path}: no frame for a link of joint {joint.name!r}")
            fixed = None
            if joint.kind == "fixed":  # the same at every q: encoded once
                fixed = _placement(self.data.oMf[ids[0]].actInv(self.data.oMf[ids[1]]))
            ids_json = _frame_ids(frame(name, joint.parent), frame(name, joint.child))
            self.links.append((ids_json, ids[0], ids[1], fixed))
        base = _se3(arm.base_xyz, arm.base_rpy)
        tcp = _se3(cell.tool.tcp_xyz, cell.tool.tcp_rpy)
        self.statics = [  # the frame ids and the placement, both encoded once
            f"{_frame_ids(WORLD, frame(name, self.root))},{_placement(base)}",
            f"{_frame_ids(frame(name, 'tool0'), frame(name, 'tcp'))},{_placement(tcp)}",
        ]
        self.scene_tick = -1
        self.path_tick = -1
        self.path = _PathLine()
        self.nominal = _PathLine()

    def transforms(self, t: float, q: FloatArray) -> bytes:
        """The foxglove.FrameTransforms JSON: world → base, each URDF joint's parent → child
        link, tool0 → tcp, at joints q."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        placements = self.data.oMf
        stamp = _stamp(t)
        out = [f'{{"timestamp":{stamp},{static}}}' for static in self.statics]
        for ids_json, parent_id, child_id, fixed in self.links:
            pose = fixed or _placement(placements[parent_id].actInv(placements[child_id]))
            out.append(f'{{"timestamp":{stamp},{ids_json},{pose}}}')
        return ('{"transforms":[' + ",".join(out) + "]}").encode()


def _arrow(tip: Sequence[float], force: Sequence[float], color: dict[str, float]) -> bytes | None:
    """The JSON of a foxglove.ArrowPrimitive ending at ``tip`` along ``force`` (the push of
    the tool), 1 cm per N; None when too short to draw. In floats: numpy's small arrays cost
    more than the arithmetic."""
    fx, fy, fz = force
    size = math.sqrt(fx * fx + fy * fy + fz * fz)
    length = size * FORCE_SCALE
    if not length > 1e-3:
        return None
    dx, dy, dz = fx / size, fy / size, fz / size
    # y = helper × d, normalised (helper: +z, or +y when d is near z), then z = d × y
    hy, hz = (0.0, 1.0) if abs(dz) < 0.9 else (1.0, 0.0)
    yx, yy, yz = hy * dz - hz * dy, hz * dx, -hy * dx
    n = math.sqrt(yx * yx + yy * yy + yz * yz)
    yx, yy, yz = yx / n, yy / n, yz / n
    rotation = np.array(
        ((dx, yx, dy * yz - dz * yy), (dy, yy, dz * yx - dx * yz), (dz, yz, dx * yy - dy * yx))
    )
    head = min(0.02, 0.3 * length)
    position = (tip[0] - length * dx, tip[1] - length * dy, tip[2] - length * dz)
    pose = {"position": _xyz(position), "orientation": _quaternion(rotation)}
    arrow = {"pose": pose, "shaft_length": round(length - head, _M), "shaft_diameter": 0.006}
    arrow |= {"head_length": round(head, _M), "head_diameter": 0.016, "color": color}
    return _json(arrow)


def _update(t: float, entity_id: str, kind: str, primitives: list[bytes]) -> bytes:
    """A foxglove.SceneUpdate of one entity whose ``kind`` list (e.g. "lines") holds these
    already encoded primitives (spliced in: each is encoded once, not once per update)."""
    update = _json({"deletions": [], "entities": [_entity(t, entity_id, **{kind: []})]})
    tail = b"[]}]}"  # the entity's (last) list, the entities and the update close
    assert update.endswith(tail)
    return update[: -len(tail)] + b"[" + b",".join(primitives) + b"]}]}"


class FoxgloveScene:
    """The viewer channels of one recording (see the module's docstring)."""

    def __init__(
        self, cell: CellConfig, urdf_path: Path, *, surface_task: bool, arms: Iterable[str]
    ) -> None:
        urdf_text = urdf_path.read_text()
        self.urdf = cell_urdf(cell, urdf_text)
        self.cell = cell
        self.arms = {name: _ArmScene(name, cell, urdf_path, urdf_text) for name in arms}
        surface = cell.surface if surface_task else None
        self.R_task = None if surface is None else task_frame(np.asarray(surface.normal, float))
        self._task_rows = [] if self.R_task is None else self.R_task.tolist()

    @classmethod
    def from_meta(cls, meta: dict[str, Any]) -> FoxgloveScene | None:
        """From a recording's /meta (the daemon's: the experiment file's text and path); None
        when it holds no experiment file. Raises ValueError (ConfigError) or OSError."""
        text, path = meta.get("config_text"), meta.get("config_path")
        if not isinstance(text, str) or not text or not isinstance(path, str):
            return None
        data = parse_toml(text, path)
        if "cell" not in data:
            raise ConfigError(f"{path}: no [cell] table")
        cell = validate(CellConfig, data["cell"], path)
        kind = data.get("task", {}).get("kind", "surface") if "task" in data else None
        names = [arm.name for arm in cell.arms]
        arms = [str(a) for a in meta.get("arms") or names if str(a) in names]
        urdf = (Path(path).parent / cell.urdf).resolve()
        return cls(cell, urdf, surface_task=kind == "surface", arms=arms)

    def opening(self, t: float) -> list[SceneMessage]:
        """The messages every file starts with: the URDF, the surface."""
        raw = self.urdf.encode()
        out = [
            SceneMessage(
                ROBOT_DESCRIPTION_TOPIC, ROBOT_DESCRIPTION, t, struct.pack("<I", len(raw)) + raw
            )
        ]
        surface = self.cell.surface
        if surface is not None:
            normal = np.asarray(surface.normal, dtype=float)
            plate = {
                "pose": _pose(np.asarray(surface.point) - 0.001 * normal, task_frame(normal)),
                "size": {"x": 0.3, "y": 0.3, "z": 0.002},
                "color": _GREY,
            }
            update = {"deletions": [], "entities": [_entity(t, "surface", cubes=[plate])]}
            out.append(SceneMessage(SURFACE_TOPIC, SCENE_UPDATE, t, _json(update)))
        return out

    def cycle(self, t: float, arm_name: str, payload: bytes) -> list[SceneMessage]:
        """The messages due at this cycle record of ``arm_name`` (most records: none)."""
        arm = self.arms.get(arm_name)
        tick = math.floor(t * SCENE_HZ + 1e-6)
        if arm is None or tick <= arm.scene_tick:
            return []
        arm.scene_tick = tick
        record = decode_cycle(payload)
        q, x = np.asarray(record["q"], dtype=float), np.asarray(record["x"], dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(x))):
            return []
        out = [SceneMessage(TF_TOPIC, FRAME_TRANSFORMS, t, arm.transforms(t, q))]
        if self.R_task is not None:
            out.append(self._forces(t, arm_name, x, record))
        arm.path.add(x)
        x_0 = np.asarray(record["x_0"], dtype=float)
        if record["state"] in _IN_CONTACT and np.all(np.isfinite(x_0)):
            arm.nominal.add(x_0)
        path_tick = math.floor(t * PATH_HZ + 1e-6)
        if path_tick > arm.path_tick:
            arm.path_tick = path_tick
            out.append(self._paths(t, arm))
        return out

    def _forces(self, t: float, arm: str, x: FloatArray, record: dict[str, Any]) -> SceneMessage:
        assert self.R_task is not None
        arrows = []
        tip = x.tolist()
        for name, color in (("f", _ORANGE), ("f_d", _GREEN)):
            f = record[name]
            force = [r[0] * f[0] + r[1] * f[1] + r[2] * f[2] for r in self._task_rows]
            if all(map(math.isfinite, force)) and (arrow := _arrow(tip, force, color)):
                arrows.append(arrow)
        data = _update(t, "force", "arrows", arrows)
        return SceneMessage(f"/{arm}/force", SCENE_UPDATE, t, data)

    def _paths(self, t: float, arm: _ArmScene) -> SceneMessage:
        lines = [
            line.primitive(color)
            for line, color in ((arm.path, _BLUE), (arm.nominal, _GREEN))
            if len(line.points) >= 2
        ]
        data = _update(t, "path", "lines", lines)
        return SceneMessage(f"/{arm.name}/path", SCENE_UPDATE, t, data)
