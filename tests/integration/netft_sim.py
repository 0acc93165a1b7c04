"""The sim's runner with its Net F/T box, in a thread of the test process (so the test can
compare the stream with the sim's own truth), over real loopback sockets."""

from __future__ import annotations

import socket
import threading
from types import TracebackType
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from forceplan.sim_robot.cell import Cell
from forceplan.sim_robot.egm_robot import EgmUdpTransport
from forceplan.sim_robot.netft_server import ArmBox, NetFtServer
from forceplan.sim_robot.runner import RunStats, run
from forceplan.sim_robot.scenarios import config
from forceplan.sim_robot.transport import Endpoint

F64 = NDArray[np.float64]


def netft_overrides(**box: Any) -> dict[str, Any]:
    """exp1 with rob1's box on a free loopback port, plus `box` settings."""
    return {"sim": {"netft": {"rob1": {"host": "127.0.0.1", "port": 0, **box}}}}


class SimThread:
    """exp1 (with `overrides`) in real time for `duration_s`; EGM feedback goes to a port
    nobody reads (the robot holds still), the box streams to whoever asks."""

    def __init__(self, overrides: dict[str, Any], duration_s: float) -> None:
        cfg, urdf = config(overrides)
        self.cell = Cell(cfg, str(urdf))
        self.server = NetFtServer(self.cell)
        self._box = self.server.box("rob1")
        self._sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sink.bind(("127.0.0.1", 0))
        port = self._sink.getsockname()[1]
        self.transport = EgmUdpTransport(cfg, [Endpoint("127.0.0.1", port)])
        self.stats: RunStats | None = None
        self._thread = threading.Thread(target=self._run, args=(duration_s,), daemon=True)

    @property
    def box(self) -> ArmBox:
        return self._box

    @property
    def address(self) -> tuple[str, int]:
        return self.box.address

    def _run(self, duration_s: float) -> None:
        self.stats = run(
            self.cell,
            self.transport,
            lockstep=False,
            duration_s=duration_s,
            on_cycle=self.server.after_cycle,
        )

    def start(self) -> Self:
        self._thread.start()
        return self

    def join(self, timeout: float = 60.0) -> None:
        self._thread.join(timeout)
        assert not self._thread.is_alive(), "the sim thread did not finish"

    def truth(self) -> dict[int, F64]:
        """ft_sequence -> the SI value the box encoded (after the thread finished)."""
        return dict(self.box.truth)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.join()
        self.server.close()
        self.transport.close()
        self._sink.close()
