"""Progress reporting: library code calls a :class:`Progress`; the CLI decides where it goes."""

from __future__ import annotations

from typing import Protocol

__all__ = ["Progress", "no_progress"]


class Progress(Protocol):
    """Told how far a long job is: ``done`` of ``total`` units (total None when unknown)."""

    def __call__(self, done: int, total: int | None, label: str = "") -> None: ...


def no_progress(done: int, total: int | None, label: str = "") -> None:
    """A :class:`Progress` that reports nothing."""
