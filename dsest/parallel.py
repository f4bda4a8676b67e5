"""Ordered, bounded parallel map over threads (numpy and Arrow release the GIL) or
processes, and a producer in the background."""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from queue import Queue
from typing import TypeVar, cast

__all__ = ["background", "ordered_map"]

T = TypeVar("T")
R = TypeVar("R")


def ordered_map(
    fn: Callable[[T], R],
    items: Iterable[T],
    jobs: int = 1,
    depth: int | None = None,
    executor: Callable[[int], Executor] | None = None,
) -> Iterator[R]:
    """``fn(item)`` for every item, in input order, on ``jobs`` workers.

    At most ``depth`` (default ``2 * jobs``) items are in flight, so memory stays
    bounded by a few items. ``jobs = 1`` runs inline, with no worker. An exception
    from ``fn`` is raised at that item's place in the order; the items not yet
    started are then cancelled (so are they when the consumer stops early).
    ``executor(jobs)`` makes the pool (default: a :class:`ThreadPoolExecutor`; a
    process pool needs a picklable ``fn`` and items).
    """
    if jobs <= 1:
        yield from map(fn, items)
        return
    depth = depth or 2 * jobs
    make = executor or (lambda n: ThreadPoolExecutor(n))
    with make(jobs) as pool:
        pending: deque[Future[R]] = deque()
        try:
            for item in items:
                pending.append(pool.submit(fn, item))
                if len(pending) >= depth:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for future in pending:
                future.cancel()


def background(items: Iterable[T], depth: int = 2) -> Iterator[T]:
    """Produce ``items`` (iterate the iterable) in one worker thread, up to ``depth``
    ahead of the consumer, so that producing the next items overlaps the caller's
    work on this one (the simulation overlaps the Parquet encoding of the previous
    trials; reading and decompressing the next row groups overlaps the fits). The
    iterable is only touched by that one thread, so it need not be thread-safe.
    Exceptions are re-raised in the consumer; stopping early stops the worker.
    """
    queue: Queue[object] = Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def run() -> None:
        try:
            for item in items:
                if stop.is_set():
                    return
                queue.put(item)
            queue.put(done)
        except BaseException as exc:  # handed to the consumer
            queue.put(exc)

    worker = threading.Thread(target=run, name="background", daemon=True)
    worker.start()
    try:
        while True:
            item = queue.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield cast(T, item)
    finally:
        stop.set()
        while worker.is_alive():
            try:
                queue.get_nowait()
            except Exception:  # queue empty
                worker.join(0.01)
