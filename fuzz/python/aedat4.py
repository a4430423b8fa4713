"""Any bytes as an AEDAT4 file through ``astw.read`` (atheris): only ``ValueError`` or
``OSError`` naming the file may come out, never a panic or another exception.

    pip install atheris && python fuzz/python/aedat4.py CORPUS_DIR -max_total_time=600

Seed the corpus with real AEDAT4 files (for example written by dv-processing).
"""

from __future__ import annotations

import os
import sys
import tempfile

import atheris

with atheris.instrument_imports():
    import astw

PATH = os.path.join(tempfile.mkdtemp(), "input.aedat4")


def one_input(data: bytes) -> None:
    with open(PATH, "wb") as file:
        file.write(data)
    try:
        astw.read(PATH, width=64, height=48)
    except (ValueError, OSError) as error:
        if PATH not in str(error):
            raise AssertionError(f"an error without the path: {error!r}") from None


if __name__ == "__main__":
    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()
