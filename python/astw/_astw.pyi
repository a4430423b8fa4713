"""Type stubs of the Rust extension (rust/astw-py)."""

from collections.abc import Callable, Iterator
from typing import Any, Literal, TypeVar, overload

import numpy as np
import numpy.typing as npt

EVENT_DTYPE: np.dtype[np.void]
EVENT_RECORD_SIZE: int
FORMATS: list[str]
_SEEK_MARGIN: int
STEP_EVENTS: int
STEP_WINDOWS: int
__version__: str

Prepared = npt.NDArray[np.uint8] | tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
FrameBatch = tuple[npt.NDArray[np.int64], npt.NDArray[Any]]
# With out=: out itself where it is a NumPy array or a tensor that slices (its first frames),
# else a NumPy view of its memory.
OutBatch = tuple[npt.NDArray[np.int64], Any]

class Config:
    """ASTW parameters (SPEC.md section 2): immutable, compared and hashed by value, pickled as
    its parameters and checked again when unpickled."""

    def __init__(
        self,
        width: int,
        height: int,
        patch_size: int = 4,
        gamma: float = 1.7,
        t_ref: int = 250_000,
        dt_min: int = 1_000,
        dt_max: int = 250_000,
        alpha: float = 0.5,
        kernel: int = 3,
        controller: Literal["paper", "occupancy", "events"] = "paper",
        events: int | None = None,
    ) -> None: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def patch_size(self) -> int: ...
    @property
    def gamma(self) -> float: ...
    @property
    def t_ref(self) -> int: ...
    @property
    def dt_min(self) -> int: ...
    @property
    def dt_max(self) -> int: ...
    @property
    def alpha(self) -> float: ...
    @property
    def kernel(self) -> int: ...
    @property
    def controller(self) -> Literal["paper", "occupancy", "events"]: ...
    @property
    def events(self) -> int | None: ...
    @property
    def grid(self) -> tuple[int, int]: ...
    def replace(self, **changes: Any) -> Config: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __reduce__(self) -> tuple[type[Config], tuple[Any, ...]]: ...
    @classmethod
    def fixed(cls, width: int, height: int, window: int, **changes: Any) -> Config: ...
    @classmethod
    def mixed(cls, width: int, height: int, events: int, window: int, **changes: Any) -> Config: ...
    @classmethod
    def global_adaptive(cls, width: int, height: int, **changes: Any) -> Config: ...
    def __hash__(self) -> int: ...

class Window:
    """One ASTW window: tick ``t_end`` shared by all patches, per-patch ``lookback`` and
    ``density``, and the selected events (found on first access, in the partitioner's buffer;
    a window kept for more than ``dt_max`` of stream time and 65,536 events holds a copy of
    them instead). Windows pickle (for process pools and DataLoader workers) and
    ``copy.deepcopy``."""

    @property
    def index(self) -> int: ...
    @property
    def t_end(self) -> int: ...
    @property
    def t_prev(self) -> int: ...
    @property
    def lookback(self) -> npt.NDArray[np.int64]: ...
    @property
    def density(self) -> npt.NDArray[np.float64]: ...
    @property
    def indices(self) -> npt.NDArray[np.int64]:
        """Stream positions of the selected events, ascending; read-only and shared between
        accesses (``.copy()`` it to modify it). ``MemoryError`` where they cannot be allocated."""
    def indices_into(self, out: Any) -> Any:
        """``indices`` written into ``out`` (1-D int64, at least ``len(window)``: an array, a
        tensor through DLPack or a writable buffer), returned as ``out[:len(window)]``."""
    @property
    def events(self) -> np.ndarray[Any, np.dtype[np.void]]: ...
    @overload
    def to_frame(
        self,
        kind: str,
        *,
        bins: int | None = None,
        cutoff: int = 10,
        dtype: Any = None,
        tau: int | None = None,
        out: None = None,
    ) -> npt.NDArray[Any]: ...
    @overload
    def to_frame(
        self,
        kind: str,
        *,
        bins: int | None = None,
        cutoff: int = 10,
        dtype: Any = None,
        tau: int | None = None,
        out: Any,
    ) -> Any:
        """With ``out``: ``out`` itself (a NumPy array or a tensor), or a NumPy view of another
        buffer."""
    def __len__(self) -> int: ...
    def __reduce__(self) -> tuple[Callable[..., Window], tuple[Any, ...]]:
        """Pickles as its grids, indices and events; restored holding its own copy of them."""

_Partitioner = TypeVar("_Partitioner", bound="Partitioner")

class Partitioner:
    def __new__(
        cls: type[_Partitioner], config: Config, t0: int | None = None, *, threads: int | None = None
    ) -> _Partitioner: ...
    def push(self, events: Prepared) -> list[Window]: ...
    def check(self, events: Prepared) -> None: ...
    def advance(self, t: int) -> list[Window]: ...
    def flush(self) -> list[Window]: ...
    @property
    def config(self) -> Config: ...
    @property
    def t0(self) -> int | None: ...
    @property
    def buffered(self) -> int: ...
    @property
    def pushed(self) -> int: ...
    @property
    def finished(self) -> bool: ...
    @property
    def next_tick(self) -> int | None: ...
    @property
    def threads(self) -> int: ...

class Partition(Iterator[Window]):
    def __init__(
        self,
        events: Prepared,
        config: Config,
        t0: int | None,
        chunk_events: int,
        threads: int | None,
    ) -> None: ...
    def __iter__(self) -> Partition: ...
    def __next__(self) -> Window: ...
    @property
    def pending(self) -> int: ...

