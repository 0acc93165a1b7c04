"""Helpers for the zenoh integration tests: free loopback ports, processes that print READY,
test-only PKI (openssl), and credentials/router configs built from deploy/zenoh-router.json5."""

from __future__ import annotations

import json
import os
import select
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEPLOY_ROUTER = ROOT / "deploy" / "zenoh-router.json5"
PASSWORDS = {
    "operator": "op-test-pw",
    "observer": "ob-test-pw",
    "planner": "pl-test-pw",
    "forceplan-daemon": "daemon-test-pw",
    "forceplan-robot": "robot-test-pw",
}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def spawn(args: Sequence[str], *, ready_timeout: float = 20.0) -> subprocess.Popen[str]:
    """Start `python -m <args>` in the repo and wait for its READY line."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    deadline = time.monotonic() + ready_timeout
    seen: list[str] = []
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.2)
        if ready:
            line = proc.stdout.readline()
            if not line:
                break
            seen.append(line)
            if line.startswith("READY"):
                return proc
        elif proc.poll() is not None:
            break
    stop(proc)
    raise RuntimeError(
        f"{args} not ready: {''.join(seen)} {proc.stderr.read() if proc.stderr else ''}"
    )


def stop(proc: subprocess.Popen[str], timeout: float = 10.0) -> str:
    """Terminate (SIGTERM, then SIGKILL) and return the rest of stdout."""
    if proc.poll() is None:
        proc.terminate()
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ""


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
