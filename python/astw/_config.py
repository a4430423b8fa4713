"""``astw.Config``: the ASTW parameters of SPEC.md section 2, checked by the engine."""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any

from . import _astw

_INTEGER_FIELDS = ("width", "height", "patch_size", "t_ref", "dt_min", "dt_max", "kernel")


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
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise TypeError(f"{name} must be an integer, got {value!r}")
            object.__setattr__(self, name, int(value))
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

    def replace(self, **changes: Any) -> Config:
        """A copy with some parameters changed (and checked again).

        >>> Config(width=640, height=480).replace(kernel=1).kernel
        1
        """
        return dataclasses.replace(self, **changes)
