"""Event files in: ``astw.read`` (whole recordings) and ``astw.stream`` (bounded chunks).

DAT, EVT 2.0 and EVT 3.0 are decoded in Rust; HDF5 (DSEC layout) goes through h5py with
hdf5plugin's filters, AEDAT4 through the ``aedat`` package, ``.npy`` through NumPy. Every
backend yields ``EVENT_DTYPE`` chunks under one policy for time order and time ranges.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator
from typing import Any

import numpy as np

from . import _astw
from ._astw import EVENT_DTYPE

integer = _astw._integer

#: Formats ``read``/``stream`` know, for ``format=``.
FORMATS: tuple[str, ...] = tuple(_astw.FORMATS)
_RUST = ("dat", "evt2", "evt3")
#: Above this many bytes, sizing a whole file's output for its worst case could ask the OS for
#: more than it lends; such files are read into a growing buffer instead.
_MAX_RESERVE = 1 << 33
#: Timestamps lie within ±2^62 (the engine's limit).
_LIMIT = 1 << 62


def _backend(path: str, format: str | None) -> str | None:
    """The backend that reads ``path``: a Python one by name, or None for the Rust decoders
    (which tell DAT, EVT 2.0 and EVT 3.0 apart by the header)."""
    if format is not None:
        return None if format in _RUST else format
    kind = _astw.detect_format(path)
    return None if kind == "prophesee" else kind


def _integers(path: str, name: str, values: Any) -> np.ndarray:
    """A decoded column as int64, refused unless the file stores integers (a float or string
    column would be truncated or parsed silently)."""
    values = np.asarray(values)
    if values.dtype.kind not in "iub" or values.ndim != 1:
        raise ValueError(
            f"{path}: the events' {name} must be a 1-D integer column, "
            f"got {values.dtype} of shape {values.shape}"
        )
    if values.dtype == np.uint64 and values.size and values.max() > np.iinfo(np.int64).max:
        raise ValueError(f"{path}: the events' {name} holds values above the int64 range")
    result: np.ndarray = values.astype(np.int64)
    return result


class EventStream:
    """An event file as an iterator of ``EVENT_DTYPE`` chunks of about ``chunk_events`` events,
    with flat memory whatever the file's size. ``width``, ``height`` and ``format`` are known
    as soon as it is opened. One pass, like an open file: a second loop over the same stream
    yields nothing, so read the file again with a new ``astw.stream(...)``.

    ``format``: one of ``FORMATS``, else from the content and the extension. Sensor size comes
    from the file when it says so, else from ``width``/``height``. ``t_start``/``t_end`` keep
    ``t_start <= t < t_end`` (DAT and DSEC HDF5 seek straight there). Out-of-order timestamps
    raise ``ValueError`` naming the position unless ``monotonic="clamp"``.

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
        _astw.check_options(format, width, height, monotonic, t_start, t_end)
        self.chunk_events = chunk_events
        self._options: dict[str, Any] = {
            "width": width,
            "height": height,
            "monotonic": monotonic,
            "t_start": t_start,
            "t_end": t_end,
        }
        kind = _backend(self.path, format)
        if kind is None:
            self._reader = _astw.Reader(self.path, format, **self._options)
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

    def _policy(self, found: tuple[int, int] | None) -> _astw.ColumnPolicy:
        policy = _astw.ColumnPolicy(self.path, found, **self._options)
        self.width, self.height = policy.width, policy.height
        return policy

    def _apply(self, policy: _astw.ColumnPolicy, x: Any, y: Any, t: Any, p: Any) -> np.ndarray:
        columns = (_integers(self.path, name, column) for name, column in zip("xytp", (x, y, t, p)))
        chunk: np.ndarray = policy.apply(*columns)
        return chunk

    def _npy(self) -> Iterator[np.ndarray]:
        try:
            data = np.load(self.path, mmap_mode="r", allow_pickle=False)
        except (FileNotFoundError, MemoryError):
            raise
        except Exception as error:  # NumPy's header parser raises what its tokenizer raises
            raise ValueError(f"{self.path}: not a readable .npy event array ({error})") from None
        if data.dtype.names is None or not {"x", "y", "t"} <= set(data.dtype.names) or data.ndim != 1:
            raise ValueError(
                f"{self.path}: a .npy event file needs a 1-D structured array with fields x, y, t, p"
            )
        if "p" not in data.dtype.names and "on" not in data.dtype.names:
            raise ValueError(f"{self.path}: the .npy events have no polarity field p (or on)")
        polarity = "p" if "p" in data.dtype.names else "on"
        policy = self._policy(None)
        return self._slices(
            policy,
            len(data),
            lambda a, b: (data["x"][a:b], data["y"][a:b], data["t"][a:b], data[polarity][a:b]),
        )

    def _slices(self, policy: _astw.ColumnPolicy, n: int, read: Any, start: int = 0) -> Iterator[np.ndarray]:
        for a in range(start, n, self.chunk_events):
            chunk = self._apply(policy, *read(a, min(a + self.chunk_events, n)))
            if len(chunk):
                yield chunk
            if policy.past_end:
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
        try:
            file = h5py.File(self.path, "r")
        except FileNotFoundError:
            raise
        except (OSError, ValueError) as error:
            raise ValueError(f"{self.path}: not a readable HDF5 file ({error})") from None
        try:
            events, offset, found, start = self._hdf5_layout(file)
            policy = self._policy(found)
        except BaseException:
            file.close()
            raise
        policy.skip(start)
        n = len(events["t"])

        def read(a: int, b: int) -> tuple[np.ndarray, ...]:
            t = _integers(self.path, "t", events["t"][a:b])
            if offset and t.size and not (-_LIMIT - offset <= t.min() and t.max() <= _LIMIT - offset):
                raise ValueError(f"{self.path}: t_offset {offset} moves timestamps beyond ±2^62")
            return events["x"][a:b], events["y"][a:b], t + offset, events["p"][a:b]

        def chunks() -> Iterator[np.ndarray]:
            with file:
                yield from self._slices(policy, n, read, start)

        return chunks()

    def _hdf5_layout(self, file: Any) -> tuple[Any, int, tuple[int, int] | None, int]:
        """The DSEC/RVT layout of an open HDF5 file, checked: its event datasets, ``t_offset``,
        the sensor size it gives, and the first event to read (``ms_to_idx`` for ``t_start``)."""
        bad = f"{self.path}: an HDF5 event file needs 1-D integer datasets events/x, events/y, events/t, "
        bad += "events/p"
        if "events" not in file or not all(k in file["events"] for k in "xytp"):
            raise ValueError(f"{bad} of one length (DSEC, RVT)")
        events = file["events"]
        shapes = {k: getattr(events[k], "shape", None) for k in "xytp"}
        if (
            any(shape is None or len(shape) != 1 for shape in shapes.values())
            or len(set(shapes.values())) != 1
        ):
            raise ValueError(f"{bad} of one length; got shapes {shapes}")

        def scalar(name: str, value: Any) -> int:
            value = np.asarray(value)
            if value.ndim != 0 or value.dtype.kind not in "iu" or not -_LIMIT <= int(value) <= _LIMIT:
                raise ValueError(f"{self.path}: {name} must be an integer within ±2^62, got {value!r}")
            return int(value)

        offset = scalar("t_offset", file["t_offset"][()]) if "t_offset" in file else 0
        found = None
        if "width" in file.attrs and "height" in file.attrs:
            found = (
                scalar("the width attribute", file.attrs["width"]),
                scalar("the height attribute", file.attrs["height"]),
            )
        elif "width" in events and "height" in events:  # RVT's layout: events/width, events/height
            found = (
                scalar("events/width", events["width"][()]),
                scalar("events/height", events["height"][()]),
            )
        start, n, t_start = 0, len(events["t"]), self._options["t_start"]
        if t_start is not None and "ms_to_idx" in file and len(file["ms_to_idx"]):
            # ms_to_idx[m]: first event at or after m milliseconds (relative to t_offset).
            table = file["ms_to_idx"]
            if len(table.shape) != 1 or table.dtype.kind not in "iu":
                raise ValueError(
                    f"{self.path}: ms_to_idx must be a 1-D integer table, got {table.dtype} {table.shape}"
                )
            m = (t_start - offset) // 1000
            start = int(table[min(max(m, 0), len(table) - 1)]) if m >= 0 else 0
            if not 0 <= start <= n:
                raise ValueError(f"{self.path}: ms_to_idx points at event {start}, outside the {n} events")
        return events, offset, found, start

    def _aedat4(self) -> Iterator[np.ndarray]:
        try:
            import aedat
        except ImportError:
            raise ImportError('reading AEDAT4 needs the aedat package: pip install "astw[aedat]"') from None
        try:
            decoder = aedat.Decoder(self.path)
            streams = {i: s for i, s in decoder.id_to_stream().items() if s.get("type") == "events"}
        except FileNotFoundError:
            raise
        except BaseException as error:  # its own error types, and Rust panics (BaseException)
            raise _aedat_error(self.path, error, 14) from None
        if not streams:
            raise ValueError(f"{self.path}: the AEDAT4 file has no event stream")
        stream_id, info = next(iter(streams.items()))
        policy = self._policy((int(info["width"]), int(info["height"])))

        def chunks() -> Iterator[np.ndarray]:
            pending: list[np.ndarray] = []
            size, packets = 0, 0
            try:
                for packet in decoder:
                    packets += 1
                    if packet.get("stream_id") != stream_id or "events" not in packet:
                        continue
                    pending.append(packet["events"])
                    size += len(packet["events"])
                    if size >= self.chunk_events:
                        yield from self._flush(policy, pending)
                        pending, size = [], 0
                        if policy.past_end:
                            return
            except BaseException as error:  # its own error types, and Rust panics (BaseException)
                raise _aedat_error(self.path, error, _packet_offset(self.path, packets)) from None
            yield from self._flush(policy, pending)

        return chunks()

    def _flush(self, policy: _astw.ColumnPolicy, packets: list[np.ndarray]) -> Iterator[np.ndarray]:
        if not packets:
            return
        events = np.concatenate(packets)
        chunk = self._apply(policy, events["x"], events["y"], events["t"], events["on"])
        if len(chunk):
            yield chunk


