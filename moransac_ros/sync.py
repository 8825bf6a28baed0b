"""
Pairing colour and depth by stamp, and the latest-frame slot between callbacks and the worker.

Both are plain Python (no rclpy), so the node's callbacks stay a few lines and these are
tested on their own.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

__all__ = ['LatestSlot', 'StampPairer']

A = TypeVar('A')
B = TypeVar('B')
T = TypeVar('T')


@dataclass
class _Pending(Generic[T]):
    stamp_ns: int
    item: T


class StampPairer(Generic[A, B]):
    """
    Pair items of two streams whose stamps differ by at most ``tolerance_ns`` (0: exact).

    Each stream keeps its ``history`` latest unpaired items. :meth:`add_first` and
    :meth:`add_second` return the pair completed by the new item (the partner nearest in
    time), or None; items older than a completed pair are discarded and counted in
    :attr:`unpaired`.
    """

    def __init__(self, tolerance_ns: int = 0, history: int = 5) -> None:
        self.tolerance_ns = int(tolerance_ns)
        self._first: deque[_Pending[A]] = deque(maxlen=history)
        self._second: deque[_Pending[B]] = deque(maxlen=history)
        self.unpaired = 0

    @property
    def pending(self) -> int:
        """Unpaired items held now (at most ``2 * history``)."""
        return len(self._first) + len(self._second)

    def add_first(self, stamp_ns: int, item: A) -> tuple[A, B] | None:
        """Add an item of the first stream; return ``(first, second)`` when paired."""
        partner = self._match(stamp_ns, self._second)
        if partner is None:
            self._push(self._first, _Pending(stamp_ns, item))
            return None
        self._discard_older(stamp_ns)
        return item, partner.item

    def add_second(self, stamp_ns: int, item: B) -> tuple[A, B] | None:
        """Add an item of the second stream; return ``(first, second)`` when paired."""
        partner = self._match(stamp_ns, self._first)
        if partner is None:
            self._push(self._second, _Pending(stamp_ns, item))
            return None
        self._discard_older(stamp_ns)
        return partner.item, item

    def _push(self, queue: deque, pending: _Pending) -> None:
        if len(queue) == queue.maxlen:
            self.unpaired += 1
        queue.append(pending)

    def _match(self, stamp_ns: int, queue: deque) -> _Pending | None:
        best = None
        for pending in queue:
            gap = abs(pending.stamp_ns - stamp_ns)
            if gap <= self.tolerance_ns and (best is None or gap < abs(best.stamp_ns - stamp_ns)):
                best = pending
        if best is not None:
            queue.remove(best)
        return best

    def _discard_older(self, stamp_ns: int) -> None:
        for queue in (self._first, self._second):
            while queue and queue[0].stamp_ns <= stamp_ns:
                queue.popleft()
                self.unpaired += 1


class LatestSlot(Generic[T]):
    """
    A one-item mailbox.

    A one-item mailbox: :meth:`put` never blocks and replaces a waiting item (counted in
    :attr:`dropped`); :meth:`take` waits for the next item.
    """

    def __init__(self) -> None:
        self._item: T | None = None
        self._closed = False
        self._ready = threading.Condition()
        self.dropped = 0

    def put(self, item: T) -> bool:
        """Store ``item``; return True when it replaced one not taken yet (a stale frame)."""
        with self._ready:
            replaced = self._item is not None
            self.dropped += replaced
            self._item = item
            self._ready.notify()
        return replaced

    def take(self, timeout_s: float | None = None) -> T | None:
        """Return the waiting item, waiting up to ``timeout_s``; None on timeout or close."""
        with self._ready:
            self._ready.wait_for(lambda: self._item is not None or self._closed, timeout_s)
            item, self._item = self._item, None
        return item

    def close(self) -> None:
        """Wake every waiting :meth:`take` (it returns None from then on when empty)."""
        with self._ready:
            self._closed = True
            self._ready.notify_all()
