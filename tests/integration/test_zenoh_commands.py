"""Commands, watch and liveliness through a router, service in its own process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh.config import SessionSettings, open_session
from forceplan.adapters.zenoh.schemas import decode_reply
from forceplan.service.remote.client import ControlClient, StateWatcher
from tests.integration.zenoh_procs import ROOT, answering, free_port, last_json, spawn, stop

pytestmark = pytest.mark.integration


@pytest.fixture
def router() -> Iterator[str]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = spawn(["forceplan.service.remote.cli_zenoh", "router", "--listen", endpoint])
    yield endpoint
    stop(proc)


def _service(endpoint: str, *extra: str) -> subprocess.Popen[str]:
    return spawn(["bench.bench_zenoh_service", "--connect", endpoint, *extra])


def _wait(predicate: object, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if callable(predicate) and predicate():
            return True
        time.sleep(0.02)
    return False


def test_commands_round_trip_and_refusals(router: str) -> None:
    service = _service(router, "--rate", "0")
    try:
        with open_session(SessionSettings(connect=[router])) as session:
            client = answering(ControlClient(session, "cell1"))
            assert client.status()["status"]["state"] == "idle"
            assert client.call("start") == {"ok": True, "v": 1}
            again = client.call("start")
            assert again["ok"] is False and again["code"] == "rejected"
            assert "cannot start while track" in again["error"]
            too_much = client.set_force(80.0)
            assert too_much["code"] == "rejected" and "force limit" in too_much["error"]
            assert client.set_force(12.5)["ok"] is True

            unknown = client.call("explode")
            assert unknown["ok"] is False and "unknown command 'explode'" in unknown["error"]
            extra = client.call("set_force", {"newtons": 1.0, "ramp": 2})
            assert extra["ok"] is False and "ramp" in extra["error"]
            wrong = client.call("set_force", {"newtons": "lots"})
            assert wrong["ok"] is False and "newtons" in wrong["error"]
            key = keys.command_key("cell1", "tare")
            replies = list(session.get(key, payload=b"\xc1\xff", timeout=2.0))
            assert replies and replies[0].ok is not None, "malformed msgpack got no reply"
            assert "not msgpack" in decode_reply(replies[0].ok.payload.to_bytes())["error"]

            status = client.status()["status"]
            assert status["calls"] == [["start_task", None], ["set_force", 12.5]]
            assert status["force_desired"] == 12.5
    finally:
        out = stop(service)
    assert last_json(out)["calls"] == [["start_task", None], ["set_force", 12.5]]


def test_cli_client_commands(router: str) -> None:
    service = _service(router, "--rate", "0")
    base = [
        sys.executable,
        "-m",
        "forceplan.service.remote.cli_zenoh",
        "client",
        "--connect",
        router,
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def client(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*base, *args], cwd=ROOT, env=env, capture_output=True,
                              text=True, timeout=60)  # fmt: skip

    try:
        ok = client("--json", "set-force", "7")
        assert ok.returncode == 0, ok.stderr
        assert json.loads(ok.stdout) == {"ok": True, "v": 1}
        refused = client("--json", "resume")
        assert refused.returncode == 1
        assert "not paused" in json.loads(refused.stdout)["error"]
        # For people: one line naming the command and the daemon's reason.
        human = client("resume")
        assert human.returncode == 1
        assert human.stdout.startswith("resume: refused: not paused"), human.stdout
        accepted = client("set-force", "7")
        assert accepted.stdout.strip() == "set-force: accepted"
    finally:
        stop(service)


def test_cli_client_says_what_to_start_when_no_daemon_answers(router: str) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    result = subprocess.run(
        [sys.executable, "-m", "forceplan.service.cli", "client", "--connect", router,
         "--timeout", "0.5", "status"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1, result.stderr
    assert "no reply from cell 'cell1' within 0.5 s" in result.stderr
    assert f"forceplan run CONFIG --zenoh-connect {router}" in result.stderr


def test_killed_service_token_disappears_within_2s(router: str) -> None:
    with (
        open_session(SessionSettings(connect=[router])) as session,
        StateWatcher(session, "cell1") as watcher,
    ):
        service = _service(router, "--rate", "50")
        try:
            assert _wait(watcher.daemon_alive, 10.0), "daemon token never seen"
            service.send_signal(signal.SIGKILL)
            killed_at = time.monotonic()
            gone = _wait(lambda: not watcher.daemon_alive(), 5.0)
            elapsed = time.monotonic() - killed_at
        finally:
            stop(service)
        print(f"token gone {elapsed * 1000:.0f} ms after SIGKILL")
        assert gone and elapsed < 2.0


def test_watch_receives_every_state_the_publisher_sent(router: str) -> None:
    """Loss, not throughput: what the watcher received against what the publisher sent.

    The publisher numbers its states (`seq` = 0, 1, ... = its count of sent messages), so the
    watcher's window first_seq..last_seq is exactly what was sent while it listened, however
    fast a busy machine let the publisher go. Zenoh over loopback TCP is reliable: every one
    of them should arrive (measured: ratio 1.0); 0.99 leaves room for one in a hundred."""
    service = _service(router, "--rate", "250")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    try:
        watch = subprocess.run(
            [sys.executable, "-m", "forceplan.service.remote.cli_zenoh", "client",
             "--connect", router,
             "watch", "--duration", "5", "--count-only"],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    finally:
        out = stop(service)
    assert watch.returncode == 0, watch.stderr
    summary = json.loads(watch.stdout.strip().splitlines()[-1])
    print(summary)
    assert summary["daemon_alive"] is True
    arm = summary["arms"]["rob1"]
    sent = last_json(out)["sent"]
    assert isinstance(sent, int)
    window = arm["last_seq"] - arm["first_seq"] + 1  # what the publisher sent meanwhile
    assert arm["last_seq"] < sent  # the watcher saw no state the publisher did not send
    # A sample large enough for the ratio to mean something (not a rate: 50 is 4 % of what
    # 250 Hz gives in 5 s).
    assert window >= 50
    assert arm["received"] / window >= 0.99 and arm["ratio"] >= 0.99
    assert arm["missing"] == window - arm["received"]
    assert arm["bad"] == 0 and arm["out_of_order"] == 0
