"""astw: Adaptive Spatial-Temporal Windows (ASTW, CVPR 2026) for event cameras.

Every patch of the pixel plane gets its own time window ``Δt = γ / D`` from its smoothed event
density ``D``; one shared clock advances by the smallest window, so no event is skipped.
The engine is Rust, exact to the formula of SPEC.md, and streams with bounded memory.

>>> import astw
>>> cfg = astw.Config(width=640, height=480)
>>> for w in astw.partition(events, cfg):
...     w.t_end, w.lookback, w.indices, w.events
"""

from . import synthetic
from ._astw import Window
from ._config import Config
from ._events import EVENT_DTYPE, Events
from ._frames import KINDS, FrameStream, channels, frames
from ._io import FORMATS, EventStream, Recording, read, stream
from ._partition import Partitioner, partition
from .evaluate import evaluate

__all__ = [
    "EVENT_DTYPE",
    "FORMATS",
    "EventStream",
    "Recording",
    "read",
    "stream",
    "KINDS",
    "Config",
    "Events",
    "FrameStream",
    "channels",
    "Partitioner",
    "Window",
    "frames",
    "partition",
    "synthetic",
    "evaluate",
]
