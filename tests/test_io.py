"""Event files (SPEC.md section 7): decoders equal the references, chunking, time ranges,
geometry, time policy, HDF5/AEDAT4/npy backends, and corrupt input refused cleanly."""

from __future__ import annotations

import copy as copy_module
import os
import pickle
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import REAL

import astw

FILES: list[tuple[str, str, str, dict[str, Any], tuple[int, int]]] = [
    ("sparklers_evt2.raw", "sparklers_evt2.npy", "evt2", {}, (640, 480)),
    ("driving_evt3.raw", "driving_evt3.npy", "evt3", {}, (1280, 720)),
    ("ncars_sample.dat", "ncars_sample.npy", "dat", {"width": 120, "height": 100}, (120, 100)),
]


def real_path(name: str) -> Path:
    path = REAL / name
    if not path.is_file():
        pytest.skip(f"{path} is absent (the shared test data is not checked out here)")
    return path


@pytest.mark.parametrize(("raw", "npy", "format", "size", "geometry"), FILES)
def test_decoder_equals_reference(
    raw: str, npy: str, format: str, size: dict[str, Any], geometry: tuple[int, int]
) -> None:
    reference = np.load(real_path(npy))
    recording = astw.read(real_path(raw), **size)
    assert (recording.format, recording.width, recording.height) == (format, *geometry)
    assert recording.events.dtype == astw.EVENT_DTYPE
    assert recording.events.tobytes() == reference.tobytes()
    for chunk_events in (1_000, 77_777):
        events = astw.stream(real_path(raw), chunk_events=chunk_events, **size)
        chunks = list(events)
        assert all(len(c) <= chunk_events + 11 for c in chunks)
        assert np.concatenate(chunks).tobytes() == reference.tobytes()


@pytest.mark.parametrize(("raw", "npy", "format", "size", "geometry"), FILES)
def test_time_range_equals_slicing(
    raw: str, npy: str, format: str, size: dict[str, Any], geometry: tuple[int, int]
) -> None:
    reference = np.load(real_path(npy))
    t = reference["t"]
    for lo, hi in [(0.25, 0.5), (0.0, 0.1), (0.9, 1.0)]:
        t_start = int(t[0] + lo * (t[-1] - t[0]))
        t_end = int(t[0] + hi * (t[-1] - t[0]))
        expected = reference[(t >= t_start) & (t < t_end)]
        got = astw.read(real_path(raw), t_start=t_start, t_end=t_end, **size).events
        assert got.tobytes() == expected.tobytes()
        streamed = list(astw.stream(real_path(raw), chunk_events=5_000, t_start=t_start, **size))
        assert np.concatenate(streamed).tobytes() == reference[t >= t_start].tobytes()


def test_geometry_errors_say_what_to_give(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="give width= and height="):
        astw.read(real_path("ncars_sample.dat"))
    np.save(tmp_path / "e.npy", np.zeros(3, dtype=astw.EVENT_DTYPE))
    with pytest.raises(ValueError, match="give width= and height="):
        astw.read(tmp_path / "e.npy")
    with pytest.raises(ValueError, match="give height="):
        astw.read(tmp_path / "e.npy", width=10)
    with pytest.raises(FileNotFoundError):
        astw.read(tmp_path / "missing.raw")
    (tmp_path / "x.bin").write_bytes(b"\x01\x02\x03")
    with pytest.raises(ValueError, match="unknown event file format"):
        astw.read(tmp_path / "x.bin")


def dat_file(path: Path, times: list[int], width: int = 64, height: int = 48) -> Path:
    header = f"% Data file containing Event2D events.\n% Width {width}\n% Height {height}\n".encode()
    records = b"".join(
        int(t).to_bytes(4, "little")
        + ((i % width) | ((i % height) << 14) | ((i % 2) << 28)).to_bytes(4, "little")
        for i, t in enumerate(times)
    )
    path.write_bytes(header + b"\x00\x08" + records)
    return path


def test_a_file_whose_name_is_not_utf8_is_read(tmp_path: Path) -> None:
    """A Latin-1 name (bytes a Linux file system keeps as they are) failed in the Rust readers
    with UnicodeEncodeError, before the file was opened."""
    events = astw.synthetic.bars(64, 48, duration=20_000).events
    folder = os.fsencode(tmp_path)
    try:
        dat = astw.synthetic.write_dat(os.fsdecode(folder + b"/r\xe9sum\xe9_td.dat"), events, 64, 48)
    except OSError:
        pytest.skip("this file system refuses names that are not UTF-8")
    npy = os.fsdecode(folder + b"/\xff.npy")
    np.save(npy, events)
    for path in (dat, os.fsencode(dat), npy):
        got = astw.read(path, width=64, height=48)
        assert got.events.tobytes() == events.tobytes()
        assert (
            np.concatenate(list(astw.stream(path, 5_000, width=64, height=48))).tobytes() == events.tobytes()
        )
    with pytest.raises(FileNotFoundError, match="missing.dat"):
        astw.read(folder + b"/\xfd missing.dat")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes are POSIX's")
