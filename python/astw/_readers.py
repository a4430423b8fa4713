"""The readers of event files that other libraries decode: ``.npy`` (NumPy), HDF5 in the
DSEC, RVT and Prophesee layouts (h5py, with hdf5plugin's filters) and AEDAT4 (the ``aedat`` package).
Each checks the file's layout, brings its columns to integers and passes them through the
engine's file policy (``ColumnPolicy``), so that they keep and refuse what the Rust decoders
do; every failure is a ``ValueError`` naming the file."""

from __future__ import annotations

import bisect
import json
import os
import struct
import subprocess
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _astw

if TYPE_CHECKING:
    from ._io import EventStream

#: Events as ``_aedat_child`` sends them.
_AEDAT_EVENTS = np.dtype([("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("on", "?")])
#: Timestamps lie within ±2^62 (the engine's limit).
_LIMIT = 1 << 62


def _integers(path: str, name: str, values: Any) -> np.ndarray:
    """A decoded column as int64, refused unless the file stores integers (a float or string
    column would be truncated or parsed silently; only polarity may be stored as bool)."""
    values = np.asarray(values)
    if values.dtype.kind not in ("iub" if name == "p" else "iu") or values.ndim != 1:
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


def load_npy(path: str | os.PathLike[str], what: str, mmap: bool = False) -> np.ndarray:
    """A ``.npy`` file's array, never unpickled: a file that is not one (or holds Python
    objects) raises ``ValueError`` naming it and ``what`` it should hold.

    >>> np.save("labels.npy", np.zeros(2, [("t", "<i8")]))
    >>> load_npy("labels.npy", "labels").dtype.names
    ('t',)
    """
    try:
        array: np.ndarray = np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
        return array
    except (FileNotFoundError, MemoryError):
        raise
    except Exception as error:  # NumPy's header parser raises what its tokenizer raises
        reason = str(error)
        if "pickle" in reason or "Python objects" in reason:
            # NumPy takes a file without its header for a pickle, and suggests unpickling it.
            with open(path, "rb") as file:
                header = file.read(6) == b"\x93NUMPY"
            reason = "it holds Python objects" if header else "it has no NumPy header"
            reason += ", and astw never unpickles files"
        raise ValueError(f"{path}: not a readable .npy array of {what} ({reason})") from None


def npy(stream: EventStream) -> Iterator[np.ndarray]:
    """The chunks of a ``.npy`` structured array (memory-mapped) of fields x, y, t and p (or on),
    from the first event of ``t_start`` on."""
    data = load_npy(stream.path, "events", mmap=True)
    if data.dtype.names is None or not {"x", "y", "t"} <= set(data.dtype.names) or data.ndim != 1:
        raise ValueError(
            f"{stream.path}: a .npy event file needs a 1-D structured array with fields x, y, t, p"
        )
    if "p" not in data.dtype.names and "on" not in data.dtype.names:
        raise ValueError(f"{stream.path}: the .npy events have no polarity field p (or on)")
    polarity = "p" if "p" in data.dtype.names else "on"
    policy = _policy(stream, None)
    t_start, t, start = _seek_to(stream), data["t"], 0
    # Found by bisection over the mapped times, which reads a few pages of them; a column that
    # is not of integers is left to the policy to refuse.
    if t_start is not None and t.dtype.kind in "iu" and (t.dtype.kind == "i" or t_start > 0):
        start = max(0, int(np.searchsorted(t, t_start)) - _astw._SEEK_MARGIN)
    policy.skip(start)
    return _slices(
        stream,
        policy,
        len(data),
        lambda a, b: (data["x"][a:b], data["y"][a:b], t[a:b], data[polarity][a:b]),
        start,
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
    """The chunks of an HDF5 file of DSEC's, RVT's or Prophesee's layout, from the first event
    of ``t_start`` on."""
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
        prophesee = "CD" in file and "events" not in file
        read, n, found, start = (_prophesee_layout if prophesee else _dsec_layout)(stream, file)
        policy = _policy(stream, found)
    except BaseException:
        file.close()
        raise
    start = max(0, start - _astw._SEEK_MARGIN)
    policy.skip(start)

    def chunks() -> Iterator[np.ndarray]:
        with file:
            yield from _slices(stream, policy, n, read, start)

    return chunks()


def _scalar(stream: EventStream, name: str, value: Any) -> int:
    value = np.asarray(value)
    if value.ndim != 0 or value.dtype.kind not in "iu" or not -_LIMIT <= int(value) <= _LIMIT:
        raise ValueError(f"{stream.path}: {name} must be an integer within ±2^62, got {value!r}")
    return int(value)


def _dsec_layout(stream: EventStream, file: Any) -> tuple[Any, int, tuple[int, int] | None, int]:
    """The DSEC/RVT layout of an open HDF5 file, checked: how to read its columns, its events,
    the sensor size it gives, and the first event of ``t_start`` (by ``ms_to_idx``)."""
    bad = f"{stream.path}: an HDF5 event file needs 1-D integer datasets events/x, events/y, events/t, "
    bad += "events/p"
    if "events" not in file or not all(k in file["events"] for k in "xytp"):
        raise ValueError(f"{bad} of one length (DSEC, RVT), or a dataset CD/events (Prophesee)")
    events = file["events"]
    shapes = {k: getattr(events[k], "shape", None) for k in "xytp"}
    if any(shape is None or len(shape) != 1 for shape in shapes.values()) or len(set(shapes.values())) != 1:
        raise ValueError(f"{bad} of one length; got shapes {shapes}")
    offset = _scalar(stream, "t_offset", file["t_offset"][()]) if "t_offset" in file else 0
    found = None
    if "width" in file.attrs and "height" in file.attrs:
        found = (
            _scalar(stream, "the width attribute", file.attrs["width"]),
            _scalar(stream, "the height attribute", file.attrs["height"]),
        )
    elif "width" in events and "height" in events:  # RVT's layout: events/width, events/height
        found = (
            _scalar(stream, "events/width", events["width"][()]),
            _scalar(stream, "events/height", events["height"][()]),
        )

    def read(a: int, b: int) -> tuple[np.ndarray, ...]:
        t = _integers(stream.path, "t", events["t"][a:b])
        if offset and t.size and not (-_LIMIT - offset <= t.min() and t.max() <= _LIMIT - offset):
            raise ValueError(f"{stream.path}: t_offset {offset} moves timestamps beyond ±2^62")
        return events["x"][a:b], events["y"][a:b], t + offset, events["p"][a:b]

    n, t_start, start = len(events["t"]), _seek_to(stream), 0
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
        times = _Times(lambda i: int(events["t"][i]) + offset, n)
        if start and times[start - 1] >= t_start:
            # A table of another convention (times from the first event, say) would skip
            # events of the range: found by bisection over the times instead.
            start = bisect.bisect_left(times, t_start, hi=start)
    return read, n, found, start


def _prophesee_layout(stream: EventStream, file: Any) -> tuple[Any, int, tuple[int, int] | None, int]:
    """Prophesee's own HDF5 event files (``metavision_file_to_hdf5``): a 1-D compound dataset
    ``CD/events`` of x, y, p, t and the sensor in the root's ``geometry`` attribute
    (``"1280x720"``), the first event of ``t_start`` found by bisection over the times. Their
    events are compressed with Prophesee's ECF codec, which HDF5 reads through Prophesee's
    ``hdf5_ecf`` filter plugin (found by ``HDF5_PLUGIN_PATH``)."""
    import h5py

    events = file["CD"].get("events") if isinstance(file["CD"], h5py.Group) else None
    names = set(getattr(getattr(events, "dtype", None), "names", None) or ())
    if not isinstance(events, h5py.Dataset) or events.ndim != 1 or not set("xypt") <= names:
        got = f"{events.dtype} of shape {events.shape}" if isinstance(events, h5py.Dataset) else "none"
        raise ValueError(f"{stream.path}: CD/events must be a 1-D dataset of fields x, y, p, t, got {got}")
    plist = events.id.get_create_plist()
    for code, _, _, name in (plist.get_filter(i) for i in range(plist.get_nfilters())):
        if not h5py.h5z.filter_avail(code):
            codec = (
                "Prophesee's ECF codec"
                if code == 0x8ECF
                else f"filter {code} ({name.decode(errors='replace')})"
            )
            raise ValueError(
                f"{stream.path}: its events are compressed with {codec}, which this HDF5 cannot "
                "decompress: install Prophesee's hdf5_ecf plugin and point HDF5_PLUGIN_PATH at it, "
                "or convert the recording to EVT 3.0"
            )
    found = None
    if "geometry" in file.attrs:
        text = file.attrs["geometry"]
        text = text.decode(errors="replace") if isinstance(text, bytes) else str(text)
        sides = text.lower().split("x")
        if len(sides) != 2 or not all(side.strip().isdigit() for side in sides):
            raise ValueError(f"{stream.path}: the geometry attribute must read WIDTHxHEIGHT, got {text!r}")
        found = (int(sides[0]), int(sides[1]))

    def read(a: int, b: int) -> tuple[np.ndarray, ...]:
        rows = events[a:b]  # one read of the compound rows, not one per field
        return rows["x"], rows["y"], rows["t"], rows["p"]

    t_start = _seek_to(stream)
    times = _Times(lambda i: int(events[i]["t"]), len(events))
    return read, len(events), found, 0 if t_start is None else bisect.bisect_left(times, t_start)


def _seek_to(stream: EventStream) -> int | None:
    """The ``t_start`` a file's reading may start near, found in its index or times: none for
    a clamped file, read from its start as a clamped DAT is (its running maximum then equals
    the whole read's)."""
    clamped = stream._options["monotonic"] == "clamp"
    t_start: int | None = None if clamped else stream._options["t_start"]
    return t_start


class _Times:
    """An HDF5 file's event times, read one at a time by ``at(i)``, for ``bisect``, which reads
    about log2(n) of them."""

    def __init__(self, at: Callable[[int], int], n: int) -> None:
        self.at, self.n = at, n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, index: int) -> int:
        return self.at(index)


def aedat4(stream: EventStream) -> Iterator[np.ndarray]:
    """The chunks of an AEDAT4 file's first event stream, decoded by the ``aedat`` package in
    a process of its own (``_aedat_child``): it aborts its process on some corrupt files,
    which then become a ``ValueError`` here like any other corrupt file."""
    try:
        import aedat  # noqa: F401  (only to say what to install)
    except ImportError:
        raise ImportError('reading AEDAT4 needs the aedat package: pip install "astw[aedat]"') from None
    if not os.path.exists(stream.path):
        raise FileNotFoundError(f"{stream.path}: no such file")
    child = subprocess.Popen(
        [sys.executable, "-m", "astw._aedat_child", stream.path],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    pipe = child.stdout
    assert pipe is not None
    try:
        line = pipe.readline()
        header: dict[str, Any] = (
            json.loads(line) if line else {"error": "the aedat decoder aborted on its header"}
        )
        if "error" in header:
            raise ValueError(f"{stream.path}: corrupt AEDAT4 data at byte 14 ({header['error']})")
        if not header["streams"]:
            raise ValueError(f"{stream.path}: the AEDAT4 file has no event stream")
        info = header["streams"][0]
        policy = _policy(stream, (int(info["width"]), int(info["height"])))
    except BaseException:
        _end(child)
        raise
    return _aedat_chunks(stream, child, policy)


def _aedat_chunks(
    stream: EventStream, child: subprocess.Popen[bytes], policy: _astw.ColumnPolicy
) -> Iterator[np.ndarray]:
    pipe = child.stdout
    assert pipe is not None
    pending: list[np.ndarray] = []
    size, last = 0, -1
    try:
        while True:
            head = pipe.read(16)
            if len(head) < 16:
                offset = _packet_offset(stream.path, last + 1)
                raise ValueError(
                    f"{stream.path}: corrupt AEDAT4 data at byte {offset} (the aedat decoder aborted)"
                )
            index, count = struct.unpack("<qq", head)
            if index == -2:
                last = count - 1  # the packet it failed in comes next
                continue
            if index == -1:
                failure = json.loads(pipe.readline() or "null")
                if failure is not None:
                    offset = _packet_offset(stream.path, last + 1)
                    raise ValueError(f"{stream.path}: corrupt AEDAT4 data at byte {offset} ({failure})")
                break
            data = pipe.read(count)
            if len(data) < count:
                offset = _packet_offset(stream.path, index)
                raise ValueError(
                    f"{stream.path}: corrupt AEDAT4 data at byte {offset} (the aedat decoder aborted)"
                )
            last = index
            pending.append(np.frombuffer(data, _AEDAT_EVENTS))
            size += len(pending[-1])
            if size >= stream.chunk_events:
                yield from _flush(stream, policy, pending)
                pending, size = [], 0
                if policy.past_end:
                    return
        yield from _flush(stream, policy, pending)
    finally:
        _end(child)


def _end(child: subprocess.Popen[bytes]) -> None:
    """Stops the decoder's process (it may be blocked writing what is no longer wanted)."""
    child.kill()
    child.wait()
    if child.stdout is not None:
        child.stdout.close()


def _flush(
    stream: EventStream, policy: _astw.ColumnPolicy, packets: list[np.ndarray]
) -> Iterator[np.ndarray]:
    if not packets:
        return
    events = np.concatenate(packets)
    chunk = _apply(stream, policy, events["x"], events["y"], events["t"], events["on"])
    if len(chunk):
        yield chunk


def _packet_offset(path: str, index: int) -> int:
    """The byte offset of packet ``index`` of an AEDAT4 file, from its framing: the 14-byte
    magic, an int32-sized header, then packets of int32 stream id, int32 size and payload."""
    with open(path, "rb") as file:
        length = file.seek(0, os.SEEK_END)
        file.seek(14)
        position = 18 + max(0, int.from_bytes(file.read(4), "little", signed=True))
        for _ in range(index):
            # Packet by packet, reading only their framing: the file may be far larger than memory.
            file.seek(position + 4)
            size = int.from_bytes(file.read(4), "little", signed=True)
            if position + 8 + size > length or size < 0:
                break
            position += 8 + size
    return min(position, length)
