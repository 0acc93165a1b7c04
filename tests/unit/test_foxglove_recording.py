"""The recording's viewer channels, read back with the mcap library: Foxglove's schemas by name,
transforms that compose to the arm's forward kinematics, force arrows at the TCP, the path,
and the cell's URDF on /robot_description and as an attachment."""

from __future__ import annotations

import json
import math
import struct
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from mcap.reader import make_reader

from forceplan.service.analysis.cell_urdf import cell_urdf
from forceplan.service.analysis.recording_writer import SegmentWriter
from forceplan.service.analysis.telemetry import CycleRecord, Recorder, read_recording
from forceplan.service.config import load_experiment
from forceplan.service.core.kinematics import ArmKinematics
from forceplan.service.core.phases import task_frame

ROOT = Path(__file__).resolve().parents[2]
EXP1 = ROOT / "configs" / "exp1_rigid_circle.toml"
EXP2 = ROOT / "configs" / "exp2_cooperative_insertion.toml"
Q0 = np.array([-0.202065, 0.369854, 0.551979, 0.887995, 1.053626, -0.036075])
RATE = 250.0


def _meta(config: Path) -> dict[str, Any]:
    loaded = load_experiment(config)
    return {
        "experiment": loaded.experiment,
        "outer_rate_hz": 25.0,
        "arms": [arm.name for arm in loaded.cell.arms],
        "config_text": config.read_text(),
        "config_path": str(config),
    }


def _kinematics(config: Path, arm: str) -> ArmKinematics:
    loaded = load_experiment(config)
    a, tool = loaded.cell.arm(arm), loaded.cell.tool
    base = pin.SE3(pin.rpy.rpyToMatrix(*a.base_rpy), np.array(a.base_xyz))
    tcp = pin.SE3(pin.rpy.rpyToMatrix(*tool.tcp_rpy), np.array(tool.tcp_xyz))
    return ArmKinematics(loaded.urdf_path, base=base, tcp=tcp)


def _q(t: float) -> np.ndarray:
    q: np.ndarray = Q0 + 0.3 * np.sin(2.0 * math.pi * 0.5 * t + np.arange(6))
    return q


def _record(kin: ArmKinematics, arm: str, k: int) -> CycleRecord:
    t = 1.0 + k / RATE
    q = _q(t)
    x = kin.tcp_pose(q).translation.tolist()
    return CycleRecord(
        t=t, arm=arm, state="track" if k > 100 else "approach", q=q.tolist(), q_d=q.tolist(),
        x=x, x_0=x, x_d=x, f=[1.0, 0.0, 10.0], f_d=[0.0, 0.0, 10.0], e_f=[-1.0, 0.0, 0.0],
        x_f=[0.0] * 3, outer=k % 10 == 0, latency_s=1e-4,
    )  # fmt: skip


def _write(path: Path, config: Path, seconds: float, *, inline: bool = True) -> None:
    arms = _meta(config)["arms"]
    kins = {arm: _kinematics(config, arm) for arm in arms}
    with Recorder(path, meta=_meta(config), inline=inline, on_full="block") as rec:
        for k in range(int(seconds * RATE)):
            for arm in arms:
                rec.write_cycle(_record(kins[arm], arm, k))


