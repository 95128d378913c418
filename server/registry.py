"""One way to name things: scenarios, planners, simulated humans and bot policies.

Each kind keeps a :class:`Registry`: ``register(name, item)``, ``get(name)``,
``names()``. An unknown name raises :class:`UnknownName` with the names that
exist, the same for every kind; it is a ``ValueError`` so configuration
validators report it as a field error, and a ``LookupError`` for callers that
look things up.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class UnknownName(ValueError, LookupError):
    """A name no item of its kind is registered under."""


class Registry(Generic[T]):
    """Items of one ``kind`` by name, in the order they were registered."""

    def __init__(self, kind: str, check: Callable[[str, T], None] | None = None) -> None:
        self.kind = kind
        self._check = check
        self._items: dict[str, T] = {}

    def register(self, name: str, item: T) -> T:
        """Make ``item`` available as ``name``; refuses a different item under a taken name."""
        if self._check is not None:
            self._check(name, item)
        if name in self._items and self._items[name] is not item and self._items[name] != item:
            raise ValueError(f"a different {self.kind} is already registered as {name!r}")
        self._items[name] = item
        return item

    def get(self, name: str) -> T:
        try:
            return self._items[name]
        except (KeyError, TypeError):
            raise UnknownName(
                f"unknown {self.kind} {name!r}; registered: {', '.join(self._items)}"
            ) from None

    def names(self) -> list[str]:
        return list(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items
