"""What the adapters' asyncio endpoints share: `async with` closes them on the way out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType
from typing import Self


class AsyncClosing(ABC):
    """`async with endpoint:` yields the endpoint, then closes it and waits until it is closed."""

    @abstractmethod
    def close(self) -> None:
        """Close; idempotent."""

    async def wait_closed(self) -> None:
        """Wait until really closed: at once, unless the endpoint has something to wait for."""
        return None

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
        await self.wait_closed()
