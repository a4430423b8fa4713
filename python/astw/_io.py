"""Event files in: ``astw.read`` (whole recordings) and ``astw.stream`` (bounded chunks).

DAT, EVT 2.0 and EVT 3.0 are decoded in Rust; HDF5 (DSEC layout) goes through h5py with
hdf5plugin's filters, AEDAT4 through the ``aedat`` package, ``.npy`` through NumPy. Every
backend yields ``EVENT_DTYPE`` chunks under one policy for time order and time ranges.
"""

from __future__ import annotations

import dataclasses
import numbers
import os
from collections.abc import Iterator
from typing import Any

import numpy as np

from . import _astw
from ._config import integer
from ._events import EVENT_DTYPE

#: Formats ``read``/``stream`` know, for ``format=``.
FORMATS = ("dat", "evt2", "evt3", "hdf5", "aedat4", "npy")
_RUST = ("dat", "evt2", "evt3")
#: Above this many bytes, sizing a whole file's output for its worst case could ask the OS for
#: more than it lends; such files are read into a growing buffer instead.
_MAX_RESERVE = 1 << 33
_EXTENSIONS = {".dat": "dat", ".h5": "hdf5", ".hdf5": "hdf5", ".aedat4": "aedat4", ".npy": "npy"}


def _detect(path: str) -> str | None:
    """The format from the content, then the extension; None: the Rust reader decides (RAW)."""
    with open(path, "rb") as file:
        head = file.read(16)
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head.startswith(b"\x89HDF\r\n\x1a\n"):
        return "hdf5"
    if head.startswith(b"#!AER-DAT4"):
        return "aedat4"
    if head.startswith(b"%"):
        return None  # a Prophesee text header: DAT or EVT, which the header says
    extension = os.path.splitext(path)[1].lower()
    if extension in _EXTENSIONS:
        return _EXTENSIONS[extension]
    if extension == ".raw":
        return None
    raise ValueError(f"{path}: unknown event file format; pass format= one of {', '.join(FORMATS)}")


def _check_options(width: object, height: object, t_start: object, t_end: object, monotonic: object) -> None:
    """Refuses bad reader options before the file is opened, each error saying what is accepted."""
    for name, value, rule in (("width", width, (1, 65535)), ("height", height, (1, 65535))):
        if value is None:
            continue
        if not rule[0] <= integer(name, value, "an integer number of pixels") <= rule[1]:
            raise ValueError(f"{name} must be between {rule[0]} and {rule[1]} pixels, got {value}")
    for name, value in (("t_start", t_start), ("t_end", t_end)):
        if value is not None:
            integer(name, value, "an integer timestamp (µs by convention)", "; for seconds use int(t * 1e6)")
    if isinstance(t_start, numbers.Integral) and isinstance(t_end, numbers.Integral) and t_start > t_end:
        raise ValueError(
            f"t_start = {t_start} is after t_end = {t_end}: the events kept satisfy t_start <= t < t_end"
        )
    if monotonic not in ("error", "clamp"):
        raise ValueError(f'monotonic must be "error" or "clamp", got {monotonic!r}')


def _geometry(
    path: str, width: int | None, height: int | None, found: tuple[int, int] | None
) -> tuple[int, int]:
    if found is not None:
        return found
    if width is None or height is None:
        missing = " and ".join(name for name, v in (("width=", width), ("height=", height)) if v is None)
        raise ValueError(f"{path}: the file does not give the sensor size; pass {missing}")
    return int(width), int(height)


