"""Frames: ASTW windows as the tensors detection and tracking networks take."""

from __future__ import annotations

import threading
from typing import Any, NoReturn

import numpy as np
import numpy.typing as npt

from . import _astw
from ._config import Config, integer
from ._events import Events, prepare
from ._partition import refuse_pickling, time_argument

#: The representations of SPEC.md section 5.
KINDS = ("count", "binary", "time_surface", "voxel", "stacked_histogram")


def _times(at: Any) -> npt.NDArray[np.int64]:
    times = np.asarray(at)
    if times.ndim == 0:
        times = times.reshape(1)
    if times.ndim != 1:
        raise ValueError(f"at must be a 1-D array of times, got shape {times.shape}")
    if times.size and times.dtype.kind not in "iu":
        raise TypeError(
            f"at must be integer timestamps, got {times.dtype}; for seconds use (at * 1e6).astype('int64')"
        )
    if times.dtype.kind == "u" and times.size and times.max() > np.iinfo(np.int64).max:
        raise ValueError("at holds times above the int64 range")
    return np.ascontiguousarray(times, dtype=np.int64)


def _threads(threads: int | None) -> int:
    if threads is None:
        return 0  # rayon's default: one per core
    count = integer("threads", threads, "a whole number >= 1 (or None for one per core)")
    if count < 1:
        raise ValueError(f"threads must be a whole number >= 1 (or None for one per core), got {count}")
    return count


def channels(kind: str = "count", *, bins: int | None = None, cutoff: int = 10) -> int:
    """The number of channels C of a representation's frames, once its arguments are checked
    (``ValueError``/``TypeError`` as :func:`frames` would raise them).

    >>> channels("stacked_histogram", bins=10)
    20
    """
    _check_representation(kind, bins, cutoff)
    return _astw.channels(kind, None if bins is None else int(bins), int(cutoff))


def _check_representation(kind: object, bins: object, cutoff: object) -> None:
    """The types of a representation's arguments (the engine checks their values)."""
    if not isinstance(kind, str):
        raise TypeError(f"kind must be one of {', '.join(KINDS)}; got {kind!r}")
    for name, value in (("bins", bins), ("cutoff", cutoff)):
        if value is not None:
            integer(name, value)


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
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]:
    """Frames of a whole recording: ``(t_end (K,), frames (K, C, height, width))``.

    Each patch of each window is rendered over its own window ``[t_end - lookback, t_end)``:
    ``kind`` is "count" (C = 2, per polarity), "binary" (C = 1), "time_surface" (C = 2),
    "voxel" (C = bins, default 5) or "stacked_histogram" (C = 2 * bins, default 10, counts
    clipped at ``cutoff``). Windows render in parallel on ``threads`` threads (None = one per
    core; never more than there are frames) with the GIL released; the result is one
    C-contiguous float32 array that ``torch.from_numpy`` takes without a copy. With more than
    one thread the recording is grouped by patch once (24 bytes per event) so that every thread
    can read any window, when that takes at most 1 GiB or no more than the frames themselves
    (else one thread renders); fixed windows (``Config.fixed``) and a single patch need no
    grouping, since each of their windows is one time range of the stream. ``threads=1`` keeps
    the engine's memory bounded as in streaming.

    ``at``: times (int64) to sample at, e.g. a detection dataset's label timestamps. Then frame
    ``i`` is the latest window with ``t_end <= at[i]``, and ``t_end[i]`` says which; memory is
    proportional to ``len(at)``, not to the number of windows. A time before the first tick
    raises ``ValueError``. Frames that could not be allocated (at least one per ``dt_max`` of
    the stream without ``at``) raise ``MemoryError`` before any work, naming their size.

    >>> t_end, x = frames(events, Config(width=640, height=480), "voxel", bins=5)
    >>> x.shape                                     # (K, 5, 480, 640)
    >>> _, x = frames(events, cfg, "stacked_histogram", at=labels["t"])
    """
    if not isinstance(config, Config):
        raise TypeError(f"config must be an astw.Config, got {type(config).__name__}")
    _check_representation(kind, bins, cutoff)
    t0 = None if t0 is None else time_argument("t0", t0)
    chunk = prepare(events, config.width, config.height)
    times = None if at is None else _times(at)
    return _astw.frames(
        config._engine_arguments(),
        kind,
        None if bins is None else int(bins),
        int(cutoff),
        t0,
        times,
        _threads(threads),
        records=chunk.records,
        columns=chunk.columns,
    )


