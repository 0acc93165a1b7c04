"""Helpers for the zenoh integration tests: test-only PKI (openssl), and credentials/router
configs built from deploy/zenoh-router.json5. Processes and ports come from `tests.harness`."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from forceplan.service.remote.client import ControlClient
from tests.harness import free_port, spawn_module, stop

__all__ = [
    "DEPLOY_ROUTER",
    "PASSWORDS",
    "ROOT",
    "answering",
    "free_port",
    "last_json",
    "make_pki",
    "spawn",
    "stop",
    "write_client_config",
    "write_router_config",
]

ROOT = Path(__file__).resolve().parents[2]
DEPLOY_ROUTER = ROOT / "deploy" / "zenoh-router.json5"
PASSWORDS = {
    "operator": "op-test-pw",
    "observer": "ob-test-pw",
    "planner": "pl-test-pw",
    "forceplan-daemon": "daemon-test-pw",
    "forceplan-robot": "robot-test-pw",
}


spawn = spawn_module  # the name these tests have always used


def answering(client: ControlClient, timeout: float = 15.0) -> ControlClient:
    """Wait until the daemon answers this session's status call. A new session's first query
    can reach the router before the daemon's queryable is routed to it, and then gets no reply:
    a refusal seen that early would prove nothing, and a right would look missing."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.status(timeout=1.0)["ok"] is True:
            return client
    raise AssertionError(f"no status reply from the daemon within {timeout:g} s")


def last_json(out: str) -> dict[str, object]:
    lines = [line for line in out.splitlines() if line.startswith("{")]
    assert lines, f"no JSON line in {out!r}"
    result: dict[str, object] = json.loads(lines[-1])
    return result


def write_router_config(tmp: Path) -> Path:
    """The shipped router config with a test credentials file (and nothing else changed)."""
    credentials = tmp / "credentials.txt"
    credentials.write_text("".join(f"{u}:{p}\n" for u, p in PASSWORDS.items()))
    text = DEPLOY_ROUTER.read_text().replace(
        "/etc/forceplan/zenoh-credentials.txt", str(credentials)
    )
    path = tmp / "router.json5"
    path.write_text(text)
    return path


def write_client_config(tmp: Path, name: str, body: dict[str, object]) -> Path:
    path = tmp / f"{name}.json5"
    path.write_text(json.dumps(body))
    return path


def make_pki(tmp: Path, names: Sequence[str]) -> Path | None:
    """A throw-away test CA and certificates (CN=name, SAN 127.0.0.1) under tmp/pki; None
    without openssl. Private keys live only in the test's tmp directory."""
    openssl = shutil.which("openssl")
    if openssl is None:
        return None
    pki = tmp / "pki"
    pki.mkdir()

    def run(*args: str) -> None:
        subprocess.run([openssl, *args], cwd=pki, check=True, capture_output=True)

    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    run("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "1",
        "-subj", "/CN=forceplan-test-ca")  # fmt: skip
    (pki / "ext.cnf").write_text(
        "subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n"
        "extendedKeyUsage=serverAuth,clientAuth\n"
    )
    for name in names:
        run("req", *ec, "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}")
        sign = ["-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-extfile", "ext.cnf"]
        run("x509", "-req", "-in", f"{name}.csr", *sign, "-out", f"{name}.pem", "-days", "1")
    return pki
