"""The asyncio Net F/T client over real loopback UDP, against a small asyncio box built on
the sans-I/O RdtBox: start, newest sample, restart after silence, stop on close."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest

from forceplan.adapters.netft import (
    Calibration,
    Command,
    NetFtSource,
    RdtBox,
    SessionConfig,
)

pytestmark = pytest.mark.integration


class _Box(asyncio.DatagramProtocol):
    """Streams at ``rate`` Hz to whoever asked; ``deaf`` ignores requests (a box not there
    yet); ``mute`` drops what it would send (a stream that stops)."""

    def __init__(self, rate: float = 1000.0) -> None:
        self.box = RdtBox(Calibration())
        self.transport: asyncio.DatagramTransport | None = None
        self.deaf = 0  # requests still to ignore
        self.mute = False
        self.commands: list[Command] = []
        self.period = 1.0 / rate
        self.k = 0

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        if self.deaf:
            self.deaf -= 1
            return
        cmd = self.box.receive_request(data, addr)
        if cmd is not None:
            self.commands.append(cmd)

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        while True:
            self.k += 1
            _, out = self.box.sample([0.0, 0.0, 0.001 * self.k, 0.0, 0.0, 0.0])
            for data, addr in out:
                if not self.mute and self.transport is not None:
                    self.transport.sendto(data, addr)
            await asyncio.sleep(max(0.0, t0 + self.k * self.period - loop.time()))


async def _open_box() -> tuple[_Box, asyncio.Task[None], int]:
    loop = asyncio.get_running_loop()
    box = _Box()
    transport, _ = await loop.create_datagram_endpoint(lambda: box, local_addr=("127.0.0.1", 0))
    box.transport = transport
    task = asyncio.create_task(box.run())
    return box, task, transport.get_extra_info("sockname")[1]


async def _close_box(box: _Box, task: asyncio.Task[None]) -> None:
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert box.transport is not None
    box.transport.close()


async def test_streams_newest_sample_and_stops_on_close() -> None:
    box, task, port = await _open_box()
    loop = asyncio.get_running_loop()
    try:
        async with await NetFtSource.open("127.0.0.1", port) as ft:
            assert await ft.wait_sample(timeout=2.0)
            await asyncio.sleep(0.1)
            smp = ft.sample(loop.time())
            assert smp is not None and smp.healthy, smp
            assert smp.count > 10  # many records since the start, averaged
            assert smp.wrench[2] == pytest.approx(0.001 * smp.ft_sequence, abs=1e-6)
            assert smp.age_s < 0.5
            assert box.box.peer == ft.local_address
        await asyncio.sleep(0.05)
        assert box.commands[0] is Command.START_REALTIME and box.commands[-1] is Command.STOP
        assert not box.box.streaming
    finally:
        await _close_box(box, task)


async def test_restarts_the_stream_after_silence() -> None:
    box, task, port = await _open_box()
    box.deaf = 2  # the first two start requests are lost
    loop = asyncio.get_running_loop()
    cfg = SessionConfig(silence_s=0.05)
    try:
        async with await NetFtSource.open("127.0.0.1", port, config=cfg) as ft:
            assert await ft.wait_sample(timeout=3.0)
            assert ft.stats["start_requests"] >= 3
            await asyncio.sleep(0.3)  # ~300 records: more than the restarted stream will send
            asked = ft.stats["start_requests"]
            box.mute = True  # the stream stops
            await asyncio.sleep(0.3)
            smp = ft.sample(loop.time())
            assert smp is not None and smp.problem is not None
            assert smp.problem.startswith("stale"), smp.problem
            assert ft.stats["start_requests"] >= asked + 2  # asked again during the silence
            box.mute = False
            await asyncio.sleep(0.3)
            assert ft.stats["stream_restarts"] >= 1  # the restarted stream counts from 1
            assert not ft.drops  # and its records are not taken for reordered ones
            smp = ft.sample(loop.time())
            assert smp is not None and smp.healthy, smp
    finally:
        await _close_box(box, task)


async def test_bias_goes_to_the_box() -> None:
    box, task, port = await _open_box()
    loop = asyncio.get_running_loop()
    try:
        async with await NetFtSource.open("127.0.0.1", port) as ft:
            assert await ft.wait_sample(timeout=2.0)
            await asyncio.sleep(0.1)
            before = ft.sample(loop.time())
            assert before is not None and before.ft_sequence > 20
            ft.bias()
            await asyncio.sleep(0.1)
            smp = ft.sample(loop.time())
            assert smp is not None
            assert Command.SET_BIAS in box.commands
            # tared at or after `before`: what is left is the ramp since then, at most
            assert 0.0 <= smp.wrench[2] <= 0.001 * (smp.ft_sequence - before.ft_sequence) + 1e-6
            np.testing.assert_array_equal(smp.wrench[:2], 0.0)
    finally:
        await _close_box(box, task)