FrameBatch = tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]


class FrameStream:
    """Frames of a live stream, for camera loops: push chunks and get ``(t_end (k,), frames
    (k, C, height, width))`` for the windows each chunk completes, with no Python object per
    window or event. With ``at`` (non-decreasing times), each requested time's frame comes out
    as soon as its window is settled, so a stream of label times is answered on the fly.

    The frames equal those of :func:`frames` on the whole stream, however it is split. A push
    (or ``advance``) past a pause whose frames could not be allocated raises ``MemoryError``
    and changes nothing: ``advance`` through the pause in steps, taking its frames a few at a
    time.

    >>> stream = FrameStream(Config(width=640, height=480), "stacked_histogram")
    >>> t_end, x = stream.push(chunk)      # frames completed by this chunk (maybe none)
    >>> t_end, x = stream.flush()          # the rest, at end of stream
    """

    def __init__(
        self,
        config: Config,
        kind: str = "count",
        *,
        bins: int | None = None,
        cutoff: int = 10,
        t0: int | None = None,
        at: Any = None,
    ) -> None:
        if not isinstance(config, Config):
            raise TypeError(f"config must be an astw.Config, got {type(config).__name__}")
        _check_representation(kind, bins, cutoff)
        self.config, self.kind = config, kind
        times = None if at is None else _times(at)
        start = None if t0 is None else time_argument("t0", t0)
        bins = None if bins is None else int(bins)
        self._engine = _astw.FrameEngine(config._engine_arguments(), kind, bins, int(cutoff), start, times)
        # Calls from several threads take turns (the engine is not reentrant: a monitoring
        # thread may read `buffered` while another pushes).
        self._lock = threading.Lock()
        gy, gx = config.grid
        #: Lookback grids ``(k, gy, gx)`` of the frames the last call returned.
        self.lookback: npt.NDArray[np.int64] = np.zeros((0, gy, gx), dtype=np.int64)

    def push(self, events: Events) -> FrameBatch:
        """Appends a chunk (any layout ``astw.partition`` takes); returns the frames it completes.
        A refused chunk changes nothing.

        >>> t_end, x = FrameStream(Config(width=8, height=8)).push(chunk)
        """
        chunk = prepare(events, self.config.width, self.config.height)
        with self._lock:
            return self._keep(chunk.push(self._engine))

    def advance(self, t: int) -> FrameBatch:
        """Declares that no event earlier than ``t`` will come; returns the frames that completes.

        >>> t_end, x = FrameStream(Config(width=8, height=8), t0=0).advance(1_000)
        """
        t = time_argument("t", t)
        with self._lock:
            return self._keep(self._engine.advance(t))

    def flush(self) -> FrameBatch:
        """Ends the stream and returns the remaining frames.

        >>> t_end, x = stream.flush()
        """
        with self._lock:
            return self._keep(self._engine.flush())

    def _keep(self, out: tuple[Any, Any, Any]) -> FrameBatch:
        t_end, data, self.lookback = out
        return t_end, data

    @property
    def buffered(self) -> int:
        """Events held in the buffer now."""
        with self._lock:
            return int(self._engine.buffered)

    @property
    def pushed(self) -> int:
        """Events accepted so far."""
        with self._lock:
            return int(self._engine.pushed)

    @property
    def finished(self) -> bool:
        """True after ``flush()``."""
        with self._lock:
            return bool(self._engine.finished)

    def __reduce__(self) -> NoReturn:
        refuse_pickling(self)

    def __repr__(self) -> str:
        return (
            f"FrameStream({self.config!r}, {self.kind!r}, pushed={self.pushed}, "
            f"buffered={self.buffered}, finished={self.finished})"
        )
