"""A run's output folder: claimed by one run at a time, and left behind only if the run started.

The claim is an exclusive `flock` on a lock file in the folder (the kernel drops it when the
process dies, even by SIGKILL). A folder that already holds a recording is refused, so two runs
never write one `run.mcap`. The demo claims the folder for itself and its daemon: the daemon
inherits the locked descriptor (its number in `FORCEPLAN_RUN_LOCK_FD`) and shares the claim.
A run that never recorded a robot cycle removes what it created (no empty folders in runs/).
"""

from __future__ import annotations

import fcntl
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from forceplan.service.errors import UserError

log = logging.getLogger("forceplan.rundir")

LOCK_NAME = ".forceplan.lock"
LOCK_FD_ENV = "FORCEPLAN_RUN_LOCK_FD"
RECORDING = "run.mcap"
# Files a run writes; only these are removed with a run that never started.
RUN_FILES = (RECORDING, "daemon.log", "sim.log", "sim_truth.npz", "sim_truth.json", LOCK_NAME)
FILLED_BY = (RECORDING, "metrics.json")


class RunDir:
    """A claimed folder. `started` decides, on release, whether the folder stays."""

    def __init__(self, path: Path, fd: int, *, created: bool, inherited: bool) -> None:
        self.path = path
        self.fd = fd
        self.created = created
        self.inherited = inherited
        self.started = True
        # Only what this claim created is removed with a run that never started.
        self._ours = [name for name in RUN_FILES if not (path / name).exists() or name == LOCK_NAME]

    def keep_if_started(self, *, quiet: bool = False) -> bool:
        """After the daemon: a recording without a single robot cycle is no run; drop it."""
        from forceplan.service.analysis.reading import has_cycles

        recording = self.path / RECORDING
        self.started = recording.is_file() and has_cycles(recording)
        if not self.started:
            with suppress(FileNotFoundError):
                recording.unlink()
            if not quiet:
                log.info("no robot cycle was recorded: nothing kept in %s", self.path)
        return self.started

    def release(self) -> None:
        if self.inherited:  # the parent that claimed the folder releases it
            return
        if not self.started:
            for name in self._ours:
                with suppress(FileNotFoundError):
                    (self.path / name).unlink()
            if self.created:
                with suppress(OSError):  # not empty: something else is in it, keep it
                    self.path.rmdir()
        else:
            with suppress(FileNotFoundError):
                (self.path / LOCK_NAME).unlink()
        os.close(self.fd)


@contextmanager
def claim_run_dir(path: Path, *, purpose: str = "run") -> Iterator[RunDir]:
    """Claim `path` for one run (created if needed); raises UserError if it is taken."""
    run_dir = _inherited(path) or _claim(path, purpose)
    try:
        yield run_dir
    except BaseException:
        with suppress(Exception):  # the error being raised matters more than this check
            run_dir.keep_if_started(quiet=True)
        raise
    finally:
        run_dir.release()


def _claim(path: Path, purpose: str) -> RunDir:
    if path.exists() and not path.is_dir():
        raise UserError(f"{path}: exists and is not a folder", "choose another --out")
    created = not path.exists()
    path.mkdir(parents=True, exist_ok=True)
    fd = os.open(path / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        owner = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise UserError(
            f"{path} is in use by another run (pid {owner})", "choose another --out"
        ) from None
    filled = [name for name in FILLED_BY if (path / name).exists()]
    if filled:
        os.close(fd)
        raise UserError(
            f"{path} already holds a run ({', '.join(filled)})",
            f"choose another --out for this {purpose}, or remove the folder",
        )
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return RunDir(path, fd, created=created, inherited=False)


def _inherited(path: Path) -> RunDir | None:
    """The claim of the parent (the demo), when it handed us its locked descriptor."""
    text = os.environ.get(LOCK_FD_ENV)
    if not text or not text.isdigit():
        return None
    fd = int(text)
    try:
        ours = os.fstat(fd)
        lock = os.stat(path / LOCK_NAME)
    except OSError:
        return None
    if (ours.st_dev, ours.st_ino) != (lock.st_dev, lock.st_ino):
        return None
    return RunDir(path, fd, created=False, inherited=True)