class _Policy:
    """Time order, time range and sensor checks for the Python backends, across chunks."""

    def __init__(
        self,
        path: str,
        width: int,
        height: int,
        monotonic: str,
        t_start: int | None,
        t_end: int | None,
    ):
        self.path, self.width, self.height, self.monotonic = path, width, height, monotonic
        self.t_start, self.t_end = t_start, t_end
        self.last: int | None = None
        self.seen = 0
        self.done = False

    def apply(self, x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray, where: str) -> np.ndarray:
        """One chunk in; the wanted events out as ``EVENT_DTYPE``. ``where`` names the unit of
        positions in messages (e.g. "event")."""
        t = np.asarray(t).astype(np.int64)
        bad = (
            (np.asarray(x) < 0)
            | (np.asarray(x) >= self.width)
            | (np.asarray(y) < 0)
            | (np.asarray(y) >= self.height)
        )
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"{self.path}: {where} {self.seen + i} at x={x[i]}, y={y[i]} lies outside the "
                f"{self.width} x {self.height} sensor"
            )
        previous = np.r_[self.last if self.last is not None else np.iinfo(np.int64).min, t[:-1]]
        back = t < previous
        if back.any():
            i = int(np.argmax(back))
            if self.monotonic == "error":
                raise ValueError(
                    f"{self.path}: timestamp {t[i]} of {where} {self.seen + i} is below the previous "
                    f'{previous[i]}; the file is out of order: pass monotonic="clamp" to clamp to the '
                    "running maximum"
                )
            t = np.maximum.accumulate(np.r_[previous[0], t])[1:]
        self.seen += len(t)
        if len(t):
            self.last = int(t[-1])
        keep = np.ones(len(t), dtype=bool)
        if self.t_start is not None:
            keep &= t >= self.t_start
        if self.t_end is not None:
            keep &= t < self.t_end
            if len(t) and t[-1] >= self.t_end:
                self.done = True
        out = np.empty(int(keep.sum()), dtype=EVENT_DTYPE)
        out["x"], out["y"], out["t"] = np.asarray(x)[keep], np.asarray(y)[keep], t[keep]
        out["p"] = np.asarray(p)[keep] > 0
        return out


