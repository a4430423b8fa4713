"""Partitioning: the streaming ``Partitioner`` and the one-shot ``partition``."""

from __future__ import annotations

import numbers
import threading
from collections.abc import Iterator
from typing import Any, NoReturn

import numpy as np

from . import _astw
from ._astw import Window
from ._config import Config, integer
from ._events import Chunk, Events, prepare

#: Events handed to the engine per call by ``partition``: windows come out as they complete,
#: so the iterator's memory stays bounded whatever the recording's length.
PARTITION_CHUNK = 1 << 16

#: Timestamps lie within +-TIME_LIMIT (the engine refuses others).
TIME_LIMIT = 1 << 62

#: Stream time one engine call of ``partition`` covers at most, in steps of ``dt_min``: a
#: call returns every window it completes at once, each with its grids (300 KB at 640 x 480
#: in patches of 4), and across a pause in a recording at short windows those are millions.
PARTITION_STEPS = 64


def time_argument(name: str, value: object) -> int:
    """A timestamp argument as an int, refused (naming ``name``) unless an integer within the
    engine's range."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool) and abs(int(value)) > TIME_LIMIT:
        raise ValueError(f"{name} must lie in -2^62 ..= 2^62, got {value}")
    return integer(name, value, "an integer timestamp", "; for seconds use int(t * 1e6)")


def refuse_pickling(stream: object) -> NoReturn:
    """A live stream's engine state (its buffer, its clock, its windows' leases) stays in its
    process; what can travel is its config, and windows, which pickle."""
    name = type(stream).__name__
    raise TypeError(
        f"a {name} holds a live stream's state and cannot be pickled; pickle its config and "
        f"build a new {name} where it is needed"
    )


class Partitioner:
    """ASTW over a live stream: push chunks of any size, get each window as soon as every event
    before its tick is known. The windows are the same however the stream is split, and equal
    to ``astw.partition`` of the whole. Memory stays bounded by the events of the last
    ``max(t_ref, dt_max)`` plus one step. A window reads its events from that buffer, without
    a copy, until it is ``dt_max`` old and 65,536 events back; a window kept longer then holds
    a copy of its own, so windows you keep add at most another ``dt_max`` of events (or 65,536
    events, if more) to the buffer.

    A chunk that is refused (``ValueError``/``TypeError``) changes nothing: fix it and push again.
    Calls from several threads take turns, so a monitoring thread may read ``buffered`` while
    another pushes.

    >>> p = Partitioner(Config(width=640, height=480))
    >>> windows = p.push(chunk)        # windows completed by this chunk
    >>> windows += p.advance(t_now)    # no event earlier than t_now will come
    >>> windows += p.flush()           # end of stream
    """

    def __init__(self, config: Config, t0: int | None = None) -> None:
        if not isinstance(config, Config):
            raise TypeError(f"config must be an astw.Config, got {type(config).__name__}")
        self.config = config
        self.t0 = None if t0 is None else time_argument("t0", t0)
        self._engine = _astw.Engine(*config._engine_arguments(), t0=self.t0)
        # Calls from several threads take turns (the engine is not reentrant: a monitoring
        # thread may read `buffered` while another pushes).
        self._lock = threading.Lock()

    def push(self, events: Events) -> list[Window]:
        """Appends a chunk of events and returns the windows it completes (all at once: after a
        long pause at short windows, call ``advance`` in steps first to take them a few at a
        time, as ``astw.partition`` does; a chunk completing more windows than could be
        allocated raises ``MemoryError`` and changes nothing).

        ``events``: a structured array with fields x, y, t, p (any order, integer dtypes, p as
        0/1, -1/+1 or bool) or a tuple/mapping of four 1-D arrays. Columns of the engine's
        dtypes (x, y uint16, t int64, p uint8/bool) are read in place; others are converted once.

        >>> p = Partitioner(Config(width=8, height=8))
        >>> [w.t_end for w in p.push((x, y, t, pol))]
        [1000]
        """
        chunk = prepare(events, self.config.width, self.config.height)
        with self._lock:
            windows: list[Window] = chunk.push(self._engine)
        return windows

    def advance(self, t: int) -> list[Window]:
        """Declares that no event earlier than ``t`` will come (a watermark, for live cameras in
        quiet scenes) and returns the windows that completes. Later chunks must not go below ``t``.

        >>> p = Partitioner(Config(width=8, height=8), t0=0)
        >>> [w.t_end for w in p.advance(1000)]
        [1000]
        """
        t = time_argument("t", t)
        with self._lock:
            windows: list[Window] = self._engine.advance(t)
        return windows

    def flush(self) -> list[Window]:
        """Ends the stream: returns the remaining windows, up to and including the first tick
        past the last event. The partitioner is finished afterwards (push raises RuntimeError).

        >>> p = Partitioner(Config(width=8, height=8))
        >>> _ = p.push(chunk); last = p.flush()
        """
        with self._lock:
            windows: list[Window] = self._engine.flush()
        return windows

    @property
    def buffered(self) -> int:
        """Events held in the buffer now: what the clock may still need (the last
        ``max(t_ref, dt_max)`` plus one step, and events pushed ahead of it) and what windows
        still alive read (at most ``dt_max`` or 65,536 events more), at most twice over."""
        with self._lock:
            return int(self._engine.buffered)

    @property
    def pushed(self) -> int:
        """Events accepted so far; the next event's stream index."""
        with self._lock:
            return int(self._engine.pushed)

    @property
    def finished(self) -> bool:
        """True after ``flush()``."""
        with self._lock:
            return bool(self._engine.finished)

    @property
    def next_tick(self) -> int | None:
        """``T_k`` of the next window to come, once the clock has started (else None)."""
        with self._lock:
            tick: int | None = self._engine.next_tick
        return tick

    def __reduce__(self) -> NoReturn:
        refuse_pickling(self)

    def __repr__(self) -> str:
        return (
            f"Partitioner({self.config!r}, t0={self.t0!r}, pushed={self.pushed}, "
            f"next_tick={self.next_tick!r}, finished={self.finished})"
        )


