"""astw: Adaptive Spatial-Temporal Windows (ASTW, CVPR 2026) for event cameras.

Every patch of the pixel plane gets its own time window ``Δt = γ / D`` from its smoothed event
density ``D``; one shared clock advances by the smallest window, so no event is skipped.
The engine is Rust, exact to the integer rules of ``docs/algorithm.md``, and streams with
bounded memory. ``import astw`` loads the engine and its API; the CLI, ``evaluate``,
``render``, ``synthetic`` and ``tonic`` load when first used.

>>> import astw
>>> events = astw.synthetic.bars(640, 480, duration=100_000).events  # or astw.read(path).events
>>> cfg = astw.Config(width=640, height=480)
>>> for w in astw.partition(events, cfg):
...     t_end, lookback, indices = w.t_end, w.lookback, w.indices  # lookback: (120, 160) µs
>>> t_end, len(indices), lookback.shape
(125521, 124769, (120, 160))
"""

from __future__ import annotations

import importlib
from typing import Any

from ._astw import EVENT_DTYPE, Config, Window, __version__, pooled_bytes, release_memory
from ._events import Events
from ._frames import KINDS, FrameStream, channels, frames, rvt_stacked_histogram
from ._io import FORMATS, EventStream, Recording, read, stream
from ._partition import Partitioner, partition

#: Modules and functions that load on first use: they import matplotlib, Tonic, h5py, ...
_LAZY = {
    "synthetic": ("astw.synthetic", None),
    "filters": ("astw.filters", None),
    "evaluate": ("astw.evaluation", "evaluate"),
    "preprocess": ("astw.rvt", "preprocess"),
}

__all__ = [
    "EVENT_DTYPE",
    "FORMATS",
    "KINDS",
    "Config",
    "EventStream",
    "Events",
    "FrameStream",
    "Partitioner",
    "Recording",
    "Window",
    "__version__",
    "channels",
    "evaluate",
    "filters",
    "frames",
    "partition",
    "preprocess",
    "pooled_bytes",
    "read",
    "release_memory",
    "rvt_stacked_histogram",
    "stream",
    "synthetic",
]


def __dir__() -> list[str]:
    return sorted(__all__)  # the lazy names too, for completion


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'astw' has no attribute {name!r}")
    module, attribute = _LAZY[name]
    loaded = importlib.import_module(module)
    value = loaded if attribute is None else getattr(loaded, attribute)
    globals()[name] = value
    return value
