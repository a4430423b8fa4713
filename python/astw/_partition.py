"""Partitioning: the streaming ``Partitioner`` and the one-shot ``partition``, both the
engine's own (``rust/astw-py/src/partition.rs``) behind the event layouts of ``_events``."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from . import _astw
from ._astw import Config, Window
from ._events import Events, prepare
from .filters import checked, through


class Partitioner(_astw.Partitioner):
    """ASTW over a live stream: push chunks of any size, get each window as soon as every event
    before its tick is known. The windows are the same however the stream is split, and equal to
    ``astw.partition`` of the whole. Memory stays bounded by the events of the last ``max(t_ref, dt_max)``
    plus one step. A window reads its events from that buffer, without a copy, until it is ``dt_max`` old
    and 65,536 events back; a window kept longer then holds a copy of its own, so windows you keep add at
    most another ``dt_max`` of events (or 65,536 events, if more) to the buffer.

    A chunk that is refused (``ValueError``/``TypeError``) changes nothing: fix it and push again. Any
    thread may call it; calls take turns. Ctrl-C stops a long call (``KeyboardInterrupt``), whose
    windows are then lost: the partitioner refuses every later call (``RuntimeError``).

    ``threads``: the threads (1 to 256; None: one per core) its buckets, a band of patches each, and a
    window's indices from 2^18 on are worked on; the windows are the same on any number. It pays
    on large sensors and large chunks (a 1280 x 720 stream at 20 Mev/s: 1.3-1.6x on two cores);
    ``threads=1`` keeps every step on the calling thread.

    ``filters`` (``astw.filters`` objects, applied in order to every chunk before the clock):
    the windows are those of the kept events, and ``indices`` count kept events. A chunk is
    checked before the filters see it, so a refused chunk changes neither.

    >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
    >>> p = Partitioner(Config(width=640, height=480))
    >>> windows = p.push(events[:60_000])  # the windows this chunk completes
    >>> windows += p.push(events[60_000:])  # (p.advance(t): no event before t will come)
    >>> windows += p.flush()  # end of stream
    >>> [w.t_end for w in windows] == [w.t_end for w in astw.partition(events, p.config)]
    True
    >>> clean = Partitioner(Config(width=640, height=480), filters=[astw.filters.HotPixels(640, 480)])
    """

    _filters: tuple[Any, ...]

    def __new__(
        cls,
        config: Config,
        t0: int | None = None,
        *,
        threads: int | None = None,
        filters: Sequence[Any] = (),
    ) -> Partitioner:
        self = super().__new__(cls, config, t0, threads=threads)
        self._filters = checked(filters)
        return self

    def check(self, events: Events) -> None:
        """Raises what ``push`` would raise for ``events``, without taking them.

        >>> Partitioner(Config(width=8, height=8)).check(np.zeros(3, astw.EVENT_DTYPE))
        """
        super().check(prepare(events))

    def push(self, events: Events) -> list[Window]:
        """Appends a chunk of events and returns the windows it completes (all at once: after a
        long pause, call ``advance`` in steps first to take them a few at a time, as
        ``astw.partition`` does; a chunk completing more windows than could be allocated
        raises ``MemoryError`` and changes nothing, as does one the buffer has no room for).

        ``events``: a structured array with fields x, y, t, p (any order, integer dtypes, p as
        0/1, -1/+1 or bool) or a tuple/mapping of four 1-D arrays. Columns of the engine's
        dtypes (x, y uint16, t int64, p uint8/bool) are read in place; others are converted once.

        >>> x, y, t, pol = np.array([1, 2]), np.array([1, 1]), np.array([0, 1_500]), np.array([1, -1])
        >>> p = Partitioner(Config(width=8, height=8))
        >>> [w.t_end for w in p.push((x, y, t, pol))]
        [1000]
        """
        if not self._filters:
            return super().push(prepare(events))
        self.check(events)
        return super().push(prepare(through(self._filters, events)))


def partition(
    events: Events,
    config: Config,
    *,
    t0: int | None = None,
    chunk_events: int = _astw.STEP_EVENTS,
    threads: int | None = None,
    filters: Sequence[Any] = (),
) -> Iterator[Window]:
    """ASTW windows of a whole recording, as an iterator (memory bounded, GIL released).

    The input is checked completely before the first window, so a bad recording fails at once, not
    half-way; the arrays must not change while it runs (a change is found as each piece is read:
    ValueError). The engine takes ``chunk_events`` events at a time, and pauses in steps of at most
    ``STEP_WINDOWS * dt_min`` (``dt_max`` with ``controller="events"``), fewer where windows are large (256
    MiB of them a step): no gap or fine grid builds windows up in memory. ``filters`` (``astw.filters``
    objects) take the recording first, in order: the windows are those of the kept events, and ``indices``
    index ``astw.filters.through(filters, events)``. ``threads`` as for :class:`Partitioner`.

    >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
    >>> windows = list(partition(events, Config(width=640, height=480)))
    >>> w = windows[3]
    >>> w.t_end, w.lookback.shape, len(w.indices), w.events.dtype == astw.EVENT_DTYPE
    (10963, (120, 160), 16868, True)
    """
    if filters:
        events = through(checked(filters), events)
    return _astw.Partition(prepare(events), config, t0, chunk_events, threads)
