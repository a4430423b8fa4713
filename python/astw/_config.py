"""``astw.Config``: the ASTW parameters of SPEC.md section 2, checked by the engine."""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any

from . import _astw

_INTEGER_FIELDS = ("width", "height", "patch_size", "t_ref", "dt_min", "dt_max", "kernel")


def integer(name: str, value: object, kind: str = "an integer", hint: str = "") -> int:
    """``value`` as an int, or ``TypeError`` naming ``name`` (``kind`` says what is expected,
    ``hint`` how to get it) unless it is an integer (bool is not one), ``ValueError`` beyond
    64 bits: the engine takes 64-bit integers, and a larger Python int would raise a bare
    ``OverflowError`` at its door.

    >>> integer("bins", 2**64)
    Traceback (most recent call last):
    ValueError: bins must fit in 64 bits (-2^63 <= bins < 2^63), got 18446744073709551616
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be {kind}, got {value!r}{hint}")
    value = int(value)
    if not -(1 << 63) <= value < 1 << 63:
        raise ValueError(f"{name} must fit in 64 bits (-2^63 <= {name} < 2^63), got {value}")
    return value


@dataclasses.dataclass(frozen=True)
class Config:
    """ASTW parameters. Immutable, compared by value; invalid values raise ``ValueError``
    naming the parameter.

    Times (``t_ref``, ``dt_min``, ``dt_max``) are in the stream's time unit, microseconds by
    convention. ``gamma`` is the target number of events per pixel inside a window.

    >>> cfg = Config(width=640, height=480)
    >>> cfg.grid
    (120, 160)
    >>> Config(width=640, height=480, kernel=2)
    Traceback (most recent call last):
    ValueError: kernel must be odd and >= 1 (1 = no spatial smoothing), got 2
    """

    width: int
    height: int
    patch_size: int = 4
    gamma: float = 1.7
    t_ref: int = 250_000
    dt_min: int = 1_000
    dt_max: int = 250_000
    alpha: float = 0.5
    kernel: int = 3
    _grid: tuple[int, int] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in _INTEGER_FIELDS:
            object.__setattr__(self, name, integer(name, getattr(self, name)))
        for name in ("gamma", "alpha"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise TypeError(f"{name} must be a real number, got {value!r}")
            object.__setattr__(self, name, float(value))
        grid = _astw.check_config(*self._engine_arguments())
        object.__setattr__(self, "_grid", grid)

    def _engine_arguments(self) -> tuple[int, int, int, float, int, int, int, float, int]:
        return (
            self.width,
            self.height,
            self.patch_size,
            self.gamma,
            self.t_ref,
            self.dt_min,
            self.dt_max,
            self.alpha,
            self.kernel,
        )

    @property
    def grid(self) -> tuple[int, int]:
        """``(gy, gx)``: patch rows ``ceil(height / patch_size)`` and columns
        ``ceil(width / patch_size)``.

        >>> Config(width=30, height=22).grid
        (6, 8)
        """
        return self._grid

    @classmethod
    def fixed(cls, width: int, height: int, window: int, **changes: Any) -> Config:
        """The fixed-window baseline (the paper's comparison): ``dt_min = dt_max = window``, so
        every window is ``[t_start + k * window, t_start + (k + 1) * window)``, as Tonic's
        ``SliceByTime(time_window=window, include_incomplete=True)`` (which, unlike this, drops an
        event lying exactly on the last boundary).

        >>> Config.fixed(640, 480, 10_000).dt_max
        10000
        """
        window = integer("window", window, "an integer length of time (µs by convention)")
        if window < 1:
            raise ValueError(f"window must be >= 1 (time units), got {window}")
        return cls(width=width, height=height, dt_min=window, dt_max=window, **changes)

    @classmethod
    def global_adaptive(cls, width: int, height: int, **changes: Any) -> Config:
        """The global adaptive window (the paper's "w/o patching" ablation): one patch covers
        the whole sensor, so all pixels share one window ``γ / D`` of the mean density.

        The other ablations are plain parameters: ``kernel=1`` (no spatial smoothing) and
        ``alpha=1.0`` (no temporal smoothing).

        >>> Config.global_adaptive(640, 480).grid
        (1, 1)
        """
        return cls(width=width, height=height, patch_size=max(width, height), kernel=1, **changes)

    def replace(self, **changes: Any) -> Config:
        """A copy with some parameters changed (and checked again).

        >>> Config(width=640, height=480).replace(kernel=1).kernel
        1
        """
        return dataclasses.replace(self, **changes)
