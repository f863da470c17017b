"""One helper for name -> class (or builder) tables: `Registry`, used by the controllers, the curricula and
the map families. Entries register themselves with a decorator; a second registration of a name under
another object is an error; lookups of an unknown name raise a ValueError listing what is there."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """Named entries of one kind.

    Args:
        kind: what an entry is, for messages ("controller", "curriculum", "map family").
        set_name: the decorator also sets the entry's ``name`` attribute (classes that know their name).
    """

    def __init__(self, kind: str, *, set_name: bool = False) -> None:
        self.kind = kind
        self.set_name = set_name
        self._entries: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator: register the decorated object under ``name``."""

        def decorate(entry: T) -> T:
            if name in self._entries and self._entries[name] is not entry:
                raise ValueError(f"{self.kind} {name!r} is already registered")
            if self.set_name:
                entry.name = name  # type: ignore[attr-defined]
            self._entries[name] = entry
            return entry

        return decorate

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def get(self, name: str) -> T:
        """The entry of ``name``; a ValueError listing the registered names otherwise."""
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise ValueError(f"unknown {self.kind} {name!r}; expected one of {sorted(self._entries)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)
