"""Frames: ASTW windows as the tensors detection and tracking networks take, rendered by the
engine (``rust/astw-py/src/frames.rs``)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, overload

import numpy as np
import numpy.typing as npt

from . import _astw
from ._astw import Config
from ._events import Events, prepare, times
from .filters import checked, through

#: The representations of SPEC.md section 5 (``"exp_time_surface"``, with ``tau``, is one more).
KINDS = ("count", "binary", "time_surface", "voxel", "stacked_histogram")

FrameBatch = tuple[npt.NDArray[np.int64], npt.NDArray[Any]]
#: With ``out=``: out[:K] as its own type (a tensor for a tensor), else a NumPy view.
OutBatch = tuple[npt.NDArray[np.int64], Any]

__all__ = ["KINDS", "FrameStream", "channels", "frames", "rvt_stacked_histogram"]


def channels(
    kind: str = "count", *, bins: int | None = None, cutoff: int = 10, tau: int | None = None
) -> int:
    """The number of channels C of a representation's frames, once its arguments are checked
    (``ValueError``/``TypeError`` as :func:`frames` would raise them).

    >>> channels("stacked_histogram", bins=10)
    20
    """
    return _astw.channels(kind, bins=bins, cutoff=cutoff, tau=tau)


@overload
def frames(
    events: Events,
    config: Config,
    kind: str = "count",
    *,
    bins: int | None = None,
    cutoff: int = 10,
    t0: int | None = None,
    at: Any = None,
    threads: int | None = None,
    dtype: Any = None,
    tau: int | None = None,
    filters: Sequence[Any] = (),
    out: None = None,
) -> FrameBatch: ...


@overload
def frames(
    events: Events,
    config: Config,
    kind: str = "count",
    *,
    bins: int | None = None,
    cutoff: int = 10,
    t0: int | None = None,
    at: Any = None,
    threads: int | None = None,
    dtype: Any = None,
    tau: int | None = None,
    filters: Sequence[Any] = (),
    out: Any,
) -> OutBatch: ...


def frames(
    events: Events,
    config: Config,
    kind: str = "count",
    *,
    bins: int | None = None,
    cutoff: int = 10,
    t0: int | None = None,
    at: Any = None,
    threads: int | None = None,
    dtype: Any = None,
    tau: int | None = None,
    filters: Sequence[Any] = (),
    out: Any = None,
) -> FrameBatch | OutBatch:
    """Frames of a whole recording: ``(t_end (K,), frames (K, C, height, width))``.

    Each patch of each window is rendered over its own window ``[t_end - lookback, t_end)``: ``kind`` is
    "count" (C = 2, per polarity), "binary" (C = 1), "time_surface" (C = 2), "exp_time_surface" (C = 2,
    ``exp(-(t_end - t_last) / tau)``, ``tau`` in time units), "voxel" (C = bins, default 5) or
    "stacked_histogram" (C = 2 * bins, default 10, counts clipped at ``cutoff``). Windows render in
    parallel on ``threads`` threads (1 to 256, None = one per core; never more than there are frames) with
    the GIL released; the result is one C-contiguous array (float32, or ``dtype="int16"``/``"uint8"``:
    rounded and saturated, RVT's uint8 a quarter of the bytes) that ``torch.from_numpy`` takes without a
    copy. With more than one thread the recording is grouped by patch once (24 bytes per event) so that
    every thread can read any window, when that takes at most 1 GiB or no more than the frames themselves
    (else one thread renders); fixed windows (``Config.fixed``) and a single patch need no grouping.
    ``threads=1`` keeps the engine's memory bounded as in streaming.

    ``at``: times (int64) to sample at, e.g. a detection dataset's label timestamps. Then frame ``i`` is
    the latest window with ``t_end <= at[i]``, and ``t_end[i]`` says which; memory is proportional to
    ``len(at)``, not to the number of windows. A time before ``t_start + dt_min`` raises ``ValueError``;
    one before the first tick of a controller that waits for its events (occupancy, events) takes an empty
    frame with ``t_end = t_start``, never a later window (docs/algorithm.md). Frames too large to allocate
    raise ``MemoryError`` before any work, naming their size. ``filters`` (``astw.filters`` objects) take
    the recording first. Ctrl-C stops the call (``KeyboardInterrupt``), an ``out=`` then partly written.

    ``out``: memory to render into instead of a new array, reused from call to call: a C-contiguous
    writable array ``(K', C, height, width)`` with ``K' >= K`` (a NumPy array, a PyTorch tensor, pinned or
    not, through DLPack, or any buffer), in ``dtype`` (or giving it). Its first ``K`` frames are cleared
    and written; the result is ``out[:K]``, a view of out's own type (a tensor for a tensor), or a NumPy
    view for other buffers.

    >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
    >>> cfg = Config(width=640, height=480)
    >>> t_end, x = frames(events, cfg, "voxel", bins=5)
    >>> x.shape, x.dtype
    ((8, 5, 480, 640), dtype('float32'))
    >>> label_times = np.array([20_000, 45_000])
    >>> t_end, x = frames(events, cfg, "stacked_histogram", at=label_times, dtype="uint8")
    >>> t_end.tolist(), x.shape
    ([17043, 38691], (2, 20, 480, 640))
    """
    sample = None if at is None else times(at)
    if filters:
        events = through(checked(filters), events)
    options: dict[str, Any] = dict(bins=bins, cutoff=cutoff, tau=tau, dtype=dtype)
    return _astw.frames(prepare(events), config, kind, **options, t0=t0, at=sample, threads=threads, out=out)


class FrameStream(_astw.FrameStream):
    """Frames of a live stream, for camera loops: push chunks and get ``(t_end (k,), frames
    (k, C, height, width))`` for the windows each chunk completes, with no Python object per
    window or event; ``lookback`` holds the grids of the frames the last call returned;
    ``dtype`` as for :func:`frames`. With ``at`` (non-decreasing times), each requested time's
    frame comes out as soon as its window is settled, so a stream of label times is answered on
    the fly (a time before a waiting first tick takes an empty frame, as in :func:`frames`).

    The frames equal those of :func:`frames` on the whole stream, however it is split, and on any number
    of ``threads`` (None: one per core), over which the partitioner's buffer is worked as
    ``Partitioner(threads=)`` does; the frames render on the calling thread. A call's room is a frame per
    ``dt_min``, or where that does not fit (after a long pause), the frames it completes, counted first;
    past a pause whose frames could not be allocated, or for a chunk the buffer has no room for, it raises
    ``MemoryError`` and changes nothing. Any thread may call it; calls take turns.

    ``filters`` (``astw.filters`` objects) take every chunk first, in order; a chunk is
    checked before they see it, so a refused chunk changes neither.

    Frames into memory that is reused: ``push``, ``advance`` and ``flush`` take ``out=``, an array ``(K',
    C, height, width)`` of the stream's dtype (NumPy, a PyTorch tensor through DLPack, any writable
    buffer) that is cleared and written from its first frame, refused unchanged if the call may complete
    more than ``K'`` frames (``most_frames(chunk)`` says how many), and returned as ``out[:k]`` like
    ``frames(out=)``; or ``ring=N`` keeps N buffers of its own and writes each call's frames into the
    next, clearing only what its last frames wrote: a frame a call returns stays valid until N more calls
    have been made, then it is overwritten. ``out=`` on a ring stream is written, the ring left as it was.
    Ctrl-C stops a long call as it does a ``Partitioner``'s, and the stream then refuses every call.

    >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
    >>> stream = FrameStream(Config(width=640, height=480), "stacked_histogram", dtype="uint8")
    >>> for chunk in np.array_split(events, 4):  # a camera's chunks
    ...     t_end, x = stream.push(chunk)  # the frames this chunk completes (maybe none)
    >>> t_end, x = stream.flush()  # the rest, at end of stream
    >>> t_end.tolist(), x.shape
    ([57072], (1, 20, 480, 640))
    """

    def __new__(
        cls,
        config: Config,
        kind: str = "count",
        *,
        bins: int | None = None,
        cutoff: int = 10,
        t0: int | None = None,
        at: Any = None,
        dtype: Any = None,
        tau: int | None = None,
        ring: int | None = None,
        threads: int | None = None,
        filters: Sequence[Any] = (),
    ) -> FrameStream:
        sample = None if at is None else times(at)
        options: dict[str, Any] = dict(bins=bins, cutoff=cutoff, tau=tau, dtype=dtype)
        self = super().__new__(cls, config, kind, **options, t0=t0, at=sample, ring=ring, threads=threads)
        self._filters = checked(filters)
        return self

    _filters: tuple[Any, ...]

    def check(self, events: Events) -> None:
        """Raises what ``push`` would raise for ``events``, without taking them."""
        super().check(prepare(events))

    def _kept(self, events: Events) -> Any:
        """``events`` prepared, through the stream's filters once the stream accepts it."""
        if not self._filters:
            return prepare(events)
        self.check(events)
        return prepare(through(self._filters, events))

    @overload
    def push(self, events: Events, out: None = None) -> FrameBatch: ...
    @overload
    def push(self, events: Events, out: Any) -> OutBatch: ...
    def push(self, events: Events, out: Any = None) -> FrameBatch | OutBatch:
        """Appends a chunk (any layout ``astw.partition`` takes); returns the frames it completes
        (into ``out`` if given). A refused chunk changes nothing.

        >>> stream = FrameStream(Config(width=8, height=8))
        >>> x, y, t, p = np.array([3, 4]), np.array([4, 4]), np.array([0, 2_500]), np.array([1, 0])
        >>> t_end, x = stream.push((x, y, t, p))
        >>> t_end.tolist(), x.shape, x[:, 1, 4, 3].tolist()  # channel 1: ON events
        ([1000], (1, 2, 8, 8), [1.0])
        """
        return super().push(self._kept(events), out)

    def most_frames(self, events: Events) -> int:
        """The most frames ``push(events)`` may complete: the first dimension an ``out=``
        for it needs (a frame per ``dt_min``; counted, where those could not be allocated).

        >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
        >>> stream = FrameStream(Config(width=640, height=480), dtype="int16")
        >>> chunk = events[:100_000]
        >>> out = np.empty((stream.most_frames(chunk), 2, 480, 640), np.int16)  # reused
        >>> t_end, x = stream.push(chunk, out=out)
        >>> x.base is out, len(x) <= len(out)
        (True, True)
        """
        return super().most_frames(prepare(events))

    def batches(self, events: Events, max_bytes: int = 1 << 28) -> Iterator[FrameBatch]:  # type: ignore[override]
        """Appends a chunk in ``(t_end, frames)`` batches of at most ``max_bytes`` of frames in the stream's
        dtype (at least one engine step's: up to 3 frames, more where ``at`` asks a window for several times),
        however many windows it completes (a hot pixel at short windows completes thousands). Checked whole
        first: a refused chunk changes nothing; a batch that cannot be allocated raises MemoryError before
        its step changes anything (``next`` tries it again). Another call on the stream ends them.

        >>> events = astw.synthetic.bars(640, 480, duration=50_000).events
        >>> stream = FrameStream(Config(width=640, height=480))
        >>> budget = 3 * 2 * 480 * 640 * 4  # three float32 count frames
        >>> [len(x) for t_end, x in stream.batches(events, max_bytes=budget)]
        [1, 1, 1, 1, 1, 1, 1]
        """
        return super().batches(self._kept(events), max_bytes)


def rvt_stacked_histogram(
    events: Events, height: int, width: int, *, bins: int = 10, cutoff: int = 10
) -> npt.NDArray[np.uint8]:
    """RVT's own stacked histogram of ``events`` (in time order), bit for bit: uint8
    ``(2 * bins, height, width)``, channel ``p * bins + b`` with ``b`` from the events' own first
    and last timestamps in float32, counts wrapping past 255 as RVT's fast mode does, then
    clipped at ``cutoff``. The baseline to check a pipeline against (``docs/algorithm.md``).

    >>> events = astw.synthetic.bars(640, 480, duration=100_000).events
    >>> t, t_label = events["t"], 80_000
    >>> rvt_stacked_histogram(events[(t > t_label - 50_000) & (t <= t_label)], 480, 640).shape
    (20, 480, 640)
    """
    return _astw.rvt_stacked_histogram(prepare(events), height, width, bins=bins, cutoff=cutoff)