def test_a_pipe_a_folder_or_a_device_is_refused_as_not_a_file(tmp_path: Path) -> None:
    """A recording fed through a named pipe (or ``<(zcat rec.dat.gz)``) lost its first bytes to
    the format's detection, and its header was parsed from byte 16 on: a misleading error, or
    with ``format=`` a wrong read. Pipes, folders and devices are now refused by name."""
    events = astw.synthetic.bars(64, 48, duration=20_000).events
    dat = astw.synthetic.write_dat(tmp_path / "r.dat", events, 64, 48)
    pipe = tmp_path / "r_fifo.dat"
    os.mkfifo(pipe)
    # A pipe nothing writes to: opening it to read it waited for ever (so, in a child).
    idle = tmp_path / "idle.dat"
    os.mkfifo(idle)
    code = f"import astw\ntry:\n    astw.read({str(idle)!r})\nexcept ValueError as error:\n    print(error)"
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert child.stdout.startswith(f"{idle}: a pipe, not a file"), child.stderr
    writer = os.open(pipe, os.O_RDWR | os.O_NONBLOCK)
    try:
        os.write(writer, dat.read_bytes()[:4096])
        refused = r"r_fifo\.dat: a pipe, not a file; astw reads recordings from files"
        for format in [None, "evt2"]:
            with pytest.raises(ValueError, match=refused):
                astw.read(pipe, format=format)
            with pytest.raises(ValueError, match=refused):
                astw.stream(pipe, 1_000, format=format)
    finally:
        os.close(writer)
    with pytest.raises(ValueError, match=r"a folder, not a file; give a recording in it"):
        astw.read(tmp_path)
    if os.path.exists("/dev/zero"):
        with pytest.raises(ValueError, match=r"/dev/zero: a device or a socket, not a file"):
            astw.read("/dev/zero", format="dat")
    assert astw.read(dat).events.tobytes() == events.tobytes()


def test_a_path_given_as_bytes_is_read_as_its_string_is(tmp_path: Path) -> None:
    scene = astw.synthetic.bars(64, 48, duration=20_000)
    path = astw.synthetic.write_dat(tmp_path / "scene.dat", scene.events, 64, 48)
    expected = astw.read(path).events
    assert np.array_equal(astw.read(bytes(path)).events, expected)
    assert np.array_equal(np.concatenate(list(astw.stream(bytes(path), 1_000))), expected)


def test_out_of_order_timestamps(tmp_path: Path) -> None:
    path = dat_file(tmp_path / "back.dat", [10, 20, 15, 30])
    with pytest.raises(ValueError, match=r"timestamp 15 of event 2 \(byte \d+\) is below the previous 20"):
        astw.read(path)
    clamped = astw.read(path, monotonic="clamp")
    assert clamped.events["t"].tolist() == [10, 20, 20, 30]
    assert (clamped.width, clamped.height) == (64, 48)
    np.save(tmp_path / "back.npy", astw.read(path, monotonic="clamp").events[[0, 3, 1]])
    with pytest.raises(ValueError, match="timestamp 20 of event 2 is below the previous 30"):
        astw.read(tmp_path / "back.npy", width=64, height=48)
    with pytest.raises(ValueError, match='monotonic must be "error" or "clamp"'):
        astw.read(path, monotonic="sort")


