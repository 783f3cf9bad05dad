"""A mixin for objects that hold a resource and are used as ``with obj: ...``.

Lives at the bottom of the toolkit so that every package (datasets, demonstrators) can use
it without importing upwards.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType
from typing import Self


class Closing(ABC):
    """``with obj as o:`` gives ``obj`` and calls :meth:`close` on the way out (exceptions
    propagate). Subclasses define :meth:`close`."""

    @abstractmethod
    def close(self) -> None:
        """Release what the object holds."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