def partition(events: Events, config: Config, *, t0: int | None = None) -> Iterator[Window]:
    """ASTW windows of a whole recording, as an iterator (memory bounded, GIL released).

    The input is checked completely before the first window is produced, so a bad recording
    fails at once rather than half-way. Pauses in the recording are crossed a few windows at
    a time (at most ``PARTITION_STEPS * dt_min`` of stream time per engine call), so a long
    gap at short windows does not build up its windows in memory.

    >>> cfg = Config(width=640, height=480)
    >>> for w in partition(events, cfg):
    ...     w.t_end, w.lookback, w.indices, w.events
    """
    partitioner = Partitioner(config, t0=t0)
    chunk = prepare(events, config.width, config.height)
    chunk.check(partitioner._engine)  # the whole stream, before any window

    engine, span = partitioner._engine, PARTITION_STEPS * config.dt_min

    def windows() -> Iterator[Window]:
        for start in range(0, len(chunk), PARTITION_CHUNK):
            piece = chunk.slice(start, start + PARTITION_CHUNK)
            t = piece.times()
            tick, first, last = engine.next_tick, int(t[0]), int(t[-1])  # Python ints: no wrap
            if last - first <= span and (tick is None or first - tick <= span):
                yield from piece.push(engine)
            else:
                yield from _in_steps(engine, piece, t, span)
        yield from partitioner.flush()

    return windows()


def _in_steps(engine: Any, chunk: Chunk, t: np.ndarray, span: int) -> Iterator[Window]:
    """The windows of pushing ``chunk`` (timestamps ``t``), a few at a time: in pieces of at
    most ``span`` of stream time, each after a gap before it is crossed with watermarks (no
    event lies before them) ``span`` apart. The same windows as one push, by chunking
    invariance."""
    position = 0
    while position < len(t):
        first = int(t[position])
        tick = engine.next_tick
        while tick is not None and first - tick > span:
            yield from engine.advance(tick + span)
            tick = engine.next_tick
        stop = int(np.searchsorted(t, min(first + span, TIME_LIMIT + 1), side="left"))
        yield from chunk.slice(position, stop).push(engine)
        position = stop