def test_a_dat_seek_never_steps_over_events_of_the_range(tmp_path: Path) -> None:
    """The bisection for ``t_start`` landed on a late event (400 among 600, 650, 700) and
    skipped 600 and 650: an error-mode read returned [700, 800, 900] with no error, and a
    clamped one lost them too."""
    late = dat_file(tmp_path / "late.dat", [0, 100, 600, 650, 400, 700, 800, 900])
    with pytest.raises(ValueError, match=r"timestamp 400 of event 4 \(byte \d+\) is below the previous 650"):
        astw.read(late, t_start=500)
    clamped = astw.read(late, t_start=500, monotonic="clamp").events["t"].tolist()
    whole = astw.read(late, monotonic="clamp").events["t"]
    assert clamped == whole[whole >= 500].tolist() == [600, 650, 650, 700, 800, 900]
    # Far into a long file the seek still skips the start, and an error names the event's
    # place in the file, not in what was read after the seek.
    times = list(range(0, 400_000, 2))
    times[150_000] = 7
    path = dat_file(tmp_path / "long.dat", times)
    header = len(path.read_bytes()) - 8 * len(times)
    offset = header + 8 * 150_000
    with pytest.raises(ValueError, match=f"timestamp 7 of event 150000 \\(byte {offset}\\)"):
        astw.read(path, t_start=200_000)
    ordered = dat_file(tmp_path / "ordered.dat", list(range(0, 400_000, 2)))
    assert astw.read(ordered, t_start=200_001).events["t"][:2].tolist() == [200_002, 200_004]
    # Past 2^32 µs (71.6 min) the DAT clock wraps: the bisection over raw stamps found nothing
    # at or after a t_start beyond them, and landed past the wrap for one before it.
    wrapped = dat_file(tmp_path / "wrapped.dat", [4_294_960_000, 4_294_965_000, 4_294_967_000, 100, 200, 300])
    whole = astw.read(wrapped).events["t"]
    assert whole.tolist()[3:] == [2**32 + 100, 2**32 + 200, 2**32 + 300]
    for t_start in (2**32 + 150, 4_294_964_000):
        assert astw.read(wrapped, t_start=t_start).events["t"].tolist() == whole[whole >= t_start].tolist()
    # A recording of 1.5 turns of the clock ends on a stamp above its first: the first and last
    # stamps alone said no wrap, and a t_start just before it read no event at all.
    turns = np.linspace(1_000, 2**32 + 2**31, 200_000).astype(np.int64)
    wrapped = dat_file(tmp_path / "turns.dat", (turns % 2**32).tolist())
    whole = astw.read(wrapped).events["t"]
    assert whole.tolist() == turns.tolist()
    for t_start in (2**32 - 5_000, 2**32 - 2**28, 2**31):
        assert astw.read(wrapped, t_start=t_start).events["t"].tolist() == whole[whole >= t_start].tolist()


@pytest.mark.parametrize(
    ("options", "error", "message"),
    [
        ({"t_start": 500, "t_end": 100}, ValueError, "t_start = 500 is after t_end = 100"),
        ({"t_start": 1.5}, TypeError, r"t_start must be an integer timestamp .* int\(t \* 1e6\)"),
        ({"t_end": True}, TypeError, "t_end must be an integer timestamp"),
        ({"width": -1, "height": 48}, ValueError, "width must be between 1 and 65535 pixels, got -1"),
        ({"width": 64, "height": 70_000}, ValueError, "height must be between 1 and 65535"),
        ({"width": 64.0, "height": 48}, TypeError, "width must be an integer number of pixels"),
        ({"monotonic": "sort"}, ValueError, 'monotonic must be "error" or "clamp", got "sort"'),
        ({"monotonic": 1}, TypeError, 'monotonic must be "error" or "clamp", got 1'),
        ({"format": 3}, TypeError, "unknown format 3; choose one of dat, evt2"),
        ({"format": "raw"}, ValueError, 'unknown format "raw"; choose one of dat, evt2'),
        ({"t_end": -(2**64)}, ValueError, r"t_end must fit in 64 bits .* got -18446744073709551616"),
        ({"width": 2**64, "height": 48}, ValueError, "width must fit in 64 bits"),
    ],
)
def test_bad_reader_options_are_refused_before_reading(
    tmp_path: Path, options: dict[str, Any], error: type[Exception], message: str
) -> None:
    # Every backend: the Rust decoders and the Python ones, for read and for stream.
    dat = dat_file(tmp_path / "a.dat", [10, 20, 30])
    np.save(tmp_path / "a.npy", astw.read(dat).events)
    for path in (dat, tmp_path / "a.npy"):
        with pytest.raises(error, match=message):
            astw.read(path, **options)
        with pytest.raises(error, match=message):
            astw.stream(path, **options)


def test_a_stream_closes_its_file_on_leaving_a_with_block(tmp_path: Path) -> None:
    h5py = pytest.importorskip("h5py")
    scene = astw.synthetic.bars(64, 48, duration=20_000).events
    dat = astw.synthetic.write_dat(tmp_path / "s.dat", scene, 64, 48)
    with h5py.File(tmp_path / "s.h5", "w") as file:
        for name in "xytp":
            file.create_dataset(f"events/{name}", data=scene[name])
    for path in (dat, tmp_path / "s.h5"):
        with astw.stream(path, 1_000, width=64, height=48) as events:
            first = next(events)
        assert len(first) == 1_000 and list(events) == [], path
        events.close()  # closing twice is harmless
    # The HDF5 file is closed: h5py may open it for writing again.
    with h5py.File(tmp_path / "s.h5", "a") as file:
        assert len(file["events/t"]) == len(scene)
    opened = astw.stream(dat, 1_000)
    opened.close()
    assert not hasattr(opened, "_reader") and list(opened) == []


