"""Event files in: ``astw.read`` (whole recordings) and ``astw.stream`` (bounded chunks).

DAT, EVT 2.0 and EVT 3.0 are decoded in Rust; HDF5 (DSEC, RVT, Prophesee layouts), AEDAT4 and
``.npy`` by their libraries (``_readers``). Every backend yields ``EVENT_DTYPE`` chunks under
one policy, the engine's, for the sensor, time order and time ranges.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
from collections.abc import Iterator
from typing import Any

import numpy as np

from . import _astw
from ._astw import EVENT_DTYPE

#: Formats ``read``/``stream`` know, for ``format=``.
FORMATS: tuple[str, ...] = tuple(_astw.FORMATS)
_RUST = ("dat", "evt2", "evt3")
#: Above this many bytes, sizing a whole file's output for its worst case could ask the OS for
#: more than it lends; such files are read into a growing buffer instead.
_MAX_RESERVE = 1 << 33


def _backend(path: str, format: str | None) -> str | None:
    """The backend that reads ``path``: a Python one by name, or None for the Rust decoders
    (which tell DAT, EVT 2.0 and EVT 3.0 apart by the header)."""
    if format is not None:
        return None if format in _RUST else format
    kind = _astw.detect_format(path)
    return None if kind == "prophesee" else kind


class EventStream:
    """An event file as an iterator of ``EVENT_DTYPE`` chunks of about ``chunk_events`` events,
    with flat memory whatever the file's size. ``width``, ``height`` and ``format`` are known
    as soon as it is opened. One pass, like an open file: a second loop yields nothing, and
    after an error every call raises ``RuntimeError``; read the file again with a new stream.

    ``format``: one of ``FORMATS``, else from the content and the extension. Sensor size comes
    from the file when it says so, else from ``width``/``height``. ``t_start``/``t_end`` keep
    ``t_start <= t < t_end`` (DAT, HDF5 and .npy seek there unless clamped). Out-of-order
    timestamps raise ``ValueError`` naming the position unless ``monotonic="clamp"``.

    >>> np.save("scene.npy", astw.synthetic.bars(640, 480, duration=50_000).events)  # or a .raw, .dat, ...
    >>> events = astw.stream("scene.npy", chunk_events=30_000, width=640, height=480)
    >>> p = astw.Partitioner(astw.Config(width=events.width, height=events.height))
    >>> windows = [w for chunk in events for w in p.push(chunk)] + p.flush()
    >>> events.format, len(windows)
    ('npy', 8)
    """

    def __init__(
        self,
        path: str | bytes | os.PathLike[str] | os.PathLike[bytes],
        chunk_events: int = 1_000_000,
        *,
        format: str | None = None,
        width: int | None = None,
        height: int | None = None,
        t_start: int | None = None,
        t_end: int | None = None,
        monotonic: str = "error",
    ) -> None:
        self.path, self._failed = os.fsdecode(path), ""
        self.chunk_events = _astw._count("chunk_events", chunk_events)
        _astw.check_options(format, width, height, monotonic, t_start, t_end)
        self._options: dict[str, Any] = dict(
            width=width, height=height, monotonic=monotonic, t_start=t_start, t_end=t_end
        )
        kind = _backend(self.path, format)
        if kind is None:
            self._reader = _astw.Reader(self.path, format, **self._options)
            self.format: str = self._reader.format
            self.width: int = self._reader.width
            self.height: int = self._reader.height
            self._chunks: Iterator[np.ndarray] = self._rust()
        else:
            from . import _readers  # h5py, aedat and NumPy's readers, loaded when used

            self.format = kind
            self._chunks = getattr(_readers, kind)(self)

    def __iter__(self) -> Iterator[np.ndarray]:
        return self

    def __next__(self) -> np.ndarray:
        if self._failed:
            raise RuntimeError(self._failed)
        try:
            return next(self._chunks)
        except StopIteration:
            raise
        except BaseException as error:  # the generator is over: the next call would seem the end
            self._failed = f"this stream stopped at {type(error).__name__}: {error}; the rest of {self.path}"
            self._failed += f" was never read: open it again with astw.stream({self.path!r}, ...)"
            raise

    def __repr__(self) -> str:
        return f"EventStream({self.path!r}, format={self.format!r}, width={self.width}, height={self.height})"

    def __reduce__(self) -> Any:
        # A copy would share the open file's read position (each would yield part of it).
        raise TypeError(
            f"an EventStream reads an open file and cannot be pickled or copied; "
            f"open it again where it is needed: astw.stream({self.path!r}, ...)"
        )

    def close(self) -> None:
        """Closes the file now (else when the stream is used up or collected); the stream then
        yields nothing more. ``with astw.stream(path) as events:`` closes it on leaving.

        >>> path = astw.synthetic.write_dat("s.dat", astw.synthetic.bars(64, 48).events, 64, 48)
        >>> with astw.stream(path) as events:
        ...     first = next(events)
        >>> list(events), len(first)
        ([], 20160)
        """
        getattr(self._chunks, "close", lambda: None)()
        self._chunks = iter(())
        self.__dict__.pop("_reader", None)

    def __enter__(self) -> EventStream:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _rust(self) -> Iterator[np.ndarray]:
        return itertools.takewhile(len, map(self._reader.next_chunk, itertools.repeat(self.chunk_events)))


#: Opens an event file for reading in chunks: ``astw.stream(path, chunk_events, **options)``
#: is an :class:`EventStream`.
stream = EventStream


@dataclasses.dataclass(frozen=True)
class Recording:
    """A whole recording: ``events`` (``EVENT_DTYPE``), sensor size, format and path.

    >>> np.save("scene.npy", astw.synthetic.bars(640, 480, duration=50_000).events)
    >>> rec = astw.read("scene.npy", width=640, height=480)
    >>> rec.width, rec.height, rec.format, len(rec)
    (640, 480, 'npy', 100800)
    """

    events: np.ndarray
    width: int
    height: int
    format: str
    path: str

    def __len__(self) -> int:
        return len(self.events)

    def __repr__(self) -> str:
        span = int(self.events["t"][-1] - self.events["t"][0]) if len(self.events) else 0
        return (
            f"Recording({self.path!r}, format={self.format!r}, {self.width} x {self.height}, "
            f"{len(self.events):,} events over {span:,} µs)"
        )


def read(
    path: str | bytes | os.PathLike[str] | os.PathLike[bytes],
    *,
    format: str | None = None,
    width: int | None = None,
    height: int | None = None,
    t_start: int | None = None,
    t_end: int | None = None,
    monotonic: str = "error",
) -> Recording:
    """Reads a whole event file (same options as :func:`stream`).

    >>> np.save("scene.npy", astw.synthetic.bars(640, 480, duration=50_000).events)
    >>> rec = astw.read("scene.npy", width=640, height=480, t_start=10_000, t_end=20_000)
    >>> rec
    Recording('scene.npy', format='npy', 640 x 480, 20,160 events over 9,800 µs)
    >>> int(rec.events["t"].min()), int(rec.events["t"].max())
    (10000, 19800)
    """
    path = os.fsdecode(path)
    options: dict[str, Any] = dict(
        width=width, height=height, monotonic=monotonic, t_start=t_start, t_end=t_end
    )
    _astw.check_options(format, **options)
    kind = _backend(path, format)
    if kind is None:
        # Straight to the Rust reader: one output sized for the file, no chunks to join.
        reader = _astw.Reader(path, format, **options)
        bound = reader.max_remaining_bytes
        try:
            # np.empty: NumPy's allocator (huge pages for large arrays) and no zeroing; the
            # pages past what is written are never touched.
            out = np.empty(bound, dtype=np.uint8) if bound <= _MAX_RESERVE else None
        except MemoryError:  # a worst case the OS will not lend (an address-space limit)
            out = None
        decoded = reader.read_all() if out is None else out[: reader.read_into(out)].view(EVENT_DTYPE)
        return Recording(decoded, reader.width, reader.height, reader.format, path)
    events = stream(path, 1 << 22, format=kind, **options)
    data = np.concatenate([np.zeros(0, EVENT_DTYPE), *events])
    return Recording(data, events.width, events.height, events.format, events.path)
