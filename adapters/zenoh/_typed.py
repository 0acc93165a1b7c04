"""Typed edges: msgpack with forceplan's options in one place, and the few zenoh stub methods
that lack a return annotation (`undeclare`, `Query.drop`), which mypy --strict refuses."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgpack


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


def close_session(session: Any) -> None:
    """`Session.close()` (unannotated in the stubs)."""
    session.close()