def test_a_stream_is_neither_pickled_nor_copied(tmp_path: Path) -> None:
    """A copy shared the open file's read position (a shallow copy yielded what the original
    then missed; a pickle failed on the reader's type): both are refused with advice."""
    scene = astw.synthetic.bars(64, 48, duration=20_000).events
    dat = astw.synthetic.write_dat(tmp_path / "s.dat", scene, 64, 48)
    np.save(tmp_path / "s.npy", scene)
    for path in (dat, tmp_path / "s.npy"):
        with astw.stream(path, 1_000, width=64, height=48) as events:
            for copy in (pickle.dumps, copy_module.copy, copy_module.deepcopy):
                with pytest.raises(TypeError, match=r"cannot be pickled or copied.*astw\.stream\("):
                    copy(events)
            assert sum(len(chunk) for chunk in events) == len(scene)


def test_chunk_events_is_checked(tmp_path: Path) -> None:
    dat = dat_file(tmp_path / "a.dat", [10, 20, 30])
    two: Any = np.int64(2)  # NumPy integers are accepted too
    assert [len(c) for c in astw.stream(dat, chunk_events=two)] == [2, 1]
    bad: Any
    for bad, error, message in [
        (0, ValueError, "chunk_events must be a whole number >= 1, got 0"),
        (2**64, ValueError, "chunk_events must fit in 64 bits"),
        (1.5, TypeError, "chunk_events must be a whole number >= 1, got 1.5"),
    ]:
        with pytest.raises(error, match=message):
            astw.stream(dat, chunk_events=bad)


def test_a_header_that_names_its_format_settles_it(tmp_path: Path) -> None:
    """``format=`` is for files that do not say. Where the header names another format, or one
    astw does not decode (Prophesee's EVT 2.1), the bytes read as the format asked for would
    give wrong events, not an error, so the file is refused with what to do."""
    words = np.array([0x8 << 28, 1 << 28 | 5 << 22 | 3 << 11 | 2], "<u4").tobytes()
    plain = tmp_path / "plain.raw"
    plain.write_bytes(b"% geometry 8x8\n" + words)
    assert astw.read(plain, format="evt2").events[["x", "y", "t", "p"]].tolist() == [(3, 2, 5, 1)]
    stated = tmp_path / "stated.raw"
    stated.write_bytes(b"% evt 2.0\n% geometry 8x8\n" + words)
    assert len(astw.read(stated).events) == len(astw.read(stated, format="evt2").events) == 1
    with pytest.raises(ValueError, match='its events are EVT 2.0, not format="evt3"; drop format='):
        astw.read(stated, format="evt3")
    for header, named in [(b"% evt 2.1\n", "EVT 2.1"), (b"% format EVT21;height=8;width=8\n", "EVT21")]:
        other = tmp_path / "other.raw"
        other.write_bytes(header + b"% geometry 8x8\n" + words)
        for format in [None, "evt2"]:
            with pytest.raises(ValueError, match=f"header names {named} events, which astw does not decode"):
                astw.read(other, format=format)


def test_data_after_a_header_without_end_may_begin_with_a_percent_sign(tmp_path: Path) -> None:
    """Recordings from older Metavision versions end their header without ``% end``. An EVT 2.0
    file whose first word is a time high of 0x25 starts its data with the byte ``%``; that word
    and the bytes up to the next newline were read as a header line, and the rest misaligned."""
    words = [0x8 << 28 | 0x25, 1 << 28 | 5 << 22 | 3 << 11 | 2, 0 << 28 | 9 << 22 | 10 << 11 | 10]
    path = tmp_path / "percent.raw"
    path.write_bytes(b"% evt 2.0\n% geometry 64x48\n" + np.array(words, "<u4").tobytes())
    got = astw.read(path).events[["x", "y", "t", "p"]].tolist()
    assert got == [(3, 2, 0x25 << 6 | 5, 1), (10, 10, 0x25 << 6 | 9, 0)]


