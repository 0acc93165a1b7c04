"""The sim as a separate process over real loopback UDP (`python -m forceplan.sim_robot ...`).

Each test binds a port (the service's side), starts the sim pointed at it (lockstep unless the
test is about wall-clock behaviour), and plays the sensor with `tests.harness.EgmProbe`.
The sim runs the ideal world (`--ideal-world`): the hand calculations use the drawing's plane
and no EGM dead time.
"""

from __future__ import annotations

import math
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from forceplan.adapters.egm import MciState, MotorState, RobotFeedback
from forceplan.adapters.egm import egm_pb2 as pb
from forceplan.sim_robot.scenarios import write_config
from tests.harness import EgmProbe, spawn_sim

pytestmark = pytest.mark.integration

A = math.radians(43.5)
NORMAL = np.array([0.0, -math.sin(A), math.cos(A)])
POINT = np.array([0.90, 0.0, 0.50])
TIP_R = 0.005


class Sim:
    def __init__(self, tmp: Path, overrides: dict[str, Any] | None, *args: str) -> None:
        self.cfg = write_config(tmp / "cell.toml", overrides)
        self.probe = EgmProbe()
        self.proc = spawn_sim(self.cfg, self.probe.port, "--ideal-world", *args)

    def first(self) -> RobotFeedback:
        fb = self.probe.recv(timeout=10.0)
        assert fb is not None, "no feedback from the sim"
        return fb

    def next(self) -> RobotFeedback:
        fb = self.probe.recv(timeout=10.0)
        assert fb is not None, "the sim stopped sending"
        return fb

    def finish(self) -> str:
        self.proc.send_signal(signal.SIGTERM)
        out, err = self.proc.communicate(timeout=30)
        assert self.proc.returncode == 0, err
        return out

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
        self.probe.close()


@pytest.fixture
def make_sim(tmp_path: Path) -> Iterator[Any]:
    sims: list[Sim] = []

    def make(overrides: dict[str, Any] | None = None, *args: str) -> Sim:
        sim = Sim(tmp_path, overrides, *args)
        sims.append(sim)
        return sim

    yield make
    for s in sims:
        s.close()


def _gap(fb: RobotFeedback) -> float:
    """Tip sphere's distance from the exp1 plane, from the TCP pose in the feedback."""
    assert fb.tcp_position is not None and fb.tcp_quaternion is not None
    w, x, y, z = fb.tcp_quaternion
    z_tool = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    return float(NORMAL @ (fb.tcp_position - TIP_R * z_tool - POINT)) - TIP_R


def test_echo_keeps_the_arm_still_for_60_s(make_sim: Any) -> None:
    sim = make_sim(None, "--lockstep", "--duration", "60")
    fb0 = sim.first()
    assert fb0.seqno == 0 and fb0.time_ms == 0
    assert fb0.motor_state == MotorState.ON and fb0.mci_state == MciState.RUNNING
    fb = fb0
    n = 0
    while True:
        sim.probe.send(joints=fb.joints)
        nxt = sim.probe.recv(timeout=5.0)
        if nxt is None:
            break
        assert nxt.seqno == fb.seqno + 1 and nxt.time_ms == (fb.time_ms or 0) + 4
        fb = nxt
        n += 1
    assert n == 15000
    assert fb.tcp_position is not None and fb0.tcp_position is not None
    drift = float(np.linalg.norm(fb.tcp_position - fb0.tcp_position))
    assert drift < 1e-5, f"drift {drift * 1e3:.6f} mm"
    sim.proc.communicate(timeout=30)
    assert sim.proc.returncode == 0


def test_streamed_joint_trajectory_is_followed(make_sim: Any) -> None:
    """q_d(t) = q0 + a sin(2π 0.5 t) with speed references, on the robot's clock (tm)."""
    sim = make_sim({"sim": {"contact": {"kind": "none"}}}, "--lockstep")  # free space
    fb = sim.first()
    q0 = fb.joints.copy()
    amp = np.array([0.05, 0.04, 0.04, 0.1, 0.1, 0.1])
    w = 2 * math.pi * 0.5

    def qd(t: float) -> tuple[np.ndarray, np.ndarray]:
        s = min(1.0, max(0.0, t - 0.5))  # start after the 0.5 s ramp-in, amplitude ramp 1 s
        ds = 1.0 if 0.5 < t < 1.5 else 0.0
        return q0 + amp * s * np.sin(w * t), amp * (s * w * np.cos(w * t) + ds * np.sin(w * t))

    ts, qs = [], []
    while (fb.time_ms or 0) < 6000:
        t = (fb.time_ms or 0) / 1000.0
        ts.append(t)
        qs.append(fb.joints.copy())
        q, dq = qd(t + 0.004)  # the target for the next cycle
        sim.probe.send(joints=q, joint_speeds=dq)
        fb = sim.next()
    t_arr = np.array(ts)
    q_arr = np.array(qs)
    sel = t_arr > 3.0
    best = (1e9, 0.0)
    for lag_ms in range(0, 60):
        ref = np.array([qd(t - lag_ms / 1000.0)[0] for t in t_arr[sel]])
        err = float(np.sqrt(np.mean((q_arr[sel] - ref) ** 2)))
        best = min(best, (err, lag_ms))
    err, lag = best
    # documented: 20 Hz reference filter (8 ms) + servo; the target is for t + 4 ms
    assert 4 <= lag <= 16, f"lag {lag} ms"
    assert err < 2e-4, f"rms residual {err} rad at lag {lag} ms"
    sim.finish()


