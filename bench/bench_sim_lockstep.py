"""Lockstep speed of the sim on experiment 1's world with a minimal echo client.

    .venv/bin/python bench/bench_sim_lockstep.py [--seconds 20] [--config ...]

Spawns `python -m sim_robot CONFIG --lockstep --duration S` as a separate process, answers each
feedback with its own joints (planned.joints, degrees on the wire) over real loopback UDP, and
reports simulated seconds per wall second.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from adapters.egm import egm_pb2 as pb  # noqa: E402
from sim_robot.probe import EgmProbe, spawn_sim  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--config", default=str(ROOT / "configs" / "exp1_rigid_circle.toml"))
    args = ap.parse_args()
    with EgmProbe() as probe:
        proc = spawn_sim(args.config, probe.port, "--lockstep", "--duration", str(args.seconds))
        # minimal echo client: raw protobuf, planned.joints = feedBack.joints (degrees both)
        sock = probe.sock
        sock.settimeout(5.0)
        n = 0
        t0 = time.monotonic()
        first_tm = last_tm = None
        msg = pb.EgmRobot()
        out = pb.EgmSensor()
        out.header.mtype = pb.EgmHeader.MSGTYPE_CORRECTION
        while True:
            try:
                data, addr = sock.recvfrom(65536)
            except TimeoutError:
                break
            msg.ParseFromString(data)
            if first_tm is None:
                first_tm = msg.header.tm
            last_tm = msg.header.tm
            out.header.seqno = n
            del out.planned.joints.joints[:]
            out.planned.joints.joints.extend(msg.feedBack.joints.joints)
            sock.sendto(out.SerializeToString(), addr)
            n += 1
        wall = time.monotonic() - t0 - 5.0  # the final recv timed out
        text, _ = proc.communicate(timeout=30)
    sim_s = ((last_tm or 0) - (first_tm or 0)) / 1000.0
    print(text.strip().splitlines()[-1])
    print(
        f"cycles {n}, simulated {sim_s:.2f} s in {wall:.2f} s wall: {sim_s / wall:.1f}x real time"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