class EventStream:
    """An event file as an iterator of ``EVENT_DTYPE`` chunks of about ``chunk_events`` events,
    with flat memory whatever the file's size. ``width``, ``height`` and ``format`` are known
    as soon as it is opened. One pass, like an open file: a second loop over the same stream
    yields nothing, so read the file again with a new ``astw.stream(...)``.

    >>> events = astw.stream("drive.raw", chunk_events=1_000_000)
    >>> p = astw.Partitioner(astw.Config(width=events.width, height=events.height))
    >>> for chunk in events:
    ...     windows = p.push(chunk)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        chunk_events: int = 1_000_000,
        *,
        format: str | None = None,
        width: int | None = None,
        height: int | None = None,
        t_start: int | None = None,
        t_end: int | None = None,
        monotonic: str = "error",
    ) -> None:
        self.path = os.fspath(path)
        chunk_events = integer("chunk_events", chunk_events, "a whole number >= 1")
        if chunk_events < 1:
            raise ValueError(f"chunk_events must be a whole number >= 1, got {chunk_events}")
        if format is not None and format not in FORMATS:
            raise ValueError(f"unknown format {format!r}; choose one of {', '.join(FORMATS)}")
        _check_options(width, height, t_start, t_end, monotonic)
        self.chunk_events = chunk_events
        self._options = (width, height, t_start, t_end, monotonic)
        # Prophesee files are recognized by the Rust reader from their header itself.
        suffix = os.path.splitext(self.path)[1].lower()
        kind = format if format is not None else None if suffix in (".raw", ".dat") else _detect(self.path)
        if kind is None or kind in _RUST:
            self._reader = _astw.FileReader(self.path, kind, width, height, monotonic, t_start, t_end)
            self.format: str = self._reader.format
            self.width: int = self._reader.width
            self.height: int = self._reader.height
            self._chunks: Iterator[np.ndarray] = self._rust()
        else:
            self.format = kind
            opener = {"npy": self._npy, "hdf5": self._hdf5, "aedat4": self._aedat4}[kind]
            self._chunks = opener()

    def __iter__(self) -> Iterator[np.ndarray]:
        return self._chunks

    def __next__(self) -> np.ndarray:
        return next(self._chunks)

    def __repr__(self) -> str:
        return f"EventStream({self.path!r}, format={self.format!r}, width={self.width}, height={self.height})"

    def _rust(self) -> Iterator[np.ndarray]:
        while True:
            chunk: np.ndarray = self._reader.next_chunk(self.chunk_events)
            if not len(chunk):
                return
            yield chunk

    def _policy(self, found: tuple[int, int] | None) -> _Policy:
        width, height, t_start, t_end, monotonic = self._options
        self.width, self.height = _geometry(self.path, width, height, found)
        return _Policy(self.path, self.width, self.height, monotonic, t_start, t_end)

    def _npy(self) -> Iterator[np.ndarray]:
        try:
            data = np.load(self.path, mmap_mode="r", allow_pickle=False)
        except (ValueError, EOFError) as error:
            raise ValueError(f"{self.path}: not a readable .npy event array ({error})") from None
        if data.dtype.names is None or not {"x", "y", "t"} <= set(data.dtype.names):
            raise ValueError(
                f"{self.path}: a .npy event file needs a structured array with fields x, y, t, p"
            )
        polarity = "p" if "p" in data.dtype.names else "on"
        policy = self._policy(None)
        return self._slices(
            policy,
            len(data),
            lambda a, b: (data["x"][a:b], data["y"][a:b], data["t"][a:b], data[polarity][a:b]),
        )

    def _slices(self, policy: _Policy, n: int, read: Any, start: int = 0) -> Iterator[np.ndarray]:
        for a in range(start, n, self.chunk_events):
            x, y, t, p = read(a, min(a + self.chunk_events, n))
            chunk = policy.apply(x, y, t, p, where="event")
            if len(chunk):
                yield chunk
            if policy.done:
                return

    def _hdf5(self) -> Iterator[np.ndarray]:
        try:
            import h5py
        except ImportError:
            raise ImportError('reading HDF5 needs h5py: pip install "astw[hdf5]"') from None
        try:
            import hdf5plugin  # noqa: F401  (registers blosc/zstd/lz4 filters for DSEC files)
        except ImportError:
            pass
        file = h5py.File(self.path, "r")
        if "events" not in file or not all(k in file["events"] for k in "xytp"):
            file.close()
            raise ValueError(
                f"{self.path}: an HDF5 event file needs events/x, events/y, events/t, events/p (DSEC)"
            )
        events = file["events"]
        offset = int(file["t_offset"][()]) if "t_offset" in file else 0
        found = None
        if "width" in file.attrs and "height" in file.attrs:
            found = (int(file.attrs["width"]), int(file.attrs["height"]))
        policy = self._policy(found)
        n = len(events["t"])
        start = 0
        if policy.t_start is not None and "ms_to_idx" in file:
            # ms_to_idx[m]: first event at or after m milliseconds (relative to t_offset).
            table = file["ms_to_idx"]
            m = (policy.t_start - offset) // 1000
            start = int(table[min(max(m, 0), len(table) - 1)]) if m >= 0 else 0
            policy.seen = start

        def read(a: int, b: int) -> tuple[np.ndarray, ...]:
            return (
                events["x"][a:b],
                events["y"][a:b],
                events["t"][a:b].astype(np.int64) + offset,
                events["p"][a:b],
            )

        def chunks() -> Iterator[np.ndarray]:
            with file:
                yield from self._slices(policy, n, read, start)

        return chunks()

    def _aedat4(self) -> Iterator[np.ndarray]:
        try:
            import aedat
        except ImportError:
            raise ImportError('reading AEDAT4 needs the aedat package: pip install "astw[aedat]"') from None
        try:
            decoder = aedat.Decoder(self.path)
        except Exception as error:  # the decoder raises its own error types
            raise ValueError(f"{self.path}: not a readable AEDAT4 file ({error})") from None
        streams = {i: s for i, s in decoder.id_to_stream().items() if s.get("type") == "events"}
        if not streams:
            raise ValueError(f"{self.path}: the AEDAT4 file has no event stream")
        stream_id, info = next(iter(streams.items()))
        policy = self._policy((int(info["width"]), int(info["height"])))

        def chunks() -> Iterator[np.ndarray]:
            pending: list[np.ndarray] = []
            size = 0
            try:
                for packet in decoder:
                    if packet.get("stream_id") != stream_id or "events" not in packet:
                        continue
                    pending.append(packet["events"])
                    size += len(packet["events"])
                    if size >= self.chunk_events:
                        yield from self._flush(policy, pending)
                        pending, size = [], 0
                        if policy.done:
                            return
            except (RuntimeError, OSError) as error:
                raise ValueError(f"{self.path}: corrupt AEDAT4 data ({error})") from None
            yield from self._flush(policy, pending)

        return chunks()

    @staticmethod
    def _flush(policy: _Policy, packets: list[np.ndarray]) -> Iterator[np.ndarray]:
        if not packets:
            return
        events = np.concatenate(packets)
        chunk = policy.apply(events["x"], events["y"], events["t"], events["on"], where="event")
        if len(chunk):
            yield chunk


def stream(
    path: str | os.PathLike[str],
    chunk_events: int = 1_000_000,
    *,
    format: str | None = None,
    width: int | None = None,
    height: int | None = None,
    t_start: int | None = None,
    t_end: int | None = None,
    monotonic: str = "error",
) -> EventStream:
    """Opens an event file for reading in chunks (see :class:`EventStream`).

    ``format``: one of ``FORMATS``, else from the content and the extension. Sensor size comes
    from the file when it says so, else from ``width``/``height``. ``t_start``/``t_end`` keep
    ``t_start <= t < t_end`` (DAT and DSEC HDF5 seek straight there). Out-of-order timestamps
    raise ``ValueError`` naming the position unless ``monotonic="clamp"``.

    >>> for chunk in astw.stream("drive.raw", chunk_events=500_000):
    ...     print(len(chunk), chunk["t"][0])
    """
    return EventStream(
        path,
        chunk_events,
        format=format,
        width=width,
        height=height,
        t_start=t_start,
        t_end=t_end,
        monotonic=monotonic,
    )


@dataclasses.dataclass(frozen=True)
class Recording:
    """A whole recording: ``events`` (``EVENT_DTYPE``), sensor size, format and path.

    >>> rec = astw.read("drive.raw")
    >>> rec.width, rec.height, rec.format, len(rec)
    (1280, 720, 'evt3', 4218843)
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
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    width: int | None = None,
    height: int | None = None,
    t_start: int | None = None,
    t_end: int | None = None,
    monotonic: str = "error",
) -> Recording:
    """Reads a whole event file (same options as :func:`stream`).

    >>> rec = astw.read("drive.raw")
    >>> rec.events, rec.width, rec.height, rec.format
    """
    path = os.fspath(path)
    if format is not None and format not in FORMATS:
        raise ValueError(f"unknown format {format!r}; choose one of {', '.join(FORMATS)}")
    _check_options(width, height, t_start, t_end, monotonic)
    suffix = os.path.splitext(path)[1].lower()
    kind = format if format is not None else None if suffix in (".raw", ".dat") else _detect(path)
    if kind is None or kind in _RUST:
        # Straight to the Rust reader: one output sized for the file, no chunks to join.
        reader = _astw.FileReader(path, kind, width, height, monotonic, t_start, t_end)
        bound = reader.max_remaining_bytes
        if bound > _MAX_RESERVE:
            decoded = reader.read_all()
        else:
            # np.empty: NumPy's allocator (huge pages for large arrays) and no zeroing; the
            # pages past what is written are never touched.
            buffer = np.empty(bound, dtype=np.uint8)
            decoded = buffer[: reader.read_into(buffer)].view(EVENT_DTYPE)
        return Recording(decoded, reader.width, reader.height, reader.format, path)
    events = stream(
        path,
        1 << 22,
        format=kind,
        width=width,
        height=height,
        t_start=t_start,
        t_end=t_end,
        monotonic=monotonic,
    )
    chunks = list(events)
    data = np.concatenate(chunks) if chunks else np.zeros(0, dtype=EVENT_DTYPE)
    return Recording(data, events.width, events.height, events.format, events.path)
