"""A run's folder: one run at a time (a lock), refused once filled, gone if the run never
started, and shared with the daemon the demo starts."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from forceplan.service.errors import UserError
from forceplan.service.rundir import LOCK_FD_ENV, LOCK_NAME, claim_run_dir


def test_a_second_claim_is_refused_while_the_first_holds(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with claim_run_dir(out) as first:
        first.started = True
        taken = f"in use by another run \\(pid {os.getpid()}\\)"
        with pytest.raises(UserError, match=taken), claim_run_dir(out):
            pass
    assert not (out / LOCK_NAME).exists()
    with claim_run_dir(out):  # free again
        pass


def test_a_folder_holding_a_run_is_refused(tmp_path: Path) -> None:
    (tmp_path / "run.mcap").write_bytes(b"earlier")
    with pytest.raises(UserError, match="already holds a run"), claim_run_dir(tmp_path):
        pass
    assert (tmp_path / "run.mcap").read_bytes() == b"earlier"


def test_a_run_that_fails_before_recording_removes_what_it_created(tmp_path: Path) -> None:
    out = tmp_path / "runs" / "x"
    with pytest.raises(RuntimeError), claim_run_dir(out):
        (out / "daemon.log").write_text("the daemon said no\n")
        raise RuntimeError("failed to start")
    assert not out.exists()


def test_a_folder_that_was_there_keeps_what_was_in_it(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "daemon.log").write_text("an older log")
    with claim_run_dir(tmp_path) as run_dir:
        (tmp_path / "run.mcap").write_bytes(b"\x89MCAP0\r\n")  # a recording with no cycle
        assert not run_dir.keep_if_started()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["daemon.log", "notes.txt"]


def test_the_demos_daemon_shares_the_claim(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with claim_run_dir(tmp_path) as demo:
        monkeypatch.setenv(LOCK_FD_ENV, str(demo.fd))  # what the daemon finds in its env
        with claim_run_dir(tmp_path) as daemon:
            assert daemon.inherited
        monkeypatch.setenv(LOCK_FD_ENV, "99999")  # a stale number is no claim
        with pytest.raises(UserError, match="in use"), claim_run_dir(tmp_path):
            pass
