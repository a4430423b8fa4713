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
import errno
import glob
import hashlib
import io
import json
import os
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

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


#: The longest file name (in bytes) the common file systems take: ext4, XFS, Btrfs, APFS.
NAME_MAX = 255
#: Room kept for what a lock's or temporary file's name adds to its output's name.
_ADDED = 64


def as_text(path: str) -> str:
    """``path`` as text that any UTF-8 writer takes (an HDF5 attribute, a report): bytes of a
    name that are not UTF-8 (an older Latin-1 file name, say) become ``\\xNN`` escapes.

    >>> as_text(os.fsdecode(b"caf\\xe9.dat")), as_text("café.dat")
    ('caf\\\\xe9.dat', 'café.dat')
    """
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def name_fits(target: Path) -> None:
    """Refuses an output whose name is longer than a file name may be (before any other
    question about it, which the OS would answer with an error of its own).

    >>> name_fits(Path("frames.h5"))
    """
    length = len(os.fsencode(target.name))
    if length > NAME_MAX:
        raise ValueError(
            f"cannot write {target}: its name is {length} bytes, over the {NAME_MAX} a file name may "
            "have; give a shorter one"
        )


def file_to_write(target: Path) -> None:
    """Refuses an output whose name does not fit, or whose folder does not exist (astw makes
    no folders for a file).

    >>> file_to_write(Path("frames.h5"))
    """
    name_fits(target)
    if not target.parent.is_dir():
        raise ValueError(f"cannot write {target}: the folder {target.parent} does not exist")


def _base(target: Path) -> str:
    """How the names of ``target``'s lock and temporary files begin: its name, or where what
    they add would pass ``NAME_MAX``, the name's first bytes and a digest of the whole (so
    that two long names that begin alike stay apart)."""
    name = os.fsencode(target.name)
    if len(name) + _ADDED <= NAME_MAX:
        return target.name
    digest = hashlib.blake2b(name, digest_size=8).hexdigest()
    return os.fsdecode(name[: NAME_MAX - _ADDED - len(digest) - 1]) + "~" + digest


def folder_to_write(target: Path, holds: str) -> None:
    """Refuses a ``target`` that is a file where a folder (which ``holds`` says what it holds)
    is written; a missing one is made later, by whoever writes it.

    >>> folder_to_write(Path("report"), "the report")
    """
    name_fits(target)
    if target.exists() and not target.is_dir():
        raise ValueError(f"cannot write {target}: it is a file, and {holds} is a folder; give a folder name")


def refuse_unsafe(target: Path, sources: list[Path], overwrite: bool) -> None:
    """Refuses an output that is one of the inputs, an existing file astw did not write, or
    something other than a file (opening a pipe to look inside would wait for ever)."""
    if target.exists() and not target.is_file():
        what = "a folder" if target.is_dir() else "a pipe, a device or a socket"
        raise ValueError(f"cannot write {target}: it is {what}, not a file; give another output name")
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


#: A run's token in its temporary files' names, as a glob: ``uuid.uuid4().hex``.
_TOKEN = "[0-9a-f]" * 32


@contextlib.contextmanager
def locked(target: Path) -> Iterator[None]:
    """Holds ``TARGET.lock`` for the duration: refused while a live process holds it. A lock
    left by a run that is gone is taken over, and that run's temporary files removed."""
    lock = target.with_name(_base(target) + ".lock")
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
        try:
            with writing(target), os.fdopen(descriptor, "w") as file:
                file.write(str(os.getpid()))
        except OSError:
            lock.unlink(missing_ok=True)
            raise
        break
    else:
        raise ValueError(f"cannot lock {target}: {lock} keeps reappearing")
    # Only a lock's holder writes the target, so its temporary files now are a killed run's.
    for partial in target.parent.glob(glob.escape(f".{_base(target)}.") + _TOKEN + ".partial*"):
        partial.unlink(missing_ok=True)
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def temporary(target: Path, token: str | None = None, suffix: str = "") -> Path:
    """A name beside ``target`` that no other run uses (``token``, a ``uuid.uuid4().hex``,
    names the run), ending in ``suffix`` (for writers that choose the format by the name's
    ending)."""
    return target.with_name(f".{_base(target)}.{token or uuid.uuid4().hex}.partial{suffix}")


def remove_partials(folder: Path, token: str) -> None:
    """Removes the temporary files of the run ``token`` in ``folder`` and below (after an
    interrupt stopped the workers that wrote them)."""
    for partial in folder.rglob(f".*.{token}.partial*"):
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


#: Errors of a device without room for the output: a full disk, a quota, ``ulimit -f``.
NO_ROOM = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def refused_write(error: OSError, target: Path) -> OSError:
    """The error to raise where the OS refused a write of the output ``target``, saying what
    to do.

    >>> refused_write(OSError(28, "No space left on device"), Path("out.h5")).strerror[:55]
    'cannot write out.h5: No space left on device; make room'
    """
    limit = error.errno == errno.EFBIG
    why = "it would pass this process's file size limit (ulimit -f)" if limit else error.strerror
    advice = "make room there, or write elsewhere," if error.errno in NO_ROOM else "write elsewhere"
    return OSError(
        error.errno, f"cannot write {target}: {why}; {advice} and run again (no partial output is left)"
    )