def _messages(path: Path) -> tuple[dict[str, Any], dict[str, list[tuple[int, bytes]]]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        channels = {
            c.topic: (summary.schemas[c.schema_id], c.message_encoding)
            for c in summary.channels.values()
        }
        out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        for _schema, channel, message in reader.iter_messages():
            out[channel.topic].append((message.log_time, message.data))
    return channels, out


def _compose(transforms: list[dict[str, Any]], child: str) -> pin.SE3:
    """The placement of ``child`` in ``world``, through the transforms' parents."""
    by_child = {tf["child_frame_id"]: tf for tf in transforms}
    placement = pin.SE3.Identity()
    while child != "world":
        tf = by_child[child]
        tr, ro = tf["translation"], tf["rotation"]
        quat = pin.Quaternion(ro["w"], ro["x"], ro["y"], ro["z"])
        step = pin.SE3(quat.toRotationMatrix(), np.array([tr["x"], tr["y"], tr["z"]]))
        placement = step * placement
        child = tf["parent_frame_id"]
    return placement


def test_the_channels_carry_foxglove_schemas_and_the_transforms_match_fk(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path, EXP1, 2.0)
    channels, messages = _messages(path)
    for topic in ("/tf", "/rob1/force", "/rob1/path", "/cell/surface"):
        schema, encoding = channels[topic]
        assert (schema.encoding, encoding) == ("jsonschema", "json")
        expected = "foxglove.FrameTransforms" if topic == "/tf" else "foxglove.SceneUpdate"
        assert schema.name == expected
        assert json.loads(schema.data)["title"] == expected
    schema, encoding = channels["/robot_description"]
    assert (schema.name, schema.encoding, encoding) == ("std_msgs/String", "ros1msg", "ros1")
    assert 45 <= len(messages["/tf"]) <= 51  # 2 s at 25 Hz
    assert 2 <= len(messages["/rob1/path"]) <= 3  # 1 Hz
    kin = _kinematics(EXP1, "rob1")
    for log_time, data in messages["/tf"]:
        transforms = json.loads(data)["transforms"]
        t = log_time * 1e-9
        stamp = transforms[0]["timestamp"]
        assert stamp["sec"] + stamp["nsec"] * 1e-9 == pytest.approx(t, abs=1e-9)
        for child, want in (
            ("rob1/tool0", kin.tool0_pose(_q(t))),
            ("rob1/tcp", kin.tcp_pose(_q(t))),
        ):
            got = _compose(transforms, child)
            assert np.abs(got.translation - want.translation).max() < 1e-5
            assert np.abs(got.rotation - want.rotation).max() < 1e-5


def test_every_urdf_link_is_a_transformed_frame_and_the_urdf_loads(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path, EXP1, 0.2)
    _channels, messages = _messages(path)
    ((_, raw),) = messages["/robot_description"]
    (size,) = struct.unpack_from("<I", raw)
    urdf = raw[4 : 4 + size].decode()
    model = pin.buildModelFromXML(urdf)
    assert model.nq == 6
    links = {frame.name for frame in model.frames if frame.type == pin.FrameType.BODY}
    children = {tf["child_frame_id"] for tf in json.loads(messages["/tf"][0][1])["transforms"]}
    assert links - {"world"} <= children
    with open(path, "rb") as f:
        attachments = list(make_reader(f).iter_attachments())
    assert [(a.name, a.media_type) for a in attachments] == [("cell.urdf", "application/xml")]
    assert attachments[0].data.decode() == urdf


def test_the_force_arrow_ends_at_the_tcp_along_the_push(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path, EXP1, 0.5)
    _channels, messages = _messages(path)
    log_time, data = messages["/rob1/force"][-1]
    measured, desired = json.loads(data)["entities"][0]["arrows"]
    normal = np.array(load_experiment(EXP1).cell.surface.normal)  # type: ignore[union-attr]
    push = task_frame(normal) @ np.array([1.0, 0.0, 10.0])
    pose = measured["pose"]
    ro = pose["orientation"]
    along = pin.Quaternion(ro["w"], ro["x"], ro["y"], ro["z"]).toRotationMatrix()[:, 0]
    assert along == pytest.approx(push / np.linalg.norm(push), abs=1e-5)
    length = measured["shaft_length"] + measured["head_length"]
    assert length == pytest.approx(0.01 * np.linalg.norm(push), abs=1e-5)  # 1 cm per N
    tail = np.array([pose["position"][k] for k in "xyz"])
    tcp = _kinematics(EXP1, "rob1").tcp_pose(_q(log_time * 1e-9)).translation
    assert tail + length * along == pytest.approx(tcp, abs=1e-5)
    assert desired["shaft_length"] + desired["head_length"] == pytest.approx(0.1, abs=1e-5)


def test_the_path_holds_the_tcp_and_the_nominal_in_contact(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path, EXP1, 2.0)
    _channels, messages = _messages(path)
    measured, nominal = json.loads(messages["/rob1/path"][-1][1])["entities"][0]["lines"]
    points = np.array([[p[k] for k in "xyz"] for p in measured["points"]])
    assert len(points) > 20
    assert np.linalg.norm(np.diff(points, axis=0), axis=1).min() >= 0.001 - 1e-6  # 1 mm apart
    assert len(nominal["points"]) < len(points)  # in contact only (from k > 100)


def test_two_arms_have_their_own_prefixed_frames_and_no_force_arrows(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path, EXP2, 0.2)
    channels, messages = _messages(path)
    assert "/rob1/force" not in channels  # a cooperative task: forces are not in a surface frame
    bases = {}
    for _t, data in messages["/tf"]:
        for tf in json.loads(data)["transforms"]:
            if tf["parent_frame_id"] == "world":
                bases[tf["child_frame_id"]] = [tf["translation"][k] for k in "xyz"]
    cell = load_experiment(EXP2).cell
    assert bases == {f"{a.name}/base_link": pytest.approx(list(a.base_xyz)) for a in cell.arms}
    assert (
        cell_urdf(cell, (ROOT / "configs/robots/irb2400.urdf").read_text()).count("<joint ")
        == 2 * 10
    )


def test_the_report_reads_past_the_viewer_channels(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path, EXP1, 1.0, inline=False)  # the writer process, as the daemon runs it
    recording = read_recording(path)
    assert recording.damage is None and recording.complete
    assert len(recording.cycles["rob1"].t) == 250
    _channels, messages = _messages(path)
    assert len(messages["/tf"]) >= 20


def test_without_an_experiment_file_or_with_a_broken_one_there_are_no_viewer_channels(
    tmp_path: Path,
) -> None:
    plain = tmp_path / "plain.mcap"
    with Recorder(plain, meta={"experiment": "x"}, inline=True) as rec:
        rec.write_cycle(_record(_kinematics(EXP1, "rob1"), "rob1", 0))
    topics = set(_messages(plain)[0])
    assert "/rob1/cycle" in topics and not topics & {"/tf", "/robot_description", "/rob1/force"}
    broken = {**_meta(EXP1), "config_text": EXP1.read_text().replace("robots/irb2400", "no/such")}
    writer = SegmentWriter(tmp_path / "broken.mcap", now=0.0)
    writer.handle(ord("M"), json.dumps(broken).encode(), 0.0)
    assert writer.scene is None and writer.scene_problem is not None
    assert "no viewer channels" in writer.scene_problem and "no/such" in writer.scene_problem
    writer.close()


def test_every_segment_opens_with_the_urdf(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    kin = _kinematics(EXP1, "rob1")
    with Recorder(path, meta=_meta(EXP1), inline=True) as rec:
        for k in range(100):
            rec.write_cycle(_record(kin, "rob1", k))
            if k == 49:
                rec.rotate("test")
    for segment in (path, tmp_path / "run-001.mcap"):
        channels, messages = _messages(segment)
        assert len(messages["/robot_description"]) == 1 and "/tf" in channels, segment
        with open(segment, "rb") as f:
            assert [a.name for a in make_reader(f).iter_attachments()] == ["cell.urdf"]


def test_the_hand_built_json_is_what_json_dumps_writes(tmp_path: Path) -> None:
    """/tf and the arrows are built from pre-encoded fragments: each message must be the very
    bytes json.dumps gives for its values (compact, in order, floats as repr, no NaN), with
    at most 7 decimals (positions to the µm, quaternions to 1e-7)."""
    path = tmp_path / "run.mcap"
    _write(path, EXP1, 2.0)
    _, messages = _messages(path)
    for topic in ("/tf", "/rob1/force", "/rob1/path"):
        assert messages[topic], topic
        for _t, data in messages[topic]:
            value = json.loads(data)
            assert json.dumps(value, separators=(",", ":"), allow_nan=False).encode() == data
    for _t, data in messages["/tf"]:
        for tf in json.loads(data)["transforms"]:
            for number in [*tf["translation"].values(), *tf["rotation"].values()]:
                assert round(number, 7) == number