def _press(sim: Sim, depth: float, seconds: float) -> list[RobotFeedback]:
    """Pose mode: put the TCP `depth` below the plane along -n, hold; returns all feedback."""
    fb = sim.first()
    assert fb.tcp_position is not None
    goal = fb.tcp_position - (_gap(fb) + depth) * NORMAL
    quat = fb.tcp_quaternion
    out = [fb]
    while (fb.time_ms or 0) < seconds * 1000:
        sim.probe.send(position=goal, quaternion=quat)
        fb = sim.next()
        out.append(fb)
    return out


def test_deformable_press_gives_the_model_force(make_sim: Any) -> None:
    k_f = 5000.0
    sim = make_sim({"sim": {"contact": {"kind": "deformable", "stiffness": k_f}}}, "--lockstep")
    fbs = _press(sim, 0.001, 8.0)
    free = np.mean([f.measured_force for f in fbs[:50] if f.measured_force is not None], axis=0)
    last = np.mean([f.measured_force for f in fbs[-100:] if f.measured_force is not None], axis=0)
    contact = last - free  # tool0 frame; the weight barely changes over 26 mm
    # hand calculation: F = K_f · δ = 5000 N/m · 0.001 m = 5.0 N, along the tool's -z
    assert float(np.linalg.norm(contact[:3])) == pytest.approx(k_f * 0.001, abs=0.1)
    assert contact[2] < -4.9
    assert fbs[-1].motor_state == MotorState.ON
    sim.finish()


def test_rigid_press_ends_in_a_protective_stop(make_sim: Any) -> None:
    sim = make_sim(None, "--lockstep")
    fbs = _press(sim, 0.003, 4.0)
    forces = [
        float(np.linalg.norm(f.measured_force[:3])) for f in fbs if f.measured_force is not None
    ]
    stopped = [f for f in fbs if f.motor_state == MotorState.OFF]
    assert stopped, f"no stop; max reading {max(forces):.1f} N"
    assert stopped[0].collision_triggered is True
    assert stopped[0].mci_state == MciState.ERROR
    assert 120.0 < max(forces) < 220.0
    sim.finish()


def test_comm_timeout_then_auto_restart(make_sim: Any) -> None:
    """Real time: stop answering; the session ends (MCI stopped), then restarts at seqno 0."""
    over = {"sim": {"comm_timeout_s": 0.3, "restart_delay_s": 0.3}}
    sim = make_sim(over)
    fb = sim.first()
    for _ in range(50):  # 0.2 s answering
        sim.probe.send(joints=fb.joints)
        fb = sim.next()
    assert fb.mci_state == MciState.RUNNING
    states = []
    for _ in range(250):  # 1 s silent
        fb = sim.next()
        states.append((fb.seqno, fb.mci_state))
    mci = [s for _, s in states]
    assert MciState.STOPPED in mci
    first_stop = mci.index(MciState.STOPPED)
    restart = [i for i, (seq, _) in enumerate(states) if seq == 0]
    assert restart and restart[0] > first_stop
    assert states[restart[0]][1] == MciState.RUNNING
    sim.finish()


def test_bad_input_is_counted_and_ignored(make_sim: Any) -> None:
    sim = make_sim(None, "--lockstep")
    fb0 = sim.first()
    nan = pb.EgmSensor()
    nan.header.seqno = 1
    nan.planned.joints.joints.extend([float("nan")] * 6)
    robot_msg = pb.EgmRobot()
    robot_msg.header.seqno = 7
    garbage = [b"\xff\xfe garbage", nan.SerializeToString(), robot_msg.SerializeToString(), b""]
    fb = fb0
    for i in range(100):
        sim.probe.raw(garbage[i % len(garbage)])
        fb = sim.next()
    assert fb.motor_state == MotorState.ON
    assert fb.tcp_position is not None and fb0.tcp_position is not None
    assert np.linalg.norm(fb.tcp_position - fb0.tcp_position) < 1e-5
    sim.probe.send(joints=fb.joints)  # still serving
    assert sim.next().seqno == fb.seqno + 1
    out = sim.finish()
    assert "drops {" in out and "drops {}" not in out


