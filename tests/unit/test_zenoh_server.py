"""The command server and the state publisher against fake zenoh objects (no sockets)."""

from __future__ import annotations

import asyncio
import threading
from typing import Any, cast

import msgpack

from forceplan.adapters.zenoh.commands import CommandServer
from forceplan.adapters.zenoh.schemas import (
    decode_reply,
    decode_state,
    encode_request,
    encode_state,
)
from forceplan.adapters.zenoh.state import StatePublisher
from forceplan.service.remote.control_api import CommandRejected
from forceplan.service.remote.remote import dispatch


class RecordingApi:
    """Enough of a ControlApi: records accepted calls, refuses forces beyond 50 N."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, object]] = []

    def status(self) -> dict[str, Any]:
        return {"calls": len(self.calls)}

    def start_task(self) -> None:
        self.calls.append(("start_task", None))

    def stop(self) -> None:
        self.calls.append(("stop", None))

    def pause(self) -> None:
        self.calls.append(("pause", None))

    def resume(self) -> None:
        self.calls.append(("resume", None))

    def tare(self) -> None:
        self.calls.append(("tare", None))

    def set_force(self, newtons: float) -> None:
        if abs(newtons) > 50.0:
            raise CommandRejected(f"{newtons:g} N is beyond the force limit 50 N")
        self.calls.append(("set_force", newtons))

    def load_task(self, toml_text: str) -> None:
        self.calls.append(("load_task", toml_text))

    def identify_load(self, tilt: float | None = None) -> None:
        self.calls.append(("identify_load", tilt))


class FakeBytes:
    def __init__(self, data: bytes) -> None:
        self.data = data

    def to_bytes(self) -> bytes:
        return self.data


class FakeQuery:
    def __init__(self, key: str, payload: bytes | None) -> None:
        self.key_expr = key
        self.payload = None if payload is None else FakeBytes(payload)
        self.replies: list[bytes] = []
        self.dropped = threading.Event()
        self.thread: str | None = None

    def reply(self, _key: str, payload: bytes, **_kw: object) -> None:
        self.thread = threading.current_thread().name
        self.replies.append(payload)

    def reply_err(self, payload: bytes, **_kw: object) -> None:
        self.replies.append(payload)

    def drop(self) -> None:
        self.dropped.set()


class FakeSession:
    def __init__(self) -> None:
        self.callback: Any = None
        self.puts: list[bytes] = []

    def declare_queryable(self, _key: str, callback: Any, **_kw: object) -> FakeSession:
        self.callback = callback
        return self

    def declare_publisher(self, _key: str, **_kw: object) -> FakeSession:
        return self

    def put(self, payload: bytes) -> None:
        self.puts.append(payload)

    def undeclare(self) -> None:
        pass


async def _ask(session: FakeSession, key: str, payload: bytes | None) -> FakeQuery:
    query = FakeQuery(key, payload)
    # as zenoh does: the callback runs on a thread that is not the loop's
    worker = threading.Thread(target=session.callback, args=(query,), name="zenoh-fake")
    worker.start()
    await asyncio.to_thread(worker.join)
    await asyncio.to_thread(query.dropped.wait, 5.0)
    return query


async def test_commands_run_on_the_loop_and_refusals_change_nothing() -> None:
    api = RecordingApi()
    loop_thread = threading.current_thread().name
    session = FakeSession()
    handler = lambda n, r: dispatch(api, n, r)  # noqa: E731
    server = CommandServer(cast(Any, session), "c", handler, asyncio.get_running_loop())

    started = await _ask(session, "forceplan/c/cmd/start", encode_request())
    assert decode_reply(started.replies[0]) == {"ok": True, "v": 1}
    assert started.thread == loop_thread  # served and answered on the loop

    refused = decode_reply((await _ask(session, "forceplan/c/cmd/set_force",
                                       encode_request({"newtons": 99.0}))).replies[0])  # fmt: skip
    assert refused["code"] == "rejected" and "force limit" in refused["error"]
    bad = decode_reply((await _ask(session, "forceplan/c/cmd/set_force", b"\xc1")).replies[0])
    assert bad["code"] == "invalid"
    unknown = decode_reply((await _ask(session, "forceplan/c/cmd/*", None)).replies[0])
    assert "unknown command '*'" in unknown["error"]
    assert api.calls == [("start_task", None)]
    assert server.served == 2 and server.rejected["invalid"] == 2
    server.close()


async def test_handler_exception_becomes_internal_error() -> None:
    def broken(_name: str, _request: object) -> bytes:
        raise ZeroDivisionError("boom")

    session = FakeSession()
    CommandServer(cast(Any, session), "c", broken, asyncio.get_running_loop())
    reply = decode_reply((await _ask(session, "forceplan/c/cmd/tare", b"")).replies[0])
    assert reply["code"] == "internal" and "boom" in reply["error"]


def test_state_publisher_decimates_and_numbers_what_it_sends() -> None:
    session = FakeSession()
    publisher = StatePublisher(cast(Any, session), "c", "a", decimation=3)
    sent = [publisher.publish({"t": i * 0.004, "state": "track"}) for i in range(10)]
    assert sent == [True, False, False] * 3 + [True]
    messages = [decode_state(p) for p in session.puts]
    assert [m["seq"] for m in messages if m] == [0, 1, 2, 3]
    assert [m["cycle"] for m in messages if m] == [0, 3, 6, 9]
    assert messages[0] == {"t": 0.0, "state": "track", "v": 1, "cell": "c", "arm": "a",
                           "seq": 0, "cycle": 0}  # fmt: skip
    assert publisher.publish({"t": object()}) is False  # cycle 10: decimated, not encoded
    assert publisher.publish({"t": 1.0}) is False  # cycle 11
    assert publisher.errors == 0
    assert publisher.publish({"t": object()}) is False  # cycle 12: not msgpack-able, counted
    assert publisher.errors == 1
    for _ in range(3):
        publisher.publish({"t": 2.0})  # cycles 13, 14, 15
    assert msgpack.unpackb(session.puts[-1])["seq"] == 4  # a failed send takes no seq


def test_snapshot_from_a_step_output() -> None:
    import numpy as np

    from forceplan.service.core.cycle import StepRecord
    from forceplan.service.core.supervisor import State
    from forceplan.service.remote.remote import snapshot_from_step

    step = StepRecord(
        t=1.5, state=State.TRACK, outer=True, q=np.zeros(6), q_d=np.zeros(6),
        x=np.array([1.0, 2.0, 3.0]), x_0=np.array([1.0, 2.0, 3.0]),
        x_d=np.array([1.0, 2.0, 3.001]), f=np.array([0.0, 0.0, 9.5]),
        f_d=np.array([0.0, 0.0, 10.0]), e_f=np.array([0.0, 0.0, 0.5]), x_f=np.zeros(3),
    )  # fmt: skip
    message = decode_state(encode_state({**snapshot_from_step(step), "v": 1}))
    assert message is not None
    assert message["state"] == "track" and message["t"] == 1.5
    assert message["force_desired"] == [0.0, 0.0, 10.0]
    assert abs(message["position_error"][2] - 0.001) < 1e-12
