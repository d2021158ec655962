"""Keep the garbage collector's full collections out of real-time loops.

CPython's full (generation-2) collection walks every tracked object. Over the
heap of a long process — a studio, or a pytest run of the whole suite — it
takes up to hundreds of milliseconds (measured over a run of the whole test
suite: 77 collections over 5 ms, the longest 336 ms), and while it runs no other thread holds the
interpreter: a device emulator's reply, a motor stream's sample and a camera
frame are all stamped that much late. :func:`gc.freeze` moves every object
alive now into a permanent generation the collector skips; objects made
afterwards are still collected as usual, so the pauses shrink to the size of
what the loop itself allocates.

:func:`gc.freeze` is process-wide and does not nest, so :class:`GcFreeze`
counts holders: every :meth:`~GcFreeze.acquire` freezes the heap as it is then
(a recorder started after its rig's setup also freezes what the setup
imported and built), and only the last :meth:`~GcFreeze.release` unfreezes
(the frozen objects go back to the oldest generation). A recording and a
playback in one process share it safely.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["GC_FREEZE", "GcFreeze", "frozen_gc"]


class GcFreeze:
    """A counted :func:`gc.freeze` (module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._holders = 0

    @property
    def holders(self) -> int:
        """How many holders keep the heap frozen now."""
        return self._holders

    def acquire(self) -> None:
        """Freeze the objects alive now and count one more holder."""
        with self._lock:
            gc.freeze()
            self._holders += 1

    def release(self) -> None:
        """Drop one holder; the last one unfreezes. Releasing more than acquired is an error."""
        with self._lock:
            if self._holders == 0:
                raise RuntimeError("GcFreeze.release() without a matching acquire()")
            self._holders -= 1
            if self._holders == 0:
                gc.unfreeze()


#: The process's one counter (``gc.freeze`` is process-wide).
GC_FREEZE = GcFreeze()


@contextmanager
def frozen_gc(counter: GcFreeze | None = None) -> Iterator[None]:
    """``with frozen_gc(): ...`` — the block runs with today's heap frozen."""
    c = GC_FREEZE if counter is None else counter
    c.acquire()
    try:
        yield
    finally:
        c.release()
