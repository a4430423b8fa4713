"""Outputs of the command line that appear whole or not at all.

Each output is written under a temporary name unique to the run, read back completely, and
only then renamed into place. A lock file beside it lets one run at a time write it: a second
run on the same output is refused with the first's pid, a lock whose process is gone is taken
over. Every output records the settings that made it, so that a rerun keeps what is still
right and redoes what is not. An existing file that astw did not write is never replaced
without ``--overwrite``, and an output is never one of the inputs.
"""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

#: The HDF5 attribute that holds the settings an output was made with (JSON).
SETTINGS = "astw_settings"


def settings_of(source: str, values: dict[str, Any]) -> str:
    """The settings of one output as canonical JSON: ``values`` (options, config, version)
    with the input's size and modification time, so that a changed input is redone too."""
    stat = os.stat(source)
    return json.dumps(
        {**values, "input_bytes": stat.st_size, "input_mtime_ns": stat.st_mtime_ns}, sort_keys=True
    )


def written_settings(target: Path) -> str | None:
    """The settings recorded in ``target`` if it is a complete astw output, else None."""
    if not target.is_file():
        return None
    try:
        import h5py

        with h5py.File(target, "r") as out:
            if not out.attrs.get("complete", False):
                return None
            value = out.attrs.get(SETTINGS)
            return value.decode() if isinstance(value, bytes) else None if value is None else str(value)
    except (OSError, ValueError):
        return None


def folder_exists(target: Path) -> None:
    """Refuses an output whose folder does not exist (astw makes no folders for a file).

    >>> folder_exists(Path("frames.h5"))
    """
    if not target.parent.is_dir():
        raise ValueError(f"cannot write {target}: the folder {target.parent} does not exist")


def folder_to_write(target: Path, holds: str) -> None:
    """Refuses a ``target`` that is a file where a folder (which ``holds`` says what it holds)
    is written; a missing one is made later, by whoever writes it.

    >>> folder_to_write(Path("report"), "the report")
    """
    if target.exists() and not target.is_dir():
        raise ValueError(f"cannot write {target}: it is a file, and {holds} is a folder; give a folder name")


def refuse_unsafe(target: Path, sources: list[Path], overwrite: bool) -> None:
    """Refuses an output that is one of the inputs, or an existing file astw did not write."""
    for source in sources:
        if target.resolve() == source.resolve() or (target.exists() and os.path.samefile(target, source)):
            raise ValueError(f"cannot write {target}: it is the input {source}; give another output name")
    if target.exists() and not overwrite and written_settings(target) is None and not _is_astw_output(target):
        raise ValueError(
            f"{target} exists and was not written by astw (or is incomplete); pass --overwrite to replace it"
        )


def _is_astw_output(target: Path) -> bool:
    try:
        import h5py

        with h5py.File(target, "r") as out:
            return SETTINGS in out.attrs
    except (OSError, ValueError):
        return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def locked(target: Path) -> Iterator[None]:
    """Holds ``TARGET.lock`` for the duration: refused while a live process holds it."""
    lock = target.with_name(target.name + ".lock")
    for _ in range(2):
        try:
            descriptor = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                holder = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                holder = 0
            if holder and _alive(holder):
                raise ValueError(
                    f"another astw run (pid {holder}) is writing {target}; wait for it, or remove "
                    f"{lock} if no such run is going on"
                ) from None
            lock.unlink(missing_ok=True)  # left by a run that is gone
            continue
        with os.fdopen(descriptor, "w") as file:
            file.write(str(os.getpid()))
        break
    else:
        raise ValueError(f"cannot lock {target}: {lock} keeps reappearing")
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def temporary(target: Path, token: str | None = None, suffix: str = "") -> Path:
    """A name beside ``target`` that no other run uses (``token`` names the run), ending in
    ``suffix`` (for writers that choose the format by the name's ending)."""
    return target.with_name(f".{target.name}.{token or uuid.uuid4().hex}.partial{suffix}")


def remove_partials(folder: Path, token: str) -> None:
    """Removes the temporary files of the run ``token`` (after an interrupt)."""
    for partial in folder.glob(f".*.{token}.partial"):
        partial.unlink(missing_ok=True)


def verify(path: Path) -> None:
    """Reads every dataset of the HDF5 file ``path`` back, a chunk at a time: a file whose data
    cannot be read is not renamed into place."""
    import h5py

    with h5py.File(path, "r") as out:
        for name in out:
            dataset = out[name]
            if not dataset.shape:
                dataset[()]
                continue
            row = dataset.dtype.itemsize * int(np.prod(dataset.shape[1:], dtype=np.int64))
            step = max(1, (1 << 26) // max(1, row))  # rows of 64 MiB at a time
            for start in range(0, len(dataset), step):
                dataset[start : start + step]


def commit(partial: Path, target: Path) -> None:
    """Verifies ``partial`` and renames it to ``target`` (atomic on one file system)."""
    verify(partial)
    os.replace(partial, target)
