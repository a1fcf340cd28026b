"""A minimal signal: plain models announce changes, views subscribe.

The session, the constraint set and the cameras are plain Python objects (no Qt);
the GUI connects to their signals to redraw, and tests connect to check that a
change was announced.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class Signal:
    """``connect(fn)``; ``emit(*args)`` calls every connected function in order."""

    def __init__(self) -> None:
        self._slots: list[Callable[..., Any]] = []
        self._blocked = 0

    def connect(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        if fn not in self._slots:
            self._slots.append(fn)
        return fn

    def disconnect(self, fn: Callable[..., Any]) -> None:
        if fn in self._slots:
            self._slots.remove(fn)

    def emit(self, *args: Any) -> None:
        if self._blocked:
            return
        for fn in list(self._slots):
            fn(*args)

    def blocked(self) -> _Blocker:
        """``with signal.blocked(): ...`` - batch changes, emit once afterwards yourself."""
        return _Blocker(self)


class _Blocker:
    def __init__(self, sig: Signal) -> None:
        self.sig = sig

    def __enter__(self) -> None:
        self.sig._blocked += 1

    def __exit__(self, *exc: object) -> None:
        self.sig._blocked -= 1


def switch_model(old, new, slot: Callable[..., Any]) -> None:
    """A view moves from model ``old`` (or None) to ``new``: ``slot`` leaves old's
    ``changed`` signal and joins new's (once)."""
    if old is not None:
        old.changed.disconnect(slot)
    new.changed.connect(slot)