@contextlib.contextmanager
def writing(target: Path) -> Iterator[None]:
    """Raises a write refused for want of room (a full disk, a quota, ``ulimit -f``) as
    ``refused_write`` words it.

    >>> with writing(Path("notes.txt")):
    ...     Path("notes.txt").write_text("room enough")
    11
    >>> os.remove("notes.txt")
    """
    try:
        yield
    except OSError as error:
        if error.errno not in NO_ROOM:
            raise
        raise refused_write(error, target) from None


@contextlib.contextmanager
def whole(target: Path, token: str | None = None) -> Iterator[BinaryIO]:
    """A binary file that becomes ``target`` once written whole: written beside it under a
    temporary name (``token`` names the run), then renamed; a write refused for want of room
    is worded by ``writing``, and no partial file is left either way.

    >>> with whole(Path("notes.txt")) as file:
    ...     file.write(b"all or nothing")
    14
    >>> Path("notes.txt").read_text()
    'all or nothing'
    >>> os.remove("notes.txt")
    """
    partial = temporary(target, token)
    try:
        with writing(target), open(partial, "wb") as file:
            yield file
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)


class _Spilling(io.RawIOBase):
    """The file h5py writes an output through: ``partial`` until the OS refuses a write (a
    full disk, a quota, ``ulimit -f``), then pages in memory. HDF5 never sees the refusal:
    after one it cannot close the file, and the process crashes when the file's objects are
    freed. The writer stops at the next ``refused`` check, so the pages hold at most what it
    wrote meanwhile (one batch of frames and the file's closing metadata)."""

    PAGE = 1 << 16

    def __init__(self, partial: Path) -> None:
        super().__init__()
        self.file = open(partial, "w+b", buffering=0)  # noqa: SIM115  (closed in close())
        self.at = self.size = 0
        self.on_disk = 0  # the file's bytes below this are the output's; others read as zeros
        self.refused: OSError | None = None
        self.pages: dict[int, bytearray] = {}

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = 0) -> int:
        self.at = offset + (0, self.at, self.size)[whence]
        return self.at

    def tell(self) -> int:
        return self.at

    def write(self, data: Any) -> int:
        view = memoryview(data).cast("B")
        done = 0
        while self.refused is None and done < len(view):
            try:
                self.file.seek(self.at + done)
                wrote = self.file.write(view[done:]) or 0
                if not wrote:
                    raise OSError(28, os.strerror(28))
                done += wrote
            except OSError as error:
                self.refused = error
        self.on_disk = max(self.on_disk, self.at + done) if done else self.on_disk
        self._spill(self.at + done, view[done:])
        self.at += len(view)
        self.size = max(self.size, self.at)
        return len(view)

    def _spill(self, offset: int, data: memoryview) -> None:
        while len(data):
            page, start = divmod(offset, self.PAGE)
            if page not in self.pages:
                kept = max(0, min(self.PAGE, self.on_disk - page * self.PAGE))
                self.pages[page] = bytearray(os.pread(self.file.fileno(), kept, page * self.PAGE))
                self.pages[page].extend(bytes(self.PAGE - len(self.pages[page])))
            count = min(self.PAGE - start, len(data))
            self.pages[page][start : start + count] = data[:count]
            offset, data = offset + count, data[count:]

    def readinto(self, buffer: Any) -> int:
        view = memoryview(buffer).cast("B")
        count = max(0, min(len(view), self.size - self.at))
        kept = max(0, min(count, self.on_disk - self.at))
        read = os.preadv(self.file.fileno(), [view[:kept]], self.at) if kept else 0
        view[read:count] = bytes(count - read)
        for page in range(self.at // self.PAGE, (self.at + count - 1) // self.PAGE + 1):
            if page in self.pages:
                base = page * self.PAGE
                start, end = max(self.at, base), min(self.at + count, base + self.PAGE)
                view[start - self.at : end - self.at] = self.pages[page][start - base : end - base]
        self.at += count
        return count

    def truncate(self, size: int | None = None) -> int:
        size = self.at if size is None else size
        if self.refused is None:
            try:
                self.file.truncate(size)
                self.on_disk = size
            except OSError as error:
                self.refused = error
        self.on_disk = min(self.on_disk, size)
        for page in [page for page in self.pages if page * self.PAGE >= size]:
            del self.pages[page]  # extended again, the file reads zeros there
        if size % self.PAGE and size // self.PAGE in self.pages:
            self.pages[size // self.PAGE][size % self.PAGE :] = bytes(self.PAGE - size % self.PAGE)
        self.size = size
        return size

    def close(self) -> None:
        self.file.close()
        super().close()


@contextlib.contextmanager
def hdf5_partial(partial: Path, target: Path) -> Iterator[tuple[Any, Callable[[], None]]]:
    """``partial`` open for writing, as ``(h5py.File, refused)``: call ``refused()`` after each
    write, which raises ``OSError`` naming ``target`` once the OS has refused one (a full disk,
    a quota, a file size limit). The file is closed cleanly either way, and the error raised
    as it leaves.

    >>> with hdf5_partial(Path("out.h5.partial"), Path("out.h5")) as (out, refused):
    ...     out["t_end"] = np.arange(3)
    ...     refused()
    >>> os.remove("out.h5.partial")
    """
    import h5py

    sink = _Spilling(partial)

    def refused() -> None:
        if sink.refused is not None:
            raise refused_write(sink.refused, target)

    try:
        with h5py.File(sink, "w") as out:
            yield out, refused
    finally:
        sink.close()
    refused()


def commit(partial: Path, target: Path) -> None:
    """Verifies ``partial`` and renames it to ``target`` (atomic on one file system)."""
    verify(partial)
    os.replace(partial, target)
