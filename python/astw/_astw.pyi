"""Type stubs of the Rust extension (rust/astw-py)."""

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

EVENT_RECORD_SIZE: int

def check_config(
    width: int,
    height: int,
    patch_size: int,
    gamma: float,
    t_ref: int,
    dt_min: int,
    dt_max: int,
    alpha: float,
    kernel: int,
) -> tuple[int, int]: ...
def channels(kind: str, bins: int | None, cutoff: int) -> int: ...
def _restore_window(
    ticks: tuple[int, int, int],
    sensor: tuple[int, int, int],
    lookback: bytes,
    density: bytes,
    indices: bytes,
    records: bytes,
) -> Window: ...
def frames(
    config: tuple[int, int, int, float, int, int, int, float, int],
    kind: str,
    bins: int | None,
    cutoff: int,
    t0: int | None,
    at: npt.NDArray[np.int64] | None,
    threads: int,
    records: npt.NDArray[np.uint8] | None = None,
    columns: tuple[
        npt.NDArray[np.uint16],
        npt.NDArray[np.uint16],
        npt.NDArray[np.int64],
        npt.NDArray[np.uint8],
    ]
    | None = None,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]: ...

class Window:
    """One ASTW window: tick ``t_end`` shared by all patches, per-patch ``lookback`` and
    ``density``, and the selected events (found on first access, in the partitioner's buffer;
    a window kept for more than ``dt_max`` of stream time and 65,536 events holds a copy of
    them instead).
    Windows pickle (for process pools and DataLoader workers) and ``copy.deepcopy``."""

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
        accesses (``.copy()`` it to modify it)."""
    @property
    def events(self) -> np.ndarray[Any, np.dtype[np.void]]: ...
    def to_frame(
        self, kind: str, *, bins: int | None = None, cutoff: int = 10
    ) -> npt.NDArray[np.float32]: ...
    def __len__(self) -> int: ...
    def __reduce__(self) -> tuple[Callable[..., Window], tuple[Any, ...]]:
        """Pickles as its grids, indices and events; restored holding its own copy of them."""

class Engine:
    def __init__(
        self,
        width: int,
        height: int,
        patch_size: int,
        gamma: float,
        t_ref: int,
        dt_min: int,
        dt_max: int,
        alpha: float,
        kernel: int,
        t0: int | None = None,
    ) -> None: ...
    def push(
        self,
        x: npt.NDArray[np.uint16],
        y: npt.NDArray[np.uint16],
        t: npt.NDArray[np.int64],
        p: npt.NDArray[np.uint8],
    ) -> list[Window]: ...
    def push_records(self, records: npt.NDArray[np.uint8]) -> list[Window]: ...
    def check(
        self,
        x: npt.NDArray[np.uint16],
        y: npt.NDArray[np.uint16],
        t: npt.NDArray[np.int64],
        p: npt.NDArray[np.uint8],
    ) -> None: ...
    def check_records(self, records: npt.NDArray[np.uint8]) -> None: ...
    def advance(self, t: int) -> list[Window]: ...
    def flush(self) -> list[Window]: ...
    @property
    def buffered(self) -> int: ...
    @property
    def pushed(self) -> int: ...
    @property
    def finished(self) -> bool: ...
    @property
    def next_tick(self) -> int | None: ...

class FrameEngine:
    def __init__(
        self,
        config: tuple[int, int, int, float, int, int, int, float, int],
        kind: str,
        bins: int | None,
        cutoff: int,
        t0: int | None,
        at: npt.NDArray[np.int64] | None,
    ) -> None: ...
    def push(
        self,
        x: npt.NDArray[np.uint16],
        y: npt.NDArray[np.uint16],
        t: npt.NDArray[np.int64],
        p: npt.NDArray[np.uint8],
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32], npt.NDArray[np.int64]]: ...
    def push_records(
        self, records: npt.NDArray[np.uint8]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32], npt.NDArray[np.int64]]: ...
    def advance(
        self, t: int
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32], npt.NDArray[np.int64]]: ...
    def flush(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32], npt.NDArray[np.int64]]: ...
    @property
    def buffered(self) -> int: ...
    @property
    def pushed(self) -> int: ...
    @property
    def finished(self) -> bool: ...

class FileReader:
    def __init__(
        self,
        path: str,
        format: str | None = None,
        width: int | None = None,
        height: int | None = None,
        monotonic: str = "error",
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
