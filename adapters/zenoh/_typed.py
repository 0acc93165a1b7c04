"""Typed edges for two untyped things: msgpack (no stubs installed: `msgpack-types` is a dev
dependency that is missing from the venv) and the few zenoh stub methods that lack a return
annotation (`undeclare`, `Query.drop`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgpack  # type: ignore[import-untyped]


def packb(value: Any, default: Callable[[Any], Any] | None = None) -> bytes:
    data: bytes = msgpack.packb(value, use_bin_type=True, default=default)
    return data


def unpackb(data: bytes) -> Any:
    """Raises whatever msgpack raises (ValueError, ExtraData, TypeError, ...): catch broadly."""
    return msgpack.unpackb(data, raw=False, strict_map_key=True)


def undeclare(entity: Any) -> None:
    """`undeclare()` of a zenoh publisher, subscriber, queryable or token."""
    entity.undeclare()


def drop(query: Any) -> None:
    """Finalise a zenoh query (no more replies)."""
    query.drop()