_Stream = TypeVar("_Stream", bound="FrameStream")

class FrameStream:
    def __new__(
        cls: type[_Stream],
        config: Config,
        kind: str,
        *,
        bins: int | None = None,
        cutoff: int | None = None,
        t0: int | None = None,
        at: npt.NDArray[np.int64] | None = None,
        dtype: Any = None,
        tau: int | None = None,
        ring: int | None = None,
        threads: int | None = None,
    ) -> _Stream: ...
    def check(self, events: Prepared) -> None: ...
    @overload
    def push(self, events: Prepared, out: None = None) -> FrameBatch: ...
    @overload
    def push(self, events: Prepared, out: Any) -> OutBatch: ...
    def most_frames(self, events: Prepared) -> int: ...
    def batches(self, events: Prepared, max_bytes: int) -> FrameBatches: ...
    @overload
    def advance(self, t: int, out: None = None) -> FrameBatch: ...
    @overload
    def advance(self, t: int, out: Any) -> OutBatch: ...
    @overload
    def flush(self, out: None = None) -> FrameBatch: ...
    @overload
    def flush(self, out: Any) -> OutBatch: ...
    @property
    def lookback(self) -> npt.NDArray[np.int64]: ...
    @property
    def config(self) -> Config: ...
    @property
    def kind(self) -> str: ...
    @property
    def dtype(self) -> np.dtype[Any]: ...
    @property
    def t0(self) -> int | None: ...
    @property
    def threads(self) -> int: ...
    @property
    def buffered(self) -> int: ...
    @property
    def pushed(self) -> int: ...
    @property
    def finished(self) -> bool: ...

class FrameBatches(Iterator[FrameBatch]):
    def __iter__(self) -> FrameBatches: ...
    def __next__(self) -> FrameBatch: ...

@overload
def frames(
    events: Prepared,
    config: Config,
    kind: str,
    *,
    bins: int | None = None,
    cutoff: int | None = None,
    t0: int | None = None,
    at: npt.NDArray[np.int64] | None = None,
    threads: int | None = None,
    dtype: Any = None,
    tau: int | None = None,
    out: None = None,
) -> FrameBatch: ...
@overload
def frames(
    events: Prepared,
    config: Config,
    kind: str,
    *,
    bins: int | None = None,
    cutoff: int | None = None,
    t0: int | None = None,
    at: npt.NDArray[np.int64] | None = None,
    threads: int | None = None,
    dtype: Any = None,
    tau: int | None = None,
    out: Any,
) -> OutBatch: ...
def rvt_stacked_histogram(
    events: Prepared, height: int, width: int, *, bins: int, cutoff: int
) -> npt.NDArray[np.uint8]: ...
def channels(
    kind: str, *, bins: int | None = None, cutoff: int | None = None, tau: int | None = None
) -> int: ...
def release_memory() -> int: ...
def pooled_bytes() -> int: ...
def _integer(name: str, value: object, kind: str = "an integer", hint: str = "") -> int: ...
def _pixels(name: str, value: object) -> int: ...
def _real(name: str, value: object) -> float: ...
def _time(name: str, value: object) -> int: ...
def _threads(threads: int | None = None) -> int: ...
def _count(name: str, value: object) -> int: ...
def _workers(name: str, value: object) -> int: ...
def _after_fork() -> None: ...
def _restore_window(
    ticks: tuple[int, int, int],
    sensor: tuple[int, int, int],
    lookback: bytes,
    density: bytes,
    indices: bytes,
    records: bytes,
) -> Window: ...
def check_options(
    format: str | None = None,
    width: int | None = None,
    height: int | None = None,
    monotonic: str | None = None,
    t_start: int | None = None,
    t_end: int | None = None,
) -> None: ...
def detect_format(path: str) -> str: ...

class Reader:
    def __init__(
        self,
        path: str,
        format: str | None = None,
        width: int | None = None,
        height: int | None = None,
        monotonic: str | None = None,
        t_start: int | None = None,
        t_end: int | None = None,
    ) -> None: ...
    def next_chunk(self, max_events: int) -> np.ndarray[Any, np.dtype[np.void]]: ...
    def read_all(self) -> np.ndarray[Any, np.dtype[np.void]]: ...
    def read_into(self, out: npt.NDArray[np.uint8]) -> int: ...
    @property
    def max_remaining_bytes(self) -> int: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def format(self) -> str: ...
    @property
    def header(self) -> list[str]: ...

class ColumnPolicy:
    def __init__(
        self,
        path: str,
        found: tuple[int, int] | None = None,
        width: int | None = None,
        height: int | None = None,
        monotonic: str | None = None,
        t_start: int | None = None,
        t_end: int | None = None,
    ) -> None: ...
    def apply(
        self,
        x: npt.NDArray[np.int64],
        y: npt.NDArray[np.int64],
        t: npt.NDArray[np.int64],
        p: npt.NDArray[np.int64],
    ) -> np.ndarray[Any, np.dtype[np.void]]: ...
    def skip(self, events: int) -> None: ...
    @property
    def past_end(self) -> bool: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...

class EventFilter:
    @classmethod
    def refractory(cls, width: int, height: int, period: int) -> EventFilter: ...
    @classmethod
    def background_activity(cls, width: int, height: int, window: int) -> EventFilter: ...
    @classmethod
    def hot_pixels(
        cls, width: int, height: int, period: int, factor: float, min_events: int
    ) -> EventFilter: ...
    def kept(self, events: Prepared) -> npt.NDArray[np.int64]: ...
    @property
    def dropped_pixels(self) -> npt.NDArray[np.uint16]: ...
