"""Event layouts: ``EVENT_DTYPE`` and the one place where input events are brought to the
engine's layouts (packed records, or columns x, y uint16, t int64, p uint8). Values (sensor
range, time order) are checked by the engine, once."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Union

import numpy as np
import numpy.typing as npt

from ._astw import EVENT_DTYPE

#: What ``push``/``partition`` accept: a structured array with fields x, y, t, p (any order,
#: any integer dtypes; faery's polarity field ``on`` titled ``p`` too), or four 1-D arrays.
Events = Union[np.ndarray, Mapping[str, np.ndarray], "tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]"]

#: What the engine reads in place: record bytes, or the four engine columns.
Prepared = Union[npt.NDArray[np.uint8], "tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]"]

_FIELDS = ("x", "y", "t", "p")
_ACCEPTED = (
    "events must be a structured NumPy array with fields x, y, t, p (e.g. astw.EVENT_DTYPE, "
    "Tonic's or Metavision's event arrays), a mapping {'x': ..., 'y': ..., 't': ..., 'p': ...} "
    "or a tuple (x, y, t, p) of 1-D NumPy arrays"
)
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
_ENGINE_DTYPES = {"x": np.uint16, "y": np.uint16, "t": np.int64, "p": np.uint8}
_LIMITS = {"x": 65535, "y": 65535, "t": np.iinfo(np.int64).max}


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


def _column(name: str, values: np.ndarray) -> np.ndarray:
    """``values`` in the engine's dtype for ``name``: as is when it already is one (and
    aligned), else converted once. A value the engine's dtype cannot hold is refused here,
    since the conversion would wrap it into range."""
    if values.dtype == _ENGINE_DTYPES[name] or (name == "p" and values.dtype == np.bool_):
        column = values.view(np.uint8) if values.dtype == np.bool_ else values
        aligned = column.flags.aligned and column.strides[0] % column.itemsize == 0
        return column if aligned else np.ascontiguousarray(column)
    if values.dtype.kind not in "iu":  # a bool p returned above; a bool x, y or t is no coordinate
        unit = {"x": "pixel column", "y": "pixel row", "t": "microseconds by convention", "p": "p > 0 is ON"}
        hint = (
            "; for seconds use (t * 1e6).astype('int64')" if name == "t" and values.dtype.kind == "f" else ""
        )
        raise TypeError(f"{name} must be an integer array ({unit[name]}), got {values.dtype}{hint}")
    if name == "p":
        # Mapped by value (so -1/+1 works), into a new array: the caller's field is never touched.
        return (values > 0).view(np.uint8)
    low, high = (0 if name != "t" else -np.inf), _LIMITS[name]
    if values.size and (values.min() < low or values.max() > high):
        index = int(np.argmax((values < low) | (values > high)))
        beyond = (
            "above the int64 range of timestamps" if name == "t" else "outside every sensor (0 ..= 65535)"
        )
        raise ValueError(f"{name}[{index}] = {values[index]} is {beyond}")
    return values.astype(_ENGINE_DTYPES[name])


def prepare(events: Events) -> Prepared:
    """``events`` in a layout the engine reads in place: a C-contiguous ``EVENT_DTYPE`` array
    as its bytes, anything else as the four engine columns (read in place when already of the
    engine's dtypes and aligned, strided or not; converted once otherwise).

    >>> len(prepare(np.zeros(3, EVENT_DTYPE)))
    39
    """
    if (
        isinstance(events, np.ndarray)
        and not isinstance(events, np.ma.MaskedArray)
        and events.dtype == EVENT_DTYPE
        and events.ndim == 1
        and events.flags.c_contiguous
    ):
        return events.view(np.uint8)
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
    x, y, t, p = (_column(name, column) for name, column in zip(_FIELDS, columns))
    return (x, y, t, p)


def times(at: Any) -> npt.NDArray[np.int64]:
    """Requested sample times as a 1-D int64 array (a scalar is one time).

    >>> times(5_000)
    array([5000])
    """
    values = np.atleast_1d(at)
    if values.ndim != 1:
        raise ValueError(f"at must be a 1-D array of times, got shape {values.shape}")
    if values.size and values.dtype.kind not in "iu":
        raise TypeError(
            f"at must be integer timestamps, got {values.dtype}; for seconds use (at * 1e6).astype('int64')"
        )
    if values.dtype.kind == "u" and values.size and values.max() > np.iinfo(np.int64).max:
        raise ValueError("at holds times above the int64 range")
    return np.ascontiguousarray(values, dtype=np.int64)