def test_events_before_the_first_time_high_have_no_time_and_are_skipped(tmp_path: Path) -> None:
    """A recording cut out of a stream may begin before its first TIME_HIGH. Prophesee's decoder
    (OpenEB) skips those words; astw gave their events the time of their low bits alone (0 to
    63 µs in EVT 2.0), far before the rest, as if the camera had paused for the whole recording."""
    high = 0x8 << 28 | 1_000  # EVT 2.0: t = 1000 << 6 | low
    evt2 = [
        1 << 28 | 7 << 22 | 1 << 11 | 1,
        high,
        1 << 28 | 5 << 22 | 3 << 11 | 2,
        0 << 28 | 9 << 22 | 4 << 11 | 2,
    ]
    (tmp_path / "cut2.raw").write_bytes(b"% evt 2.0\n% geometry 8x8\n" + np.array(evt2, "<u4").tobytes())
    # EVT 3.0: y 2, x 1 (ON) before any time; then time high 300, time low 7, y 2, x 3 (ON).
    evt3 = [
        0x0 << 12 | 2,
        0x2 << 12 | 1 << 11 | 1,
        0x8 << 12 | 300,
        0x6 << 12 | 7,
        0x0 << 12 | 2,
        0x2 << 12 | 1 << 11 | 3,
    ]
    (tmp_path / "cut3.raw").write_bytes(b"% evt 3.0\n% geometry 8x8\n" + np.array(evt3, "<u2").tobytes())
    expected = {
        "cut2.raw": [(3, 2, 1_000 << 6 | 5, 1), (4, 2, 1_000 << 6 | 9, 0)],
        "cut3.raw": [(3, 2, 300 << 12 | 7, 1)],
    }
    for name, events in expected.items():
        assert astw.read(tmp_path / name).events[["x", "y", "t", "p"]].tolist() == events, name
        one_by_one = np.concatenate(list(astw.stream(tmp_path / name, chunk_events=1)))
        assert one_by_one[["x", "y", "t", "p"]].tolist() == events, name


def test_a_file_whose_first_bytes_say_what_it_is_is_not_read_as_another_format(tmp_path: Path) -> None:
    """AEDAT 2/3 and Event Stream files were refused as of no known format, with the advice to
    pass ``format=``, which decoded their bytes as another format's; so did a Prophesee format
    forced on any file whose first bytes say what it is."""
    (tmp_path / "davis.aedat").write_bytes(b"#!AER-DAT3.1\r\n#Format: RAW\r\n" + bytes(64))
    (tmp_path / "atis.es").write_bytes(b"Event Stream\x02\x00\x00\x01" + bytes(64))
    for name, message in [("davis.aedat", "AEDAT 2 or 3 file"), ("atis.es", "Event Stream (.es) file")]:
        with pytest.raises(ValueError, match=f"{name}: it is an {re.escape(message)}") as refused:
            astw.read(tmp_path / name)
        assert "format=" not in str(refused.value)
        with pytest.raises(ValueError, match=f"{name}: it is an {re.escape(message)}"):
            astw.read(tmp_path / name, format="evt3", width=64, height=48)
    # A Prophesee format forced on a file whose first bytes make it another kind decoded
    # thousands of wrong events (with a large sensor and monotonic="clamp").
    np.save(tmp_path / "scene.npy", astw.synthetic.bars(64, 48, duration=20_000).events)
    for fmt in ("dat", "evt2", "evt3"):
        with pytest.raises(
            ValueError, match=f'first bytes make it a .npy array, not format="{fmt}"; drop format='
        ):
            astw.read(tmp_path / "scene.npy", format=fmt, width=65535, height=65535, monotonic="clamp")