def _aedat_error(path: str, error: BaseException, offset: int) -> BaseException:
    """What the aedat decoder raised, as the ValueError every decoder gives for a corrupt file,
    with the byte offset of the packet it failed in; KeyboardInterrupt and the like pass."""
    if isinstance(error, (KeyboardInterrupt, SystemExit, GeneratorExit, MemoryError)):
        return error
    return ValueError(f"{path}: corrupt AEDAT4 data at byte {offset} ({type(error).__name__}: {error})")


def _packet_offset(path: str, index: int) -> int:
    """The byte offset of packet ``index`` of an AEDAT4 file, from its framing: the 14-byte
    magic, an int32-sized header, then packets of int32 stream id, int32 size and payload."""
    with open(path, "rb") as file:
        data = file.read()
    position = 18 + max(0, int.from_bytes(data[14:18], "little", signed=True))
    for _ in range(index):
        size = int.from_bytes(data[position + 4 : position + 8], "little", signed=True)
        if position + 8 + size > len(data) or size < 0:
            break
        position += 8 + size
    return min(position, len(data))


#: Opens an event file for reading in chunks: ``astw.stream(path, chunk_events, **options)``
#: is an :class:`EventStream`.
stream = EventStream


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
    _astw.check_options(format, width, height, monotonic, t_start, t_end)
    kind = _backend(path, format)
    if kind is None:
        # Straight to the Rust reader: one output sized for the file, no chunks to join.
        reader = _astw.Reader(path, format, width, height, monotonic, t_start, t_end)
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