def test_out_of_bounds_target_ends_the_session(make_sim: Any) -> None:
    sim = make_sim(None, "--lockstep")
    fb = sim.first()
    bad = fb.joints.copy()
    bad[2] = 2.0  # beyond axis 3's upper limit (1.1345 rad)
    sim.probe.send(joints=bad)
    fb = sim.next()
    fb = sim.next()
    assert fb.mci_state == MciState.ERROR
    assert fb.motor_state == MotorState.ON
    sim.finish()


def test_lockstep_is_deterministic(make_sim: Any) -> None:
    runs = []
    for _ in range(2):
        sim = make_sim(None, "--lockstep", "--seed", "11")
        fb = sim.first()
        forces = []
        for _ in range(100):
            sim.probe.send(joints=fb.joints)
            fb = sim.next()
            assert fb.measured_force is not None
            forces.append(fb.measured_force)
        sim.finish()
        runs.append(np.array(forces))
    assert np.array_equal(runs[0], runs[1])


def test_lockstep_waits_for_a_stalled_sensor_and_not_for_a_silent_one(make_sim: Any) -> None:
    """A sensor that answered its last 10 cycles is waited for up to `lockstep_stall_s` (2 s):
    a 0.8 s stall (4x `lockstep_timeout_s`) changes nothing. One that goes silent costs that
    wait once, a short one for the next few cycles, then the sim keeps real time."""
    sim = make_sim(None, "--lockstep")
    fb = sim.first()
    for _ in range(20):
        sim.probe.send(joints=fb.joints)
        fb = sim.next()
    assert sim.probe.recv(timeout=0.8) is None, "the sim advanced without the reply"
    sim.probe.send(joints=fb.joints)
    after = sim.next()
    assert after.seqno == fb.seqno + 1
    silent_from = after.seqno
    assert sim.probe.recv(timeout=1.5) is None, "the sim did not wait for a sensor in a streak"
    later = [sim.probe.recv(timeout=5.0) for _ in range(100)]  # 2 s + 4 x 0.2 s, then 4 ms each
    assert all(fb is not None for fb in later), "a silent sensor stopped the sim"
    assert later[-1] is not None and later[-1].seqno >= silent_from + 100
    out = sim.finish()
    assert "lockstep timeouts 5," in out, out  # the silent sensor's 1 + 4, not the stall


def test_lockstep_gives_a_sensor_that_answers_now_and_then_only_the_short_wait(
    make_sim: Any,
) -> None:
    """A sensor answering every other cycle builds no streak: each unanswered cycle costs
    `lockstep_timeout_s` (0.2 s), not the stall wait."""
    sim = make_sim(None, "--lockstep")
    fb = sim.first()
    for k in range(12):
        if k % 2 == 0:
            sim.probe.send(joints=fb.joints)
        nxt = sim.probe.recv(timeout=1.0)
        assert nxt is not None, "the sim waited long for a sensor without a streak"
        fb = nxt
    sim.finish()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_exit_cleanly(make_sim: Any, sig: signal.Signals) -> None:
    sim = make_sim(None)
    sim.first()
    sim.proc.send_signal(sig)
    out, err = sim.proc.communicate(timeout=30)
    assert sim.proc.returncode == 0, err
    assert "stopped after" in out


def test_broken_config_is_refused(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "bad.toml", {"sim": {"motion": {"gain_k": 99.0}}})
    proc = subprocess.run(
        [".venv/bin/python", "-m", "forceplan.sim_robot", str(cfg)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert proc.returncode == 2
    assert "sim.motion.gain_k" in proc.stderr


def test_two_arms_two_channels_same_cycle() -> None:
    """Two arms, one process: each arm's feedback on its own port (PORT, PORT + 1), same tm;
    lockstep advances when both have answered."""
    from forceplan.sim_robot.scenarios import ROOT

    probes: list[EgmProbe] = []
    for _ in range(20):  # find two consecutive free ports
        p1 = EgmProbe()
        try:
            p2 = EgmProbe(port=p1.port + 1)
        except OSError:
            p1.close()
            continue
        probes = [p1, p2]
        break
    assert probes, "no two consecutive free UDP ports"
    cfg = ROOT / "configs" / "sim_two_arms.toml"
    proc = spawn_sim(cfg, probes[0].port, "--lockstep")
    try:
        fbs = [p.recv(timeout=10.0) for p in probes]
        for _ in range(50):
            assert all(f is not None for f in fbs)
            assert fbs[0] is not None and fbs[1] is not None
            assert fbs[0].time_ms == fbs[1].time_ms
            for p, f in zip(probes, fbs, strict=True):
                assert f is not None
                p.send(joints=f.joints)
            fbs = [p.recv(timeout=10.0) for p in probes]
        assert fbs[0] is not None and fbs[1] is not None
        assert fbs[0].time_ms == fbs[1].time_ms == 200
        assert fbs[0].tcp_position is not None and fbs[1].tcp_position is not None
        assert fbs[0].tcp_position[0] + fbs[1].tcp_position[0] == pytest.approx(1.8, abs=1e-6)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0
        assert "stopped after 50 cycles" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for p in probes:
            p.close()
