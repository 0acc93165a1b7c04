"""Access control through the shipped router config: only operators command, observers watch,
no credentials no session; over user/password and over mutual TLS (test-only PKI)."""

from __future__ import annotations

import asyncio
import json
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from forceplan.adapters.egm.messages import RobotFeedback
from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh.config import SessionSettings, open_session
from forceplan.adapters.zenoh.robot_codec import decode_target, encode_feedback
from forceplan.service.core.robot import ArmTarget
from forceplan.service.remote.client import ControlClient, StateWatcher
from forceplan.service.runtime.links import LinkSettings, make_link
from tests.integration.zenoh_procs import (
    PASSWORDS,
    answering,
    free_port,
    last_json,
    make_pki,
    spawn,
    stop,
    write_client_config,
    write_router_config,
)

pytestmark = pytest.mark.integration
COMMANDS = ("start", "stop", "pause", "resume", "tare")


def _try_to_command(session: zenoh.Session) -> list[dict[str, object]]:
    client = answering(ControlClient(session, "cell1"))  # observers may ask for status
    replies = [client.call(name, timeout=1.0) for name in COMMANDS]
    replies.append(client.call("set_force", {"newtons": 3.0}, timeout=1.0))
    replies.append(client.call("load_task", {"toml": "x = 1"}, timeout=1.0))
    return replies


def _watch_some(session: zenoh.Session) -> int:
    with StateWatcher(session, "cell1") as watcher:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            streams = watcher.snapshot()
            if streams.get("rob1") and streams["rob1"].received >= 10 and watcher.daemon_alive():
                return streams["rob1"].received
            time.sleep(0.05)
    return 0


@pytest.fixture
def secured(tmp_path: Path) -> Iterator[str]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = write_router_config(tmp_path)
    router = spawn(
        [
            "forceplan.service.remote.cli_zenoh",
            "router",
            "--listen",
            endpoint,
            "--config",
            str(config),
        ]
    )
    yield endpoint
    stop(router)


def _daemon(endpoint: str, *auth: str) -> subprocess.Popen[str]:
    return spawn(["bench.bench_zenoh_service", "--connect", endpoint, "--rate", "50", *auth])


def _login(endpoint: str, user: str) -> SessionSettings:
    return SessionSettings(connect=[endpoint], user=user, password=PASSWORDS[user])


def test_usrpwd_observer_watches_but_cannot_command(secured: str) -> None:
    daemon = _daemon(
        secured, "--user", "forceplan-daemon", "--password", PASSWORDS["forceplan-daemon"]
    )
    try:
        with open_session(_login(secured, "observer")) as observer:
            assert _watch_some(observer) >= 10
            replies = _try_to_command(observer)
            assert all(r["ok"] is False and r["code"] == "no_reply" for r in replies), replies
            # observers may ask for status (read-only)
            assert ControlClient(observer, "cell1").status()["ok"] is True
        with open_session(_login(secured, "operator")) as operator:
            client = answering(ControlClient(operator, "cell1"))
            assert client.status()["status"]["calls"] == []  # nothing the observer tried
            assert client.call("start")["ok"] is True
            assert _watch_some(operator) >= 10
    finally:
        out = stop(daemon)
    assert last_json(out)["calls"] == [["start_task", None]]


def test_loading_a_task_and_starting_it_are_separate_rights(secured: str) -> None:
    daemon = _daemon(
        secured, "--user", "forceplan-daemon", "--password", PASSWORDS["forceplan-daemon"]
    )
    try:
        with open_session(_login(secured, "planner")) as planner:
            client = answering(ControlClient(planner, "cell1"))
            loaded = client.call("load_task", {"toml": "[task]"}, timeout=2.0)
            assert loaded["ok"] is True, loaded
            for name in ("start", "stop", "tare"):
                assert client.call(name, timeout=1.0)["code"] == "no_reply", name
        with open_session(_login(secured, "operator")) as operator:
            client = answering(ControlClient(operator, "cell1"))
            refused = client.call("load_task", {"toml": "[task]"}, timeout=1.0)
            assert refused["code"] == "no_reply"
            started = client.call("start", timeout=2.0)
            assert started["ok"] is True, started
    finally:
        out = stop(daemon)
    assert last_json(out)["calls"] == [["load_task", 6], ["start_task", None]]


def test_usrpwd_without_or_with_wrong_credentials_gets_no_session(secured: str) -> None:
    daemon = _daemon(
        secured, "--user", "forceplan-daemon", "--password", PASSWORDS["forceplan-daemon"]
    )
    try:
        for settings in (
            SessionSettings(connect=[secured]),
            SessionSettings(connect=[secured], user="operator", password="guess"),
            SessionSettings(connect=[secured], user="mallory", password="x"),
        ):
            with pytest.raises(zenoh.ZError):
                open_session(settings)
    finally:
        out = stop(daemon)
    assert last_json(out)["calls"] == []


