"""The README's quickstart: ASTW on a synthetic two-speed scene, summarized as a table.

Run it with ``python -m astw.quickstart``. A fast bar (4000 px/s) and a slow one (200 px/s)
move through two lanes of a 128 x 96 sensor with some noise; ASTW should give the fast lane
short windows and the slow lane long ones.

>>> from astw.quickstart import summarize
>>> print(summarize())  # doctest: +ELLIPSIS
astw quickstart...
"""

from __future__ import annotations

from .synthetic import summarize

__all__ = ["summarize"]

if __name__ == "__main__":
    print(summarize())
