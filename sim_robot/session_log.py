"""One arm's session changes for the sim's log, without repeating itself.

With no sensor answering, a session times out (comm_timeout) and restarts every couple of
seconds, forever. That cycle is logged once, then summarised every `period_s` of simulated
time; anything else (a sensor that answers, a real disconnect, a protective stop) is logged
as it happens and ends the summary. Time is passed in (simulated seconds).
"""

from __future__ import annotations

import logging

SUMMARY_PERIOD_S = 30.0


class SessionLog:
    def __init__(
        self, logger: logging.Logger, arm: str, period_s: float = SUMMARY_PERIOD_S
    ) -> None:
        self._log = logger
        self._arm = arm
        self._period = period_s
        self._idle = False  # the last session ended with no sensor message
        self._told = False  # the idle cycle has been announced
        self._repeats = 0  # idle time-outs since the last line about them
        self._since = 0.0  # simulated time of that line

    def change(self, t: float, mci: str, motors_on: bool, reason: str, answered: bool) -> None:
        """The arm's MCI or motor state changed; `answered`: its ended session had messages."""
        idle_stop = mci == "STOPPED" and reason == "comm_timeout" and motors_on and not answered
        if idle_stop:
            self._idle = True
        elif not (mci == "RUNNING" and motors_on and self._idle):
            self._end_idle(t)
        text = f"t={t:.3f} {self._arm}: MCI {mci}, motors {'on' if motors_on else 'off'}"
        text += f" ({reason or 'new session'})"
        if not self._idle or not self._told:
            self._log.warning("%s", text)
            if self._idle and mci == "RUNNING":
                self._told = True
                self._since = t
                self._log.warning(
                    "t=%.3f %s: no sensor is answering; sessions will keep timing out and "
                    "restarting (summarised every %g s)",
                    t,
                    self._arm,
                    self._period,
                )
            return
        if idle_stop:
            self._repeats += 1
            if t - self._since >= self._period:
                self._summary(t)

    def answered(self, t: float) -> None:
        """The first sensor message of the current session arrived."""
        self._end_idle(t)
        self._log.warning("t=%.3f %s: sensor answering", t, self._arm)

    def _summary(self, t: float) -> None:
        self._log.warning(
            "t=%.3f %s: still no sensor: %d more sessions timed out in the last %.0f s",
            t,
            self._arm,
            self._repeats,
            t - self._since,
        )
        self._repeats = 0
        self._since = t

    def _end_idle(self, t: float) -> None:
        if self._told and self._repeats:
            self._summary(t)
        self._idle = self._told = False
        self._repeats = 0