def test_mutual_tls_roles_by_certificate_name(tmp_path: Path) -> None:
    pki = make_pki(tmp_path, ["router", "operator", "observer", "forceplan-daemon"])
    if pki is None:
        pytest.skip("openssl not available to make a test PKI")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    tls = {
        "root_ca_certificate": str(pki / "ca.pem"),
        "listen_certificate": str(pki / "router.pem"),
        "listen_private_key": str(pki / "router.key"),
        "enable_mtls": True,
    }
    no_usrpwd = {"user": None, "password": None, "dictionary_file": None}
    # The shipped ACL (roles also by cert_common_names), mTLS instead of user/password.
    router_args = ["--config", str(write_router_config(tmp_path))]
    router_args += ["--cfg", f"transport/link/tls:{json.dumps(tls)}"]
    router_args += ["--cfg", f"transport/auth/usrpwd:{json.dumps(no_usrpwd)}"]
    router = spawn(
        ["forceplan.service.remote.cli_zenoh", "router", "--listen", endpoint, *router_args]
    )

    def identity(name: str) -> Path:
        tls = {"root_ca_certificate": str(pki / "ca.pem"), "enable_mtls": True,
               "connect_certificate": str(pki / f"{name}.pem"),
               "connect_private_key": str(pki / f"{name}.key")}  # fmt: skip
        return write_client_config(tmp_path, name, {"transport": {"link": {"tls": tls}}})

    try:
        daemon = _daemon(endpoint, "--config", str(identity("forceplan-daemon")))
        try:
            with open_session(
                SessionSettings(connect=[endpoint], config_path=identity("observer"))
            ) as s:
                assert _watch_some(s) >= 10
                assert all(r["code"] == "no_reply" for r in _try_to_command(s))
            anonymous = tmp_path / "anonymous.json5"
            anonymous.write_text(
                '{transport: {link: {tls: {root_ca_certificate: "%s"}}}}' % (pki / "ca.pem")
            )
            with pytest.raises(zenoh.ZError):
                open_session(SessionSettings(connect=[endpoint], config_path=anonymous))
            with open_session(
                SessionSettings(connect=[endpoint], config_path=identity("operator"))
            ) as s:
                assert answering(ControlClient(s, "cell1")).set_force(4.0)["ok"] is True
        finally:
            out = stop(daemon)
        assert last_json(out)["calls"] == [["set_force", 4.0]]
    finally:
        stop(router)


async def test_robot_link_through_the_secured_router(secured: str, tmp_path: Path) -> None:
    """Robot and daemon roles carry the link through the ACL; an observer cannot inject."""
    password = PASSWORDS["forceplan-daemon"]
    usrpwd = {"user": "forceplan-daemon", "password": password}
    auth: dict[str, object] = {"transport": {"auth": {"usrpwd": usrpwd}}}
    config = write_client_config(tmp_path, "daemon", auth)
    settings = LinkSettings("cell1", "rob1", "127.0.0.1", 0, (secured,), str(config))
    link = make_link("zenoh", settings)
    await link.open()
    targets: list[bytes] = []
    feedback_key, target_key = keys.feedback_key("cell1", "rob1"), keys.target_key("cell1", "rob1")
    try:
        with open_session(_login(secured, "observer")) as observer:
            intruder = observer.declare_publisher(feedback_key)
            for seqno in range(50):
                intruder.put(encode_feedback(_feedback(seqno)))
                await asyncio.sleep(0.01)
            assert await link.next_state(0.3) is None, "observer injected robot feedback"
        with open_session(_login(secured, "forceplan-robot")) as robot:
            publisher = robot.declare_publisher(feedback_key)
            robot.declare_subscriber(target_key, lambda s: targets.append(s.payload.to_bytes()))
            feedback = None
            for seqno in range(300):
                publisher.put(encode_feedback(_feedback(seqno)))
                feedback = await link.next_state(0.02)
                if feedback is not None:
                    break
            assert feedback is not None, "robot feedback did not pass the router"
            for _ in range(100):
                assert link.send(
                    ArmTarget(np.full(6, 0.3), None, np.zeros(3), np.array([1.0, 0, 0, 0]), None)
                )
                await asyncio.sleep(0.05)
                if targets:
                    break
            assert targets and decode_target(targets[-1]).joints is not None
    finally:
        await link.close()


def _feedback(seqno: int) -> RobotFeedback:
    return RobotFeedback(seqno=seqno, time_ms=None, joints=np.zeros(6))


def _joint_target(angle: float) -> ArmTarget:
    return ArmTarget(np.full(6, angle), None, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), None)
