"""Tonic interop: ASTW windows as a Tonic slicer, ASTW frames as a Tonic transform.

Neither needs Tonic to be imported; they follow its protocols (install the ``tonic`` extra to
use them with Tonic datasets). Both take Tonic's ``sensor_size`` order, ``(W, H, P)``.

>>> import tonic
>>> dataset = [(astw.synthetic.bars(34, 34, seed=seed).events, seed % 2) for seed in range(3)]  # or NMNIST
>>> slicer = SliceByASTW(sensor_size=(34, 34, 2), dt_min=1_000)
>>> sliced = tonic.SlicedDataset(dataset, slicer=slicer)  # one sample per ASTW window
>>> len(sliced), sliced[0][0].dtype.names
(54, ('x', 'y', 't', 'p'))
>>> transform = ToASTWFrames(sensor_size=(34, 34, 2), kind="voxel")  # events -> (K, 5, H, W)
>>> transform(dataset[0][0]).shape
(18, 5, 34, 34)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ._astw import EVENT_DTYPE, Config
from ._frames import frames
from ._partition import partition

__all__ = ["SliceByASTW", "ToASTWFrames"]

#: The kinds whose channels keep OFF and ON apart (binary and voxel frames do not).
_PER_POLARITY = ("count", "time_surface", "exp_time_surface", "stacked_histogram")


def _config(config: Config | None, sensor_size: Sequence[int] | None, params: dict[str, Any]) -> Config:
    if config is not None:
        if sensor_size is not None or params:
            raise ValueError("give either config=astw.Config(...) or sensor_size with parameters, not both")
        if not isinstance(config, Config):
            raise TypeError(f"config must be an astw.Config, got {type(config).__name__}")
        return config
    if sensor_size is None:
        raise ValueError("give sensor_size=(W, H, P) as Tonic does, or config=astw.Config(...)")
    if len(sensor_size) not in (2, 3):
        raise ValueError(f"sensor_size must be (W, H) or (W, H, P) as in Tonic, got {tuple(sensor_size)}")
    # Config's own integer rule: a float or a string is refused, never truncated.
    return Config(width=sensor_size[0], height=sensor_size[1], **params)


class SliceByASTW:
    """A Tonic slicer (``get_slice_metadata``, ``slice_with_metadata``, ``slice``): one slice per
    ASTW window, holding each patch's events of ``[t_end - lookback, t_end)`` in stream order and
    in the sample's own dtype. Slices overlap where lookbacks exceed the clock's step.

    Metadata per sample is one int64 row per window, ``[start, stop, t_end, lookback...]``, a
    rectangular array so ``SlicedDataset(metadata_path=...)`` can store it.

    >>> events = astw.synthetic.bars(34, 34).events
    >>> slices, target = SliceByASTW(sensor_size=(34, 34, 2)).slice(events, 7)
    >>> len(slices), len(slices[0]), target
    (18, 170, 7)
    """

    def __init__(
        self,
        config: Config | None = None,
        *,
        sensor_size: Sequence[int] | None = None,
        t0: int | None = None,
        **params: Any,
    ) -> None:
        self.config = _config(config, sensor_size, params)
        self.t0 = t0

    def __repr__(self) -> str:
        return f"SliceByASTW(config={self.config!r}, t0={self.t0!r})"

    def get_slice_metadata(self, data: np.ndarray, targets: Any) -> npt.NDArray[np.int64]:
        """One row per window: candidate range ``[start, stop)`` of the sample, ``t_end``, and
        the lookback grid flattened.

        >>> events = astw.synthetic.bars(34, 34).events
        >>> SliceByASTW(sensor_size=(34, 34, 2)).get_slice_metadata(events, None).shape  # 3 + 9 x 9
        (18, 84)
        """
        t = np.asarray(data["t"])
        gy, gx = self.config.grid
        # Grown by doubling: where the rows outgrow memory, the doubling's one large allocation
        # raises MemoryError, where row by row the process ran out in some small one and died.
        rows, count = np.empty((16, 3 + gy * gx), dtype=np.int64), 0
        for window in partition(data, self.config, t0=self.t0):
            if count == len(rows):
                rows = np.concatenate([rows, np.empty_like(rows)])
            lookback = window.lookback
            rows[count, 0] = np.searchsorted(t, window.t_end - lookback.max(), side="left")
            rows[count, 1] = np.searchsorted(t, window.t_end, side="left")
            rows[count, 2], rows[count, 3:] = window.t_end, lookback.ravel()
            count += 1
        return rows[:count].copy()

    def slice_with_metadata(
        self, data: np.ndarray, targets: Any, metadata: Any
    ) -> tuple[list[np.ndarray], Any]:
        """The events of the windows described by ``metadata`` rows. Rows that no window of
        this sample and config has (metadata cached before the samples changed) are refused
        with ``ValueError``, never sliced.

        >>> events = astw.synthetic.bars(34, 34).events
        >>> slicer = SliceByASTW(sensor_size=(34, 34, 2))
        >>> metadata = slicer.get_slice_metadata(events, None)
        >>> slices, target = slicer.slice_with_metadata(events, 7, metadata[:1])
        >>> len(slices), len(slices[0]), target
        (1, 170, 7)
        """
        s = self.config.patch_size
        gy, gx = self.config.grid
        slices = []
        for row in self._rows(np.asarray(data["t"]), metadata):
            start, stop, t_end = int(row[0]), int(row[1]), int(row[2])
            lookback = row[3:].reshape(gy, gx)
            part = data[start:stop]
            since = t_end - lookback[np.asarray(part["y"]) // s, np.asarray(part["x"]) // s]
            slices.append(part[np.asarray(part["t"]) >= since])
        return slices, targets

    def _rows(self, t: np.ndarray, metadata: Any) -> npt.NDArray[np.int64]:
        """``metadata`` as rows of this slicer's windows over a sample of times ``t``, refused
        where it cannot be: rows of another config, or ranges that are not where the sample's
        times put them (metadata cached for another sample, or before the data changed)."""
        gy, gx = self.config.grid
        stale = "delete the cached metadata (SlicedDataset's metadata_path) so it is made anew"
        rows = np.asarray(metadata)
        columns = 3 + gy * gx
        if rows.size == 0:
            return np.zeros((0, columns), np.int64)
        if rows.dtype.kind not in "iu" or rows.ndim not in (1, 2) or rows.shape[-1] != columns:
            raise ValueError(
                f"metadata must be integer rows of 3 + {gy} x {gx} = {columns} columns, as this slicer's "
                f"get_slice_metadata makes them; got {rows.dtype} of shape {rows.shape}: it was made by a "
                f"slicer of another config, or {stale}"
            )
        rows = rows.astype(np.int64, copy=False).reshape(-1, columns)
        start, stop, t_end, longest = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3:].max(axis=1)
        shortest = rows[:, 3:].min(axis=1)
        placed = np.searchsorted(t, t_end - longest, side="left"), np.searchsorted(t, t_end, side="left")
        wrong = (start != placed[0]) | (stop != placed[1])
        wrong |= (shortest < self.config.dt_min) | (longest > self.config.dt_max)
        if wrong.any():
            i = int(np.argmax(wrong))
            raise ValueError(
                f"metadata row {i} (events {start[i]}..{stop[i]}, t_end={t_end[i]}, lookbacks "
                f"{shortest[i]}..{longest[i]}) does not describe a window of this sample of {len(t)} events "
                f"under this slicer's config: {stale}"
            )
        return rows

    def slice(self, data: np.ndarray, targets: Any) -> tuple[list[np.ndarray], Any]:
        """All windows' slices at once.

        >>> events = astw.synthetic.bars(34, 34).events
        >>> slices, _ = SliceByASTW(sensor_size=(34, 34, 2)).slice(events, None)
        >>> len(slices)
        18
        """
        return self.slice_with_metadata(data, targets, self.get_slice_metadata(data, targets))


class ToASTWFrames:
    """A Tonic-style transform: a structured event array in, ASTW frames
    ``(K, C, H, W)`` out, float32 or ``dtype`` (``at=`` for frames at given times instead of
    every window); the keywords are :func:`astw.frames`'.

    >>> events = astw.synthetic.bars(34, 34).events
    >>> ToASTWFrames(sensor_size=(34, 34, 2), kind="count")(events).shape
    (18, 2, 34, 34)
    """

    def __init__(
        self,
        sensor_size: Sequence[int] | None = None,
        kind: str = "count",
        *,
        config: Config | None = None,
        bins: int | None = None,
        cutoff: int = 10,
        tau: int | None = None,
        dtype: Any = None,
        threads: int | None = None,
        **params: Any,
    ) -> None:
        self.config = _config(config, sensor_size, params)
        self.kind, self.threads = kind, threads
        self.options: dict[str, Any] = dict(bins=bins, cutoff=cutoff, tau=tau, dtype=dtype)
        # Checked here, on no events, so that a bad transform fails when the dataset is built,
        # not at its first sample inside a DataLoader worker.
        self(np.zeros(0, EVENT_DTYPE))
        polarities = sensor_size[2] if sensor_size is not None and len(sensor_size) == 3 else 2
        if polarities != 2 and kind in _PER_POLARITY:
            # Tonic's P sets its frames' channels; these keep OFF and ON apart whatever P says.
            raise ValueError(
                f"sensor_size {tuple(sensor_size or ())} gives P = {polarities}, but {kind!r} frames keep "
                "OFF and ON apart in 2 channels; give P = 2 and merge the channels after, as the network "
                "needs (for counts: frames.sum(axis=1, keepdims=True))"
            )

    def __repr__(self) -> str:
        options = ", ".join(f"{name}={value!r}" for name, value in self.options.items())
        return (
            f"ToASTWFrames(kind={self.kind!r}, config={self.config!r}, {options}, threads={self.threads!r})"
        )

    def __call__(self, events: np.ndarray, at: Any = None) -> npt.NDArray[Any]:
        result: npt.NDArray[Any] = frames(
            events, self.config, self.kind, **self.options, at=at, threads=self.threads
        )[1]
        return result
