"""Key space and msgpack schemas: pure, no zenoh session."""

from __future__ import annotations

import math
from typing import Any

import msgpack
import numpy as np
import pytest

from forceplan.adapters.zenoh import keys
from forceplan.adapters.zenoh.schemas import (
    REQUESTS,
    IdentifyLoad,
    LoadTask,
    RequestError,
    SetForce,
    decode_reply,
    decode_request,
    decode_state,
    encode_request,
    encode_state,
    error_reply,
    ok_reply,
)


def test_key_space() -> None:
    assert keys.state_key("cell1", "rob1") == "forceplan/cell1/rob1/state"
    assert keys.command_key("cell1", "set_force") == "forceplan/cell1/cmd/set_force"
    assert keys.daemon_token("c") == "forceplan/c/daemon"
    assert keys.arm_token("c", "a") == "forceplan/c/a/alive"
    assert keys.feedback_key("c", "a") == "forceplan/c/a/robot/feedback"
    assert keys.target_key("c", "a") == "forceplan/c/a/robot/target"
    assert keys.command_name("forceplan/c/cmd/tare") == "tare"
    assert keys.command_name("forceplan/c/rob1/state") is None
    assert set(keys.COMMANDS) == set(REQUESTS)


@pytest.mark.parametrize("bad", ["a/b", "*", "**", "", "x$y", "a b"])
def test_key_chunks_refuse_wildcards_and_separators(bad: str) -> None:
    with pytest.raises(keys.KeyNameError):
        keys.state_key(bad, "arm")


def test_requests_validate() -> None:
    assert decode_request("status", b"") == REQUESTS["status"]()
    assert decode_request("start", encode_request()) == REQUESTS["start"]()
    assert decode_request("set_force", encode_request({"newtons": 3})) == SetForce(newtons=3.0)
    assert decode_request("load_task", encode_request({"toml": "a = 1"})) == LoadTask(toml="a = 1")
    assert decode_request("identify_load", b"") == IdentifyLoad()
    tilted = decode_request("identify_load", encode_request({"tilt": 0.5}))
    assert tilted == IdentifyLoad(tilt=0.5)


@pytest.mark.parametrize(
    ("name", "payload", "words"),
    [
        ("fly", b"", "unknown command 'fly'"),
        ("tare", b"\xc1", "not msgpack"),
        ("tare", msgpack.packb([1, 2]), "must be a msgpack map"),
        ("tare", msgpack.packb({"now": True}), "now: Extra inputs are not permitted"),
        ("set_force", b"", "newtons: Field required"),
        ("set_force", msgpack.packb({"newtons": "10"}), "newtons"),
        ("set_force", msgpack.packb({"newtons": True}), "newtons"),
        ("set_force", msgpack.packb({"newtons": math.nan}), "must be finite"),
        ("load_task", msgpack.packb({"toml": ""}), "toml"),
        ("load_task", b"\x00" * (256 * 1024 + 1), "too large"),
        ("identify_load", msgpack.packb({"tilt": math.inf}), "must be finite"),
        ("identify_load", msgpack.packb({"tilt": "steep"}), "tilt"),
    ],
)
def test_bad_requests_name_the_problem(name: str, payload: bytes, words: str) -> None:
    with pytest.raises(RequestError, match=words):
        decode_request(name, payload)


def test_replies() -> None:
    assert decode_reply(ok_reply(status={"a": np.float64(1.5)})) == {
        "ok": True,
        "v": 1,
        "status": {"a": 1.5},
    }
    assert decode_reply(error_reply("no", "rejected")) == {
        "ok": False,
        "v": 1,
        "error": "no",
        "code": "rejected",
    }
    assert decode_reply(b"\xc1")["ok"] is False
    assert decode_reply(msgpack.packb({"ok": "yes"}))["ok"] is False


def test_state_round_trip_with_numpy() -> None:
    message = {"v": 1, "seq": 3, "force": np.arange(6.0), "t": np.float64(0.25), "state": "track"}
    decoded = decode_state(encode_state(message))
    assert decoded == {"v": 1, "seq": 3, "force": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0], "t": 0.25,
                       "state": "track"}  # fmt: skip
    assert decode_state(msgpack.packb({"v": 2})) is None
    assert decode_state(b"\xc1") is None


def test_one_command_table_drives_dispatch_and_the_cli() -> None:
    from forceplan.adapters.zenoh.schemas import COMMAND_TABLE, decode_reply
    from forceplan.service.errors import OneLineParser
    from forceplan.service.remote.cli_zenoh import add_subcommands
    from forceplan.service.remote.control_api import ControlApi
    from forceplan.service.remote.remote import dispatch

    calls: list[tuple[str, dict[str, object]]] = []

    class Recorder:
        def __getattr__(self, method: str) -> object:
            def call(**kwargs: object) -> dict[str, str]:
                calls.append((method, kwargs))
                return {"seen": method}

            return call

    api: ControlApi = Recorder()  # type: ignore[assignment]
    examples: dict[str, dict[str, Any]] = {
        "set_force": {"newtons": 12.0},
        "load_task": {"toml": "x"},
        "identify_load": {"tilt": 0.5},
    }
    for command in COMMAND_TABLE:
        fields = examples.get(command.name, {})
        reply = decode_reply(dispatch(api, command.name, command.request(**fields)))
        assert reply["ok"], reply
        assert calls[-1] == (command.method, fields)
        assert hasattr(ControlApi, command.method)
    parser = OneLineParser()
    add_subcommands(parser.add_subparsers(dest="sub"))
    client = parser.parse_args(["client", "set-force", "12.5"])
    assert client.command.name == "set_force" and client.newtons == 12.5
    client = parser.parse_args(["client", "identify-load", "--tilt", "0.4"])
    assert client.command.name == "identify_load" and client.tilt == 0.4
    assert parser.parse_args(["client", "identify-load"]).tilt is None  # optional
    for command in COMMAND_TABLE:
        argv = ["client", command.cli_name]
        argv += {"set_force": ["3"], "load_task": [__file__]}.get(command.name, [])
        assert parser.parse_args(argv).command is command


def test_each_commands_fields_are_its_methods_keywords() -> None:
    """dispatch calls `method(**request)`: the names must match on both sides, for the
    ControlApi and for every implementation of it."""
    import inspect

    from forceplan.adapters.zenoh.schemas import COMMAND_TABLE
    from forceplan.service.remote.control_api import ControlApi
    from forceplan.service.runtime.control import CellControl

    for api in (ControlApi, CellControl):
        for command in COMMAND_TABLE:
            fields = dict.fromkeys(command.request.model_fields, 1)
            inspect.signature(getattr(api, command.method)).bind(None, **fields)
