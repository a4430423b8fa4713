"""The readers of event files that other libraries decode: ``.npy`` (NumPy), HDF5 in the
DSEC and RVT layouts (h5py, with hdf5plugin's filters) and AEDAT4 (the ``aedat`` package).
Each checks the file's layout, brings its columns to integers and passes them through the
engine's file policy (``ColumnPolicy``), so that they keep and refuse what the Rust decoders
do; every failure is a ``ValueError`` naming the file."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _astw

if TYPE_CHECKING:
    from ._io import EventStream

#: Timestamps lie within ±2^62 (the engine's limit).
_LIMIT = 1 << 62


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


def _policy(stream: EventStream, found: tuple[int, int] | None) -> _astw.ColumnPolicy:
    policy = _astw.ColumnPolicy(stream.path, found, **stream._options)
    stream.width, stream.height = policy.width, policy.height
    return policy


def _apply(stream: EventStream, policy: _astw.ColumnPolicy, x: Any, y: Any, t: Any, p: Any) -> np.ndarray:
    columns = (_integers(stream.path, name, column) for name, column in zip("xytp", (x, y, t, p)))
    chunk: np.ndarray = policy.apply(*columns)
    return chunk


def npy(stream: EventStream) -> Iterator[np.ndarray]:
    """The chunks of a ``.npy`` structured array (memory-mapped) of fields x, y, t and p (or on)."""
    try:
        data = np.load(stream.path, mmap_mode="r", allow_pickle=False)
    except (FileNotFoundError, MemoryError):
        raise
    except Exception as error:  # NumPy's header parser raises what its tokenizer raises
        raise ValueError(f"{stream.path}: not a readable .npy event array ({error})") from None
    if data.dtype.names is None or not {"x", "y", "t"} <= set(data.dtype.names) or data.ndim != 1:
        raise ValueError(
            f"{stream.path}: a .npy event file needs a 1-D structured array with fields x, y, t, p"
        )
    if "p" not in data.dtype.names and "on" not in data.dtype.names:
        raise ValueError(f"{stream.path}: the .npy events have no polarity field p (or on)")
    polarity = "p" if "p" in data.dtype.names else "on"
    policy = _policy(stream, None)
    return _slices(
        stream,
        policy,
        len(data),
        lambda a, b: (data["x"][a:b], data["y"][a:b], data["t"][a:b], data[polarity][a:b]),
    )


def _slices(
    stream: EventStream, policy: _astw.ColumnPolicy, n: int, read: Any, start: int = 0
) -> Iterator[np.ndarray]:
    for a in range(start, n, stream.chunk_events):
        chunk = _apply(stream, policy, *read(a, min(a + stream.chunk_events, n)))
        if len(chunk):
            yield chunk
        if policy.past_end:
            return


def hdf5(stream: EventStream) -> Iterator[np.ndarray]:
    """The chunks of an HDF5 file of DSEC's or RVT's layout, from ``ms_to_idx`` on for ``t_start``."""
    try:
        import h5py
    except ImportError:
        raise ImportError('reading HDF5 needs h5py: pip install "astw[hdf5]"') from None
    try:
        import hdf5plugin  # noqa: F401  (registers blosc/zstd/lz4 filters for DSEC files)
    except ImportError:
        pass
    try:
        file = h5py.File(stream.path, "r")
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as error:
        raise ValueError(f"{stream.path}: not a readable HDF5 file ({error})") from None
    try:
        events, offset, found, start = _hdf5_layout(stream, file)
        policy = _policy(stream, found)
    except BaseException:
        file.close()
        raise
    policy.skip(start)
    n = len(events["t"])

    def read(a: int, b: int) -> tuple[np.ndarray, ...]:
        t = _integers(stream.path, "t", events["t"][a:b])
        if offset and t.size and not (-_LIMIT - offset <= t.min() and t.max() <= _LIMIT - offset):
            raise ValueError(f"{stream.path}: t_offset {offset} moves timestamps beyond ±2^62")
        return events["x"][a:b], events["y"][a:b], t + offset, events["p"][a:b]

    def chunks() -> Iterator[np.ndarray]:
        with file:
            yield from _slices(stream, policy, n, read, start)

    return chunks()


def _hdf5_layout(stream: EventStream, file: Any) -> tuple[Any, int, tuple[int, int] | None, int]:
    """The DSEC/RVT layout of an open HDF5 file, checked: its event datasets, ``t_offset``,
    the sensor size it gives, and the first event to read (``ms_to_idx`` for ``t_start``)."""
    bad = f"{stream.path}: an HDF5 event file needs 1-D integer datasets events/x, events/y, events/t, "
    bad += "events/p"
    if "events" not in file or not all(k in file["events"] for k in "xytp"):
        raise ValueError(f"{bad} of one length (DSEC, RVT)")
    events = file["events"]
    shapes = {k: getattr(events[k], "shape", None) for k in "xytp"}
    if any(shape is None or len(shape) != 1 for shape in shapes.values()) or len(set(shapes.values())) != 1:
        raise ValueError(f"{bad} of one length; got shapes {shapes}")

    def scalar(name: str, value: Any) -> int:
        value = np.asarray(value)
        if value.ndim != 0 or value.dtype.kind not in "iu" or not -_LIMIT <= int(value) <= _LIMIT:
            raise ValueError(f"{stream.path}: {name} must be an integer within ±2^62, got {value!r}")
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
    start, n, t_start = 0, len(events["t"]), stream._options["t_start"]
    if t_start is not None and "ms_to_idx" in file and len(file["ms_to_idx"]):
        # ms_to_idx[m]: first event at or after m milliseconds (relative to t_offset).
        table = file["ms_to_idx"]
        if len(table.shape) != 1 or table.dtype.kind not in "iu":
            raise ValueError(
                f"{stream.path}: ms_to_idx must be a 1-D integer table, got {table.dtype} {table.shape}"
            )
        m = (t_start - offset) // 1000
        start = int(table[min(max(m, 0), len(table) - 1)]) if m >= 0 else 0
        if not 0 <= start <= n:
            raise ValueError(f"{stream.path}: ms_to_idx points at event {start}, outside the {n} events")
    return events, offset, found, start


def aedat4(stream: EventStream) -> Iterator[np.ndarray]:
    """The chunks of an AEDAT4 file's first event stream."""
    try:
        import aedat
    except ImportError:
        raise ImportError('reading AEDAT4 needs the aedat package: pip install "astw[aedat]"') from None
    try:
        decoder = aedat.Decoder(stream.path)
        streams = {i: s for i, s in decoder.id_to_stream().items() if s.get("type") == "events"}
    except FileNotFoundError:
        raise
    except BaseException as error:  # its own error types, and Rust panics (BaseException)
        raise _aedat_error(stream.path, error, 14) from None
    if not streams:
        raise ValueError(f"{stream.path}: the AEDAT4 file has no event stream")
    stream_id, info = next(iter(streams.items()))
    policy = _policy(stream, (int(info["width"]), int(info["height"])))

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
                if size >= stream.chunk_events:
                    yield from _flush(stream, policy, pending)
                    pending, size = [], 0
                    if policy.past_end:
                        return
        except BaseException as error:  # its own error types, and Rust panics (BaseException)
            raise _aedat_error(stream.path, error, _packet_offset(stream.path, packets)) from None
        yield from _flush(stream, policy, pending)

    return chunks()


def _flush(
    stream: EventStream, policy: _astw.ColumnPolicy, packets: list[np.ndarray]
) -> Iterator[np.ndarray]:
    if not packets:
        return
    events = np.concatenate(packets)
    chunk = _apply(stream, policy, events["x"], events["y"], events["t"], events["on"])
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
