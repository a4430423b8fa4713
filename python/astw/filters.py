"""Event filters, in Rust, applied before the clock: refractory periods per pixel, a
background-activity filter (noise), and hot pixels. Each is a stream: push chunks in time
order and get the kept events back in the layout given; the events kept are the same however
the stream is split. The rules, exactly, are in ``docs/algorithm.md``.

>>> events = astw.synthetic.bars(640, 480, duration=100_000, noise_rate=1.0).events
>>> hot_pixel = np.zeros(500, astw.EVENT_DTYPE)  # pixel (10, 20) firing at 5 kHz
>>> hot_pixel["x"], hot_pixel["y"], hot_pixel["t"] = 10, 20, np.arange(500) * 200
>>> events = np.sort(np.concatenate([events, hot_pixel]), order="t", kind="stable")
>>> hot = astw.filters.HotPixels(640, 480)
>>> clean = hot.apply(events)  # the events of pixels judged hot are dropped
>>> hot.dropped_pixels.tolist(), len(events) - len(clean)  # (N, 2) x, y
([[10, 20]], 400)
>>> denoised = astw.filters.BackgroundActivity(640, 480, window=10_000).apply(clean)
>>> len(denoised)
203554
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _astw
from ._events import Events, prepare

__all__ = ["BackgroundActivity", "HotPixels", "Refractory", "through"]


def _select(events: Any, kept: np.ndarray) -> Any:
    """``events`` (any accepted layout) at positions ``kept``, in the same layout."""
    if isinstance(events, np.ndarray):
        return events[kept]
    if isinstance(events, Mapping):
        return {name: np.asarray(column)[kept] for name, column in events.items()}
    return tuple(np.asarray(column)[kept] for column in events)


def through(filters: Sequence[_Filter], events: Events) -> Any:
    """``events`` through each of ``filters`` in turn, in their layout (what ``filters=`` of
    ``Partitioner``, ``partition``, ``frames`` and ``FrameStream`` does to every chunk).

    >>> events = astw.synthetic.bars(640, 480, duration=50_000, noise_rate=1.0).events
    >>> kept = through([HotPixels(640, 480), Refractory(640, 480, period=1_000)], events)
    >>> len(events), len(kept)
    (116169, 92020)
    """
    for step in filters:
        events = step.apply(events)
    return events


def checked(filters: Any) -> tuple[_Filter, ...]:
    """``filters=`` as a stream or a recording takes it: a sequence of ``astw.filters``
    objects (or None), each a stream of its own (so one per stream), refused at once with
    what to pass.

    >>> len(checked([Refractory(640, 480, period=1_000)]))
    1
    """
    if filters is None:
        return ()
    made = "make one, e.g. astw.filters.HotPixels(width, height)"
    if isinstance(filters, _Filter) or not isinstance(filters, Sequence) or isinstance(filters, str):
        raise TypeError(f"filters must be a list of astw.filters objects, got {filters!r}; {made}")
    for position, step in enumerate(filters):
        if isinstance(step, type) and issubclass(step, _Filter):
            raise TypeError(f"filters[{position}] is the class {step.__name__}, not a filter: {made}")
        if not isinstance(step, _Filter):
            raise TypeError(f"filters[{position}] must be an astw.filters object, got {step!r}; {made}")
    return tuple(filters)


class _Filter:
    _engine: _astw.EventFilter

    def apply(self, events: Events) -> Any:
        """The kept events of a chunk, in its layout (a structured array, a mapping or a tuple
        of columns). A refused chunk (outside the sensor, out of time order) changes nothing.

        >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
        >>> kept = astw.filters.Refractory(640, 480, period=1_000).apply(events)
        >>> kept.dtype == events.dtype, len(events), len(kept)
        (True, 100800, 76830)
        """
        return _select(events, self._engine.kept(prepare(events)))

    def kept(self, events: Events) -> npt.NDArray[np.int64]:
        """The positions of the kept events of a chunk (int64, ascending).

        >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
        >>> positions = astw.filters.Refractory(640, 480, period=1_000).kept(events)
        >>> positions.dtype, len(positions)
        (dtype('int64'), 76830)
        """
        return self._engine.kept(prepare(events))

    def __reduce__(self) -> Any:
        return self._engine.__reduce__()


class Refractory(_Filter):
    """Drops an event when its pixel had an event, kept or not, at most ``period`` before it
    (Tonic's ``RefractoryPeriod``, except that a pixel's first event is always kept).

    >>> x, y, t, p = np.array([5, 5, 5]), np.array([7, 7, 7]), np.array([0, 600, 1_700]), np.array([1, 1, 0])
    >>> Refractory(640, 480, period=1_000).apply((x, y, t, p))[2]  # 600 follows 0 by 600 µs
    array([   0, 1700])
    """

    def __init__(self, width: int, height: int, period: int) -> None:
        self._engine = _astw.EventFilter.refractory(width, height, period)


class BackgroundActivity(_Filter):
    """Keeps an event when one of its four neighbouring pixels had an event less than
    ``window`` before it: isolated noise goes (Tonic's ``Denoise(filter_time=window)``, except
    that events before the first ``window`` are judged like the others).

    >>> x, y, t, p = np.array([5, 6, 300]), np.array([7, 7, 9]), np.array([0, 2_000, 3_000]), np.ones(3, int)
    >>> BackgroundActivity(640, 480, window=10_000).apply((x, y, t, p))[0]  # (6, 7) has a neighbour
    array([6])
    """

    def __init__(self, width: int, height: int, window: int) -> None:
        self._engine = _astw.EventFilter.background_activity(width, height, window)


class HotPixels(_Filter):
    """Drops the events of hot pixels: at the end of each bin of ``period`` (bins
    ``[k * period, (k + 1) * period)``), a pixel with at least ``min_events`` events there and
    ``factor`` times the mean count of its neighbours (or 1, if more) is hot for the next bin.
    ``dropped_pixels`` lists the pixels whose events were dropped.

    The defaults (20 ms bins, 10 times the neighbours, 20 events) catch pixels firing above
    1 kHz on their own.

    >>> t = np.arange(0, 100_000, 200)  # one pixel at 5 kHz for 100 ms
    >>> hot = HotPixels(640, 480, period=20_000, factor=10.0, min_events=20)
    >>> len(hot.apply((np.full(len(t), 3), np.full(len(t), 4), t, np.ones(len(t), np.uint8)))[2])
    100
    >>> hot.dropped_pixels.tolist()  # hot from the first bin's end on: its first 20 ms kept
    [[3, 4]]
    """

    def __init__(
        self, width: int, height: int, period: int = 20_000, factor: float = 10.0, min_events: int = 20
    ) -> None:
        self._engine = _astw.EventFilter.hot_pixels(width, height, period, factor, min_events)

    @property
    def dropped_pixels(self) -> npt.NDArray[np.uint16]:
        """``(N, 2)`` ``(x, y)`` of the pixels whose events were dropped, row-major."""
        return self._engine.dropped_pixels