def test_truncated_files_name_the_byte_offset(tmp_path: Path) -> None:
    for name in ("sparklers_evt2.raw", "driving_evt3.raw", "ncars_sample.dat"):
        data = real_path(name).read_bytes()
        cut = tmp_path / name
        cut.write_bytes(data[: len(data) // 2 + 1])  # mid-word for every word size
        with pytest.raises(ValueError, match=rf"{cut}: file truncated: .* at byte \d+"):
            astw.read(cut, width=120, height=100)


def test_a_stream_that_stopped_at_an_error_never_seems_to_end(tmp_path: Path) -> None:
    """After an error part-way, a stream's reader is gone: a later ``next`` or loop used to end
    quietly, as if the file had, with the events after the error never read."""
    late = astw.synthetic.bars(64, 48, duration=60_000).events
    late["t"][6_000] = 0  # out of order, in the second chunk
    np.save(tmp_path / "late.npy", late)
    words = np.array([0x8 << 28, *(1 << 28 | 5 << 22 | 3 << 11 | 2 for _ in range(3_000))], "<u4").tobytes()
    (tmp_path / "cut.raw").write_bytes(b"% evt 2.0\n% geometry 8x8\n" + words + b"\x00")
    for path in [tmp_path / "late.npy", tmp_path / "cut.raw"]:
        chunks = astw.stream(
            path, chunk_events=1_000 if path.suffix == ".raw" else 5_000, width=64, height=48
        )
        assert len(next(chunks)) > 0
        with pytest.raises(ValueError, match="out of order|truncated"):
            list(chunks)
        for _ in range(2):
            with pytest.raises(RuntimeError, match=f"this stream stopped at ValueError: .*{path.name}"):
                next(chunks)
        with pytest.raises(RuntimeError, match="open it again with astw.stream"):
            list(chunks)


def test_fuzzed_files_decode_or_raise_value_error(tmp_path: Path) -> None:
    """Thousands of truncated and byte-mutated sample prefixes: never a crash or a hang."""
    rng = np.random.default_rng(1234)
    outcomes = {"decoded": 0, "refused": 0}
    for name in ("sparklers_evt2.raw", "driving_evt3.raw", "ncars_sample.dat"):
        data = real_path(name).read_bytes()[:6_000]
        for trial in range(700):
            mutated = bytearray(data[: int(rng.integers(1, len(data)))])
            for _ in range(int(rng.integers(0, 8))):
                mutated[int(rng.integers(0, len(mutated)))] = int(rng.integers(0, 256))
            path = tmp_path / f"{trial}{Path(name).suffix}"
            path.write_bytes(bytes(mutated))
            try:
                astw.read(path, width=120, height=100, monotonic="clamp" if trial % 2 else "error")
                outcomes["decoded"] += 1
            except ValueError as error:
                assert str(path) in str(error)
                outcomes["refused"] += 1
    assert outcomes["decoded"] > 100 and outcomes["refused"] > 100


def test_npy_layouts(tmp_path: Path) -> None:
    events = astw.read(real_path("ncars_sample.dat"), width=120, height=100).events
    tonic_like = np.zeros(len(events), dtype=[("x", "<i8"), ("y", "<i8"), ("t", "<i8"), ("p", "<i8")])
    for name in "xytp":
        tonic_like[name] = events[name]
    np.save(tmp_path / "tonic.npy", tonic_like)
    got = astw.read(tmp_path / "tonic.npy", width=120, height=100)
    assert got.format == "npy" and got.events.tobytes() == events.tobytes()
    t = events["t"]
    ranged = astw.read(tmp_path / "tonic.npy", width=120, height=100, t_start=int(t[100]), t_end=int(t[900]))
    assert ranged.events.tobytes() == events[(t >= t[100]) & (t < t[900])].tobytes()


def test_a_npy_time_range_is_found_by_bisection_and_keeps_what_a_whole_read_keeps(tmp_path: Path) -> None:
    """``t_start`` starts a ``.npy`` read near its first event (the mapped times bisected) rather
    than at the file's start; the events kept are a whole read's, and an event out of order just
    before that place is still reported, as in a DAT file."""
    events = astw.synthetic.bars(640, 480, duration=200_000, noise_rate=1.0).events
    t = events["t"]
    np.save(tmp_path / "scene.npy", events)
    for t_start, t_end in [(150_000, 170_000), (int(t[300_000]), None), (-5, 1_000), (10**9, None)]:
        got = astw.read(tmp_path / "scene.npy", width=640, height=480, t_start=t_start, t_end=t_end).events
        keep = (t >= t_start) & (t < (t_end if t_end is not None else 10**10))
        assert got.tobytes() == events[keep].tobytes(), (t_start, t_end)
    late = events.copy()
    late["t"][300_000] = late["t"][300_000 - 1] + 50
    late["t"][300_001] = late["t"][300_000] - 1
    np.save(tmp_path / "late.npy", late)
    with pytest.raises(ValueError, match="event 300001 is below the previous"):
        astw.read(tmp_path / "late.npy", width=640, height=480, t_start=int(late["t"][300_000]) + 10)
    unsigned = np.zeros(3, [("x", "<u2"), ("y", "<u2"), ("t", "<u8"), ("p", "u1")])
    unsigned["t"] = [5, 6, 7]
    np.save(tmp_path / "unsigned.npy", unsigned)
    assert astw.read(tmp_path / "unsigned.npy", width=8, height=8, t_start=-3).events["t"].tolist() == [
        5,
        6,
        7,
    ]


def dsec_file(path: Path, events: np.ndarray, t_offset: int, compression: Any) -> None:
    h5py = pytest.importorskip("h5py")
    relative = events["t"] - t_offset
    with h5py.File(path, "w") as file:
        group = file.create_group("events")
        for name, dtype in (("x", "u2"), ("y", "u2"), ("t", "u4"), ("p", "u1")):
            values = relative if name == "t" else events[name]
            group.create_dataset(name, data=values.astype(dtype), chunks=True, **compression)
        file.create_dataset("t_offset", data=np.int64(t_offset))
        ms = np.arange(0, int(relative[-1]) // 1000 + 2) * 1000
        file.create_dataset("ms_to_idx", data=np.searchsorted(relative, ms, side="left").astype("u8"))


def test_dsec_hdf5_round_trip(tmp_path: Path) -> None:
    hdf5plugin = pytest.importorskip("hdf5plugin")
    events = np.load(real_path("sparklers_evt2.npy"))[:200_000]
    t_offset = int(events["t"][0]) - 500
    dsec_file(tmp_path / "events.h5", events, t_offset, dict(hdf5plugin.Zstd()))
    recording = astw.read(tmp_path / "events.h5", width=640, height=480)
    assert recording.format == "hdf5"
    assert recording.events.tobytes() == events.tobytes()
    t = events["t"]
    t_start, t_end = int(t[50_000]) + 3, int(t[150_000])
    ranged = astw.read(tmp_path / "events.h5", width=640, height=480, t_start=t_start, t_end=t_end)
    assert ranged.events.tobytes() == events[(t >= t_start) & (t < t_end)].tobytes()
    chunks = list(astw.stream(tmp_path / "events.h5", chunk_events=30_000, width=640, height=480))
    assert max(len(c) for c in chunks) <= 30_000
    assert np.concatenate(chunks).tobytes() == events.tobytes()


def test_an_hdf5_index_of_another_convention_skips_no_event_of_the_range(tmp_path: Path) -> None:
    """An ``ms_to_idx`` counted from the first event, in a file whose times start at 10 s with
    no ``t_offset``, pointed past the whole range: ``t_start`` read no events at all."""
    h5py = pytest.importorskip("h5py")
    events = astw.synthetic.bars(64, 48, duration=100_000, t_start=10_000_000).events
    t = events["t"]
    path = tmp_path / "shifted.h5"
    with h5py.File(path, "w") as file:
        for name in "xytp":
            file.create_dataset(f"events/{name}", data=events[name])
        file.create_dataset("ms_to_idx", data=np.searchsorted(t - t[0], np.arange(101) * 1000).astype("u8"))
        file.attrs["width"], file.attrs["height"] = 64, 48
    for t_start in (10_050_000, 10_000_040, 9_999_999, 20_000_000):
        got = astw.read(path, t_start=t_start).events
        assert got.tobytes() == events[t >= t_start].tobytes(), t_start
    # An event out of order just before where the table points is found, as in a DAT file;
    # a clamped file is read from its start, so that its running maximum is the whole read's.
    late = tmp_path / "late.h5"
    with h5py.File(late, "w") as file:
        for name in "xyp":
            file.create_dataset(f"events/{name}", data=np.zeros(4, np.uint16))
        file.create_dataset("events/t", data=np.array([0, 1_200, 800, 1_300]))
        file.create_dataset("ms_to_idx", data=np.array([0, 3], np.uint64))
        file.attrs["width"], file.attrs["height"] = 64, 48
    with pytest.raises(ValueError, match="timestamp 800 of event 2 is below the previous 1200"):
        astw.read(late, t_start=1_000)
    assert astw.read(late, t_start=1_000, monotonic="clamp").events["t"].tolist() == [1_200, 1_200, 1_300]
    # A table of the file's own convention still seeks straight to its millisecond.
    dsec_file(tmp_path / "dsec.h5", events, 10_000_000, {})
    assert astw.read(tmp_path / "dsec.h5", width=64, height=48, t_start=10_050_000).events.tobytes() == (
        events[t >= 10_050_000].tobytes()
    )


PROPHESEE_CD = np.dtype(
    {
        "names": ["x", "y", "p", "t"],
        "formats": ["<u2", "<u2", "<i2", "<i8"],
        "offsets": [0, 2, 4, 8],
        "itemsize": 16,
    }
)


def prophesee_file(path: Path, events: np.ndarray, geometry: bytes | None, **dataset: Any) -> Path:
    """An HDF5 event file in the layout of Prophesee's ``metavision_file_to_hdf5`` (whose ECF
    compression needs Prophesee's plugin: these use HDF5's own filters, or none)."""
    h5py = pytest.importorskip("h5py")
    rows = np.zeros(len(events), PROPHESEE_CD)
    for name in "xytp":
        rows[name] = events[name]
    with h5py.File(path, "w") as file:
        if geometry is not None:
            file.attrs["geometry"] = geometry
        file.attrs["format"] = b"ECF"
        file.create_group("CD").create_dataset("events", data=rows, maxshape=(None,), **dataset)
        file.create_group("EXT_TRIGGER").create_dataset("events", shape=(0,), dtype="<i8")
    return path


def test_prophesee_hdf5_files_are_read_as_their_layout_says(tmp_path: Path) -> None:
    """Prophesee's own HDF5 layout: a compound ``CD/events`` and a ``geometry`` attribute. The
    events, time ranges (found by bisection) and chunks equal the source's."""
    events = astw.synthetic.bars(96, 64, duration=200_000, noise_rate=2.0, t_start=5_000_000).events
    t = events["t"]
    path = prophesee_file(tmp_path / "rec.hdf5", events, b"96x64", chunks=(1024,), compression="gzip")
    recording = astw.read(path)
    assert (recording.format, recording.width, recording.height) == ("hdf5", 96, 64)
    assert recording.events.tobytes() == events.tobytes()
    for t_start, t_end in [
        (5_050_000, 5_120_000),
        (4_000_000, 5_000_300),
        (int(t[777]), int(t[778])),
        (6 << 20, None),
    ]:
        ranged = astw.read(path, t_start=t_start, t_end=t_end).events
        keep = (t >= t_start) & (t < (t_end if t_end is not None else t[-1] + 1))
        assert ranged.tobytes() == events[keep].tobytes(), (t_start, t_end)
    chunks = list(astw.stream(path, chunk_events=3_001, t_start=5_010_000))
    assert max(len(c) for c in chunks) <= 3_001
    assert np.concatenate(chunks).tobytes() == events[t >= 5_010_000].tobytes()
    # Without its geometry the size is asked for, as for any file that does not say.
    bare = prophesee_file(tmp_path / "bare.hdf5", events, None)
    with pytest.raises(ValueError, match="the sensor size is not in the file"):
        astw.read(bare)
    assert astw.read(bare, width=96, height=64).events.tobytes() == events.tobytes()


def test_prophesee_hdf5_files_astw_cannot_read_say_why(tmp_path: Path) -> None:
    h5py = pytest.importorskip("h5py")
    events = astw.synthetic.bars(32, 24, duration=10_000).events
    for geometry in (b"96 by 64", b"96x"):
        with pytest.raises(ValueError, match="the geometry attribute must read WIDTHxHEIGHT"):
            astw.read(prophesee_file(tmp_path / "g.hdf5", events, geometry))
    flat = tmp_path / "flat.hdf5"
    with h5py.File(flat, "w") as file:
        file.create_dataset("CD/events", data=np.zeros(3, [("x", "<u2"), ("t", "<i8")]))
    with pytest.raises(ValueError, match="CD/events must be a 1-D dataset of fields x, y, p, t"):
        astw.read(flat)
    # ECF, as Prophesee writes it, where HDF5 has no plugin for it: the chunk is written as
    # it is stored, so that only the missing filter stands in the way.
    ecf = tmp_path / "ecf.hdf5"
    with h5py.File(ecf, "w") as file:
        file.attrs["geometry"] = b"32x24"
        cd = file.create_dataset(
            "CD/events",
            shape=(4,),
            chunks=(4,),
            dtype=PROPHESEE_CD,
            compression=0x8ECF,
            allow_unknown_filter=True,
        )
        cd.id.write_direct_chunk((0,), b"an ECF-compressed chunk", 0)
    if not h5py.h5z.filter_avail(0x8ECF):
        with pytest.raises(ValueError, match="compressed with Prophesee's ECF codec.*hdf5_ecf plugin"):
            astw.read(ecf)


def test_aedat4_through_aedat(tmp_path: Path) -> None:
    pytest.importorskip("aedat")
    dv = pytest.importorskip("dv_processing")
    source = astw.read(real_path("ncars_sample.dat"), width=120, height=100).events
    writer = dv.io.MonoCameraWriter(
        str(tmp_path / "n.aedat4"), dv.io.MonoCameraWriter.EventOnlyConfig("test", (120, 100))
    )
    store = dv.EventStore()
    for event in source:
        store.push_back(int(event["t"]), int(event["x"]), int(event["y"]), bool(event["p"]))
    writer.writeEvents(store)
    del writer
    recording = astw.read(tmp_path / "n.aedat4")
    assert (recording.format, recording.width, recording.height) == ("aedat4", 120, 100)
    assert recording.events.tobytes() == source.tobytes()


def test_stream_feeds_a_partitioner_with_flat_memory() -> None:
    events = astw.stream(real_path("sparklers_evt2.raw"), chunk_events=50_000)
    config = astw.Config(width=events.width, height=events.height, dt_max=20_000, t_ref=20_000)
    partitioner = astw.Partitioner(config)
    windows = []
    for chunk in events:
        windows += [w.t_end for w in partitioner.push(chunk)]
    windows += [w.t_end for w in partitioner.flush()]
    whole = [w.t_end for w in astw.partition(np.load(real_path("sparklers_evt2.npy")), config)]
    assert windows == whole
