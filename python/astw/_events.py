"""Event layouts: ``EVENT_DTYPE`` and the one place where input events are checked and
brought to the engine's columns (x, y uint16, t int64, p uint8)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Union

import numpy as np
import numpy.typing as npt

#: Output events: x, y uint16, t int64 (microseconds by convention), p uint8 (1 = ON), packed.
EVENT_DTYPE = np.dtype([("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "u1")])

#: What ``push``/``partition`` accept: a structured array with fields x, y, t, p (any order,
#: any integer dtypes; faery's polarity field ``on`` titled ``p`` too), or four 1-D arrays.
Events = Union[np.ndarray, Mapping[str, np.ndarray], "tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]"]

Columns = tuple[npt.NDArray[np.uint16], npt.NDArray[np.uint16], npt.NDArray[np.int64], npt.NDArray[np.uint8]]

_FIELDS = ("x", "y", "t", "p")
_ACCEPTED = (
    "events must be a structured NumPy array with fields x, y, t, p (e.g. astw.EVENT_DTYPE, "
    "Tonic's or Metavision's event arrays), a mapping {'x': ..., 'y': ..., 't': ..., 'p': ...} "
    "or a tuple (x, y, t, p) of 1-D NumPy arrays"
)
_INT64_MAX = np.iinfo(np.int64).max
#: Masked input is refused: the engine reads the data beneath the mask, so it would use the
#: masked events silently.
_MASKED_EVENTS = (
    "events is a masked array, and astw would read every event of it, masked or not: pass "
    "events.data to use them all, or drop the masked ones first: "
    "events.data[~numpy.ma.getmaskarray(events['t'])]"
)
_MASKED_COLUMN = (
    "{name} is a masked array, and astw would read every value of it, masked or not: pass "
    "{name}.data to use them all, or drop the masked events from all four columns first "
    "(keep = ~numpy.ma.getmaskarray({name}), then each column[keep].data)"
)


def _fields(events: Any) -> list[Any]:
    """The four columns of any accepted layout, unconverted."""
    if isinstance(events, np.ma.MaskedArray):
        raise TypeError(_MASKED_EVENTS)
    if isinstance(events, np.ndarray):
        if events.dtype.names is None:
            raise TypeError(f"{_ACCEPTED}; got a plain array of dtype {events.dtype}")
        if events.ndim != 1:
            raise ValueError(f"events must be 1-D, got shape {events.shape}")
        fields = events.dtype.fields or {}
        columns = []
        for name in _FIELDS:
            # faery names its polarity field "on" with the title "p"; titles are keys too.
            key = name if name in fields else ("on" if name == "p" and "on" in fields else None)
            if key is None:
                raise ValueError(
                    f"events have no field {name!r} (fields: {', '.join(events.dtype.names)}); "
                    "rename it, e.g. numpy.lib.recfunctions.rename_fields"
                )
            columns.append(events[key])
        return columns
    if isinstance(events, Mapping):
        missing = [name for name in _FIELDS if name not in events]
        if missing:
            raise ValueError(f"events mapping has no key {missing[0]!r}; {_ACCEPTED}")
        return [events[name] for name in _FIELDS]
    if isinstance(events, tuple) and len(events) == 4:
        return list(events)
    raise TypeError(f"{_ACCEPTED}; got {type(events).__name__}")


def _out_of_range(name: str, values: np.ndarray, limit: int, dimension: str) -> ValueError:
    index = int(np.argmax((values < 0) | (values >= limit)))
    return ValueError(
        f"{name}[{index}] = {values[index]} is outside the sensor: {name} must satisfy "
        f"0 <= {name} < {limit} (the Config's {dimension}); fix the Config or drop such events"
    )


def _coordinate(name: str, values: np.ndarray, limit: int, dimension: str) -> npt.NDArray[np.uint16]:
    if values.dtype == np.uint16:
        return values  # read in place; the engine checks the range
    if values.dtype.kind not in "iu":
        raise TypeError(f"{name} must be an integer array (pixel {dimension} index), got {values.dtype}")
    if values.size and (values.min() < 0 or values.max() >= limit):
        raise _out_of_range(name, values, limit, dimension)
    return values.astype(np.uint16)


def _timestamps(values: np.ndarray) -> npt.NDArray[np.int64]:
    if values.dtype == np.int64:
        return values
    if values.dtype.kind == "f":
        raise TypeError(
            f"t must be an integer array, got {values.dtype}; for seconds use (t * 1e6).astype('int64')"
        )
    if values.dtype.kind not in "iu":
        raise TypeError(f"t must be an integer array (microseconds by convention), got {values.dtype}")
    if values.dtype.kind == "u" and values.dtype.itemsize == 8 and values.size:
        if values.max() > _INT64_MAX:
            index = int(np.argmax(values > _INT64_MAX))
            raise ValueError(f"t[{index}] = {values[index]} is above the int64 range of timestamps")
    return values.astype(np.int64)


def _polarity(values: np.ndarray) -> npt.NDArray[np.uint8]:
    if values.dtype == np.uint8:
        return values  # p > 0 is ON; the engine maps it
    if values.dtype == np.bool_:
        return values.view(np.uint8)
    if values.dtype.kind not in "iu":
        raise TypeError(f"p must be an integer or bool array (p > 0 is ON), got {values.dtype}")
    # Mapped by value (so -1/+1 works), into a new array: the caller's field is never touched.
    return (values > 0).view(np.uint8)


def _in_place(column: np.ndarray) -> np.ndarray:
    """``column`` if the engine can view it as is (aligned, strides whole items), else a copy."""
    if column.flags.aligned and column.strides[0] % column.itemsize == 0:
        return column
    return np.ascontiguousarray(column)


class Chunk:
    """Events checked for layout and brought to a form the engine reads in place: packed
    ``EVENT_DTYPE`` records (viewed as bytes), or four columns (x, y uint16, t int64, p uint8).
    Values (sensor range, time order) are checked by the engine itself.
    """

    __slots__ = ("_columns", "_records")

    def __init__(self, records: np.ndarray | None = None, columns: Columns | None = None):
        self._records = records
        self._columns = columns

    @property
    def records(self) -> np.ndarray | None:
        """Packed ``EVENT_DTYPE`` records as bytes, when the input was such an array."""
        return self._records

    @property
    def columns(self) -> Columns | None:
        """The four engine columns, when the input was not packed records."""
        return self._columns

    def __len__(self) -> int:
        if self._records is not None:
            return len(self._records) // EVENT_DTYPE.itemsize
        assert self._columns is not None
        return len(self._columns[2])

    def slice(self, start: int, stop: int) -> Chunk:
        """Events ``start`` to ``stop`` (a view, no copy)."""
        if self._records is not None:
            size = EVENT_DTYPE.itemsize
            return Chunk(records=self._records[start * size : stop * size])
        assert self._columns is not None
        x, y, t, p = self._columns
        return Chunk(columns=(x[start:stop], y[start:stop], t[start:stop], p[start:stop]))

    def times(self) -> np.ndarray:
        """The timestamps (int64, a view)."""
        if self._records is not None:
            return self._records.view(EVENT_DTYPE)["t"]
        assert self._columns is not None
        return self._columns[2]

    def push(self, engine: Any) -> Any:
        """``engine.push`` (or ``push_records``) of this chunk; returns what the engine returns."""
        if self._records is not None:
            return engine.push_records(self._records)
        assert self._columns is not None
        return engine.push(*self._columns)

    def check(self, engine: Any) -> None:
        if self._records is not None:
            engine.check_records(self._records)
        else:
            assert self._columns is not None
            engine.check(*self._columns)


def prepare(events: Events, width: int, height: int) -> Chunk:
    """Checks the layout and dtypes of ``events`` and returns them as a :class:`Chunk`.

    A C-contiguous ``EVENT_DTYPE`` array is read in place. So are columns already of the
    engine's dtypes (x, y uint16, t int64, p uint8 or bool), strided or not, when aligned; any
    other integer dtype (or an unaligned field) is converted once.

    >>> len(prepare(np.zeros(3, EVENT_DTYPE), 640, 480))
    3
    """
    if (
        isinstance(events, np.ndarray)
        and not isinstance(events, np.ma.MaskedArray)
        and events.dtype == EVENT_DTYPE
        and events.ndim == 1
        and events.flags.c_contiguous
    ):
        return Chunk(records=events.view(np.uint8))
    columns = _fields(events)
    for name, column in zip(_FIELDS, columns):
        if not isinstance(column, np.ndarray):
            raise TypeError(
                f"{name} must be a NumPy array, got {type(column).__name__}; wrap it with numpy.asarray"
            )
        if isinstance(column, np.ma.MaskedArray):
            raise TypeError(_MASKED_COLUMN.format(name=name))
        if column.ndim != 1:
            raise ValueError(f"{name} must be 1-D, got shape {column.shape}")
    lengths = [len(column) for column in columns]
    if len(set(lengths)) != 1:
        raise ValueError(
            "x, y, t and p must have the same length, got "
            f"{lengths[0]}, {lengths[1]}, {lengths[2]} and {lengths[3]} events"
        )
    x, y, t, p = columns
    converted = (
        _coordinate("x", x, width, "width"),
        _coordinate("y", y, height, "height"),
        _timestamps(t),
        _polarity(p),
    )
    x, y, t, p = (_in_place(column) for column in converted)
    return Chunk(columns=(x, y, t, p))
