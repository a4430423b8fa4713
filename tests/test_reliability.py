"""What astw promises (docs/reliability.md): refused input changes nothing, decoders never
panic, outputs appear whole or not at all, and no run hangs or loses data. Each test is a
reproducer of a fault found by attacking astw."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import resource
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import astw
from astw.synthetic import write_dat

ENV = {**os.environ, "PYTHONPATH": str(Path(astw.__file__).resolve().parents[1])}


def dat_file(path: Path, events: int, width: int = 304, height: int = 240, seed: int = 0) -> Path:
    """A Gen1-like DAT recording of ``events`` events, 1 µs to 20 µs apart."""
    rng = np.random.default_rng(seed)
    columns = np.zeros(events, astw.EVENT_DTYPE)
    columns["t"] = np.cumsum(rng.integers(1, 20, events))
    columns["x"], columns["y"] = rng.integers(0, width, events), rng.integers(0, height, events)
    columns["p"] = rng.integers(0, 2, events)
    return write_dat(path, columns, width, height)


def cli(*arguments: str, **options: Any) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "astw", *arguments]
    options = {"env": ENV, **options}
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **options)


def readable(path: Path) -> int:
    """Frames in an astw output, every dataset read back whole."""
    h5py = pytest.importorskip("h5py")
    pytest.importorskip("hdf5plugin")
    with h5py.File(path, "r") as out:
        assert out.attrs["complete"]
        for name in out:
            out[name][()]
        return len(out["t_end"])


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith((".partial", ".lock")))


# --- outputs --------------------------------------------------------------------------------


def test_two_runs_on_one_output_neither_corrupts(tmp_path: Path) -> None:
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    source = dat_file(tmp_path / "b.dat", 600_000)
    out = tmp_path / "one.h5"
    options = ("--kind", "stacked_histogram", "--quiet", "--dt-min", "500")
    first = cli("partition", str(source), "-o", str(out), *options)
    time.sleep(1.0)
    second = cli("partition", str(source), "-o", str(out), *options)
    results = [(run.wait(timeout=300), run.communicate()[1]) for run in (first, second)]
    assert all(code == 0 or "another astw run" in err for code, err in results), results
    assert any(code == 0 for code, _ in results)
    assert readable(out) > 10 and leftovers(tmp_path) == []


def test_same_stem_other_extension_keeps_both(tmp_path: Path) -> None:
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    dat_file(folder / "x.dat", 20_000)
    np.save(folder / "x.npy", astw.read(dat_file(tmp_path / "y.dat", 30_000, seed=1)).events)
    common = ("--quiet", "--width", "304", "--height", "240")
    run = cli("partition", str(folder), "-o", str(out), *common)
    assert run.wait(timeout=300) == 0, run.communicate()
    assert sorted(p.name for p in out.iterdir()) == ["x.dat.h5", "x.npy.h5"]
    h5py = pytest.importorskip("h5py")
    for name in ("x.dat", "x.npy"):
        assert readable(out / f"{name}.h5") > 0
        with h5py.File(out / f"{name}.h5") as written:
            assert written.attrs["source"] == str(folder / name)
    again = cli("partition", str(folder), "-o", str(out), *common)
    stdout, _ = again.communicate(timeout=300)
    assert "0 recordings partitioned" in stdout and "2 already complete" in stdout


def test_a_rerun_redoes_outputs_whose_settings_changed(tmp_path: Path) -> None:
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    for i in range(2):
        dat_file(folder / f"r{i}.dat", 20_000, seed=i)
    for kind, expected in (("count", "2 recordings"), ("count", "0 recordings"), ("voxel", "2 recordings")):
        run = cli("partition", str(folder), "-o", str(out), "--quiet", "--kind", kind)
        stdout, stderr = run.communicate(timeout=300)
        assert run.returncode == 0 and expected in stdout, (stdout, stderr)
    h5py = pytest.importorskip("h5py")
    with h5py.File(out / "r0.h5") as written:
        assert written.attrs["kind"] == "voxel"


def test_outputs_never_replace_inputs_or_foreign_files(tmp_path: Path) -> None:
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    recording = bad_hdf5(tmp_path, "same", lambda c, e, a: a.update(width=64, height=48))
    before = recording.read_bytes()
    run = cli("partition", str(recording), "-o", str(tmp_path / "." / "same.h5"))
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 2 and "it is the input" in stderr and recording.read_bytes() == before
    source = dat_file(tmp_path / "same.dat", 5_000)
    foreign = tmp_path / "notes.h5"
    foreign.write_bytes(b"my notes")
    run = cli("partition", str(source), "-o", str(foreign), "--quiet")
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 2 and "pass --overwrite" in stderr and foreign.read_bytes() == b"my notes"
    run = cli("partition", str(source), "-o", str(foreign), "--quiet", "--overwrite")
    assert run.wait(timeout=120) == 0 and readable(foreign) > 0
    run = cli("partition", str(source), "-o", str(tmp_path / "frames.npy"), "--quiet")
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 2 and "ending in .h5" in stderr


def file_size_limited(limit: int) -> Callable[[], None]:
    """A child's file size limit (``ulimit -f``): its writes past ``limit`` bytes fail with
    EFBIG, as they would on a full disk or quota (Python ignores SIGXFSZ)."""
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


@pytest.mark.parametrize("job", ["file", "folder", "preprocess", "render.gif", "render.mp4", "evaluate"])
def test_a_write_the_os_refuses_is_an_error_naming_the_output_that_leaves_nothing(
    tmp_path: Path, job: str
) -> None:
    """A write refused by the OS (a full disk, a quota, a file size limit) was, by output:
    for HDF5, a crash (SIGSEGV) as h5py freed the file it could not close, which in a folder
    run took the other recordings' worker down with it; for an MP4, a truncated video renamed
    into place and reported written (ffmpeg says so only on its stderr); elsewhere the OS's
    bare message. Now each is an error that names the output, no partial file or lock is left
    (nor where the lock itself cannot be written), and a rerun with room writes everything."""
    pytest.importorskip("tqdm")
    pytest.importorskip("hdf5plugin" if job in ("file", "folder", "preprocess") else "matplotlib")
    if job == "render.mp4":
        pytest.importorskip("imageio_ffmpeg")
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    out.mkdir()
    for i in range(2):
        dat_file(folder / f"r{i}.dat", 300_000, seed=i)
    recording = str(folder / "r0.dat")
    arguments = {
        "file": ["partition", recording, "-o", str(out / "r0.h5")],
        "folder": ["partition", str(folder), "-o", str(out)],
        "render.gif": ["render", recording, "-o", str(out / "r0.gif")],
        "render.mp4": ["render", recording, "-o", str(out / "r0.mp4")],
        "evaluate": ["evaluate", recording, "-o", str(out), "--no-synthetic"],
    }.get(job) or ["preprocess", str(astw.synthetic.detection_dataset(tmp_path / "gen1", "gen1")), str(out)]
    arguments += ["--dataset", "gen1", "--quiet"] if job == "preprocess" else ["--quiet"]
    for limit in (0, 16 << 10):  # 0: the lock's own few bytes are refused
        run = cli(*arguments, preexec_fn=file_size_limited(limit))
        _, stderr = run.communicate(timeout=300)
        assert run.returncode == 2 and "cannot write" in stderr, stderr
        assert "Traceback" not in stderr and "terminated abruptly" not in stderr, stderr
        left = [p for p in out.rglob("*") if p.is_file()]
        if job == "preprocess":  # a sequence's labels and times, each whole, are kept for the rerun
            left = [p for p in left if p.name.endswith((".partial", ".lock", ".h5"))]
        assert left == []
    refused = [line for line in stderr.splitlines() if "cannot write" in line]
    assert refused and all("no partial output is left" in line for line in refused), stderr
    if job == "folder":
        assert len(refused) == 2 and all(f"cannot write {out / f'r{i}.h5'}" in stderr for i in range(2))
    elif job.startswith("render"):
        assert f"cannot write {arguments[3]}" in stderr
    rerun = cli(*arguments)
    _, stderr = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, stderr
    if job in ("file", "folder"):
        written = list(out.rglob("*.h5"))
        assert len(written) == (2 if job == "folder" else 1) and all(readable(path) > 0 for path in written)
    if job.startswith("render"):
        imageio = pytest.importorskip("imageio.v3")
        assert sum(1 for _ in imageio.imiter(arguments[3])) > 5


@pytest.mark.parametrize("seed", range(40))
def test_the_file_h5py_writes_through_reads_back_what_was_written_after_a_refusal(
    tmp_path: Path, seed: int
) -> None:
    """The sink behind every HDF5 output: random writes, seeks and truncations, the OS
    refusing writes past a random size, read back as a byte array that took them all."""
    from astw._outputs import _Spilling

    rng = np.random.default_rng(seed)
    budget = int(rng.integers(0, 300_000))

    class Refusing:
        def __init__(self, file: Any) -> None:
            self.file = file

        def __getattr__(self, name: str) -> Any:
            return getattr(self.file, name)

        def write(self, data: Any) -> int:
            room = budget - self.file.tell()
            if room <= 0:
                raise OSError(28, os.strerror(28))
            return int(self.file.write(memoryview(data)[:room]))

    sink = _Spilling(tmp_path / "out.partial")
    sink.file = Refusing(sink.file)  # type: ignore[assignment]
    model, furthest = bytearray(), 0
    for _ in range(60):
        at = int(rng.integers(0, 250_000))
        if rng.random() < 0.1:
            sink.truncate(at)
            model[at:] = b""
            model.extend(bytes(at - len(model)))  # a file extended by truncation reads zeros
            continue
        data = rng.integers(0, 256, int(rng.integers(1, 20_000)), dtype=np.uint8).tobytes()
        sink.seek(at)
        assert sink.write(data) == len(data)
        model.extend(bytes(max(0, at - len(model))))
        model[at : at + len(data)] = data
        furthest = max(furthest, at + len(data))
        start = int(rng.integers(0, len(model)))
        sink.seek(start)
        assert sink.read(30_000) == bytes(model[start : start + 30_000])
    sink.seek(0, 2)
    assert sink.tell() == len(model)
    sink.seek(0)
    assert sink.read() == bytes(model) and (sink.refused is not None) == (budget < furthest)
    sink.close()


@pytest.mark.parametrize(
    ("command", "target", "stop"),
    [
        ("partition", "group", signal.SIGINT),
        ("partition", "main", signal.SIGINT),
        ("partition", "main", signal.SIGTERM),
        ("preprocess", "main", signal.SIGINT),
        ("preprocess", "main", signal.SIGTERM),
    ],
)
def test_ctrl_c_or_sigterm_stops_a_run_on_workers_at_once_and_the_rerun_resumes(
    tmp_path: Path, command: str, target: str, stop: signal.Signals
) -> None:
    """Ctrl-C, to the process group or to the main process alone, or SIGTERM (``kill``, a
    scheduler ending the job) stops a run on two workers within 2 s, with no worker and no
    partial file left, and the rerun does the rest. SIGTERM killed the main process alone:
    its workers went on writing partial files that nobody would rename, and they stayed; and
    preprocess's pool, on Ctrl-C, finished every sequence before it stopped."""
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    out = tmp_path / "out"
    if command == "partition":
        folder = tmp_path / "in"
        folder.mkdir()
        recordings = 16
        for i in range(recordings):
            dat_file(folder / f"r{i}.dat", 400_000, seed=i)
        arguments = [
            "partition",
            str(folder),
            "-o",
            str(out),
            "--kind",
            "stacked_histogram",
            "--dt-min",
            "300",
        ]
        pattern = "*.h5"
    else:
        recordings = 12
        root = astw.synthetic.detection_dataset(tmp_path / "gen1", "gen1", per_split=4, duration=3_000_000)
        arguments = ["preprocess", str(root), str(out), "--dataset", "gen1"]
        pattern = "event_representations.h5"
    arguments += ["--quiet", "--workers", "2"]
    run = cli(*arguments, start_new_session=True)
    # Interrupted once the run is under way (its first output is written), not after a fixed
    # time that a faster engine finishes within.
    started = time.monotonic()
    while not (out.is_dir() and any(out.rglob(pattern))) and time.monotonic() - started < 120:
        time.sleep(0.02)
    assert run.poll() is None, run.communicate()
    interrupted = time.monotonic()
    if target == "group":
        os.killpg(run.pid, stop)
    else:
        run.send_signal(stop)
    code = run.wait(timeout=30)
    stopped = time.monotonic() - interrupted
    assert code == 128 + stop, run.communicate()
    assert stopped < 2.0, stopped
    time.sleep(0.2)
    with pytest.raises(ProcessLookupError):  # no worker left behind in the run's group
        os.killpg(run.pid, 0)
    assert [p.name for p in out.rglob("*") if p.name.endswith((".lock",)) or ".partial" in p.name] == []
    done = len(list(out.rglob(pattern)))
    assert done < recordings
    rerun = cli(*arguments)
    stdout, stderr = rerun.communicate(timeout=600)
    assert rerun.returncode == 0, stderr
    assert (
        f"{recordings - done} {'recordings partitioned' if command == 'partition' else 'sequences written'}"
        in stdout
    )
    assert f"{done} already complete" in stdout
    if command == "partition":
        assert all(readable(out / f"r{i}.h5") > 0 for i in range(recordings))


def live_in_group(group: int) -> list[int]:
    """The processes of the process group ``group`` that are still running (not zombies, which
    whoever adopted a dead parent's children may be slow to reap)."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == group and fields[0] != "Z":
            found.append(int(entry.name))
    return found


def busy_folder(tmp_path: Path, recordings: int) -> tuple[Path, list[str]]:
    """``recordings`` DAT recordings of 400,000 events in ``tmp_path / "in"``: the output
    folder and the arguments of a two-worker partition of them, long enough to catch part-way."""
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    for i in range(recordings):
        dat_file(folder / f"r{i}.dat", 400_000, seed=i)
    arguments = ["partition", str(folder), "-o", str(out), "--kind", "stacked_histogram"]
    return out, arguments + ["--dt-min", "300", "--quiet", "--workers", "2"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds the processes in /proc")
def test_workers_stop_when_the_main_process_is_killed_outright_and_a_rerun_cleans_up(tmp_path: Path) -> None:
    """SIGKILL (or the OOM killer) gives the main process no chance to stop its workers: they
    went on alone, a whole recording each, writing files that nobody would rename. They now
    stop with it, and the rerun takes over the dead run's locks, removes its temporary files
    and does the rest."""
    recordings = 16
    out, arguments = busy_folder(tmp_path, recordings)
    run = cli(*arguments, start_new_session=True)
    started = time.monotonic()
    while not (out.is_dir() and any(out.glob("*.h5"))) and time.monotonic() - started < 120:
        time.sleep(0.02)
    assert run.poll() is None, run.communicate()
    assert len(live_in_group(run.pid)) == 3  # the main process and its two workers
    run.kill()
    assert run.wait(timeout=30) == -signal.SIGKILL
    killed = time.monotonic()
    while live_in_group(run.pid) and time.monotonic() - killed < 2.0:
        time.sleep(0.02)
    assert live_in_group(run.pid) == []
    left = [p.name for p in out.iterdir() if p.name.endswith(".lock") or ".partial" in p.name]
    assert left, "the killed run left its locks, as nothing could remove them"
    done = len(list(out.glob("*.h5")))
    rerun = cli(*arguments)
    stdout, stderr = rerun.communicate(timeout=600)
    assert rerun.returncode == 0, stderr
    assert f"{recordings - done} recordings partitioned" in stdout and f"{done} already complete" in stdout
    assert [p.name for p in out.iterdir() if not p.name.endswith(".h5")] == []
    assert all(readable(out / f"r{i}.h5") > 0 for i in range(recordings))


BUSY_POOL = """
import multiprocessing, pathlib, sys, time
def busy(name):
    pathlib.Path(name).touch()
    while True:
        time.sleep(0.01)
if __name__ == "__main__":
    multiprocessing.set_start_method(sys.argv[1])
    from astw._workers import pool
    with pool(workers=2, jobs=2) as executor:
        print(*executor.map(abs, [-1, 2]), flush=True)
        list(executor.map(busy, [sys.argv[2] + "/0", sys.argv[2] + "/1"]))
"""


@pytest.mark.parametrize("method", ["fork", "spawn", "forkserver"])
def test_pool_workers_stop_with_the_main_process_under_any_start_method(tmp_path: Path, method: str) -> None:
    """A worker stops when the main process is killed outright, however it was started: a
    fork server's workers are the server's children, not the main process's (the start method
    on Linux from Python 3.14)."""
    if method not in multiprocessing.get_all_start_methods():
        pytest.skip(f"no {method} start method here")
    script = tmp_path / "busy.py"
    script.write_text(BUSY_POOL)
    command = [sys.executable, str(script), method, str(tmp_path)]
    run = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, start_new_session=True, env=ENV)
    try:
        assert run.stdout is not None and run.stdout.readline().split() == ["1", "2"]
        started = time.monotonic()
        while not all((tmp_path / name).exists() for name in "01") and time.monotonic() - started < 60:
            time.sleep(0.02)
        assert len(live_in_group(run.pid)) >= 3  # the main process and two busy workers
        run.kill()
        run.wait(timeout=30)
        killed = time.monotonic()
        while live_in_group(run.pid) and time.monotonic() - killed < 2.0:
            time.sleep(0.02)
        assert live_in_group(run.pid) == []
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(run.pid, signal.SIGKILL)


def dies_on_bad(job: str) -> str:
    """A pool job that kills its own worker on ``"bad"`` and raises on ``"wrong"``."""
    if job == "bad":
        os.kill(os.getpid(), signal.SIGKILL)
    if job == "wrong":
        raise ValueError("wrong job")
    time.sleep(0.05)
    return job.upper()


def test_a_worker_that_dies_costs_its_pool_only_a_rerun_of_the_jobs_it_lost() -> None:
    """A worker's death breaks its pool, and every job the pool had not finished failed with
    it ("A process in the process pool was terminated abruptly"); those run again, and the job
    that kills its worker is found, run alone, and reported as such."""
    from astw._workers import WorkerKilled, each

    jobs = ["a", "bad", "b", "wrong", "c", "d", "e"]
    outcomes = dict(each(dies_on_bad, jobs, workers=2, reported=(ValueError,)))
    assert sorted(outcomes) == sorted(jobs)
    assert {job: outcomes[job] for job in "abcde"} == {job: job.upper() for job in "abcde"}
    assert isinstance(outcomes["wrong"], ValueError) and str(outcomes["wrong"]) == "wrong job"
    assert isinstance(outcomes["bad"], WorkerKilled) and "fewer --workers" in str(outcomes["bad"])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds the workers in /proc")
def test_a_folder_run_whose_worker_is_killed_still_partitions_every_recording(tmp_path: Path) -> None:
    """The OOM killer picks a worker (the largest process): every recording not finished by
    then failed, the killed one's and its peer's partial files stayed. Now the lost ones run
    again and the run completes, with nothing partial left."""
    recordings = 8
    out, arguments = busy_folder(tmp_path, recordings)
    run = cli(*arguments)
    started = time.monotonic()
    while not (out.is_dir() and any(out.glob(".*.partial"))) and time.monotonic() - started < 120:
        time.sleep(0.01)
    workers = [int(pid) for pid in Path(f"/proc/{run.pid}/task/{run.pid}/children").read_text().split()]
    os.kill(workers[0], signal.SIGKILL)
    stdout, stderr = run.communicate(timeout=600)
    assert run.returncode == 0 and f"{recordings} recordings partitioned" in stdout, stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(f"r{i}.h5" for i in range(recordings))
    assert all(readable(out / f"r{i}.h5") > 0 for i in range(recordings))


def test_a_dead_runs_lock_is_taken_over_with_its_temporary_files_only(tmp_path: Path) -> None:
    """Taking over the lock of a run that is gone removes the temporary files that run wrote
    for that output, and no file of another output whose name merely begins the same."""
    from astw._outputs import locked, temporary

    target = tmp_path / "a.h5"
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
    (tmp_path / "a.h5.lock").write_bytes(gone.stdout.strip())
    theirs = [temporary(target), temporary(target, suffix=".tmp")]
    others = [temporary(tmp_path / "a.h5.x.h5"), tmp_path / ".a.h5.notes.partial"]
    for path in theirs + others:
        path.write_bytes(b"partial")
    with locked(target):
        assert (tmp_path / "a.h5.lock").read_text() == str(os.getpid())
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted([p.name for p in others] + ["a.h5.lock"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in others)
    (tmp_path / "a.h5.lock").write_text(str(os.getpid()))
    with pytest.raises(ValueError, match=rf"another astw run \(pid {os.getpid()}\) is writing .*a\.h5; wait"):
        with locked(target):
            pass


def test_long_names_get_lock_and_temporary_names_that_fit_too_long_ones_are_refused(tmp_path: Path) -> None:
    """A recording's name of 248 bytes: its output's lock and temporary names would pass the
    255 bytes a file name may have (the whole folder run failed with the OS's "File name too
    long", no recording written); they are now cut, and told apart by a digest. An output name
    over 255 bytes is refused first, with advice, by every command."""
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    from astw._outputs import locked, temporary

    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    long = "r" * 248
    dat_file(folder / f"{long}.dat", 20_000)
    dat_file(folder / f"{long[:-1]}s.dat", 20_000, seed=1)
    dat_file(folder / "short.dat", 20_000, seed=2)
    arguments = ["partition", str(folder), "-o", str(out), "--quiet"]
    for summary in ["3 recordings partitioned", "0 recordings partitioned"]:
        stdout, stderr = (run := cli(*arguments)).communicate(timeout=300)
        assert run.returncode == 0 and summary in stdout, stderr
    assert sorted(p.name for p in out.iterdir()) == sorted([f"{long}.h5", f"{long[:-1]}s.h5", "short.h5"])
    for name in [f"{long}.h5", f"{long[:-1]}s.h5"]:
        assert readable(out / name) > 0
        target = out / name
        with locked(target):
            names = [p.name for p in out.iterdir() if p.name.endswith(".lock")]
            assert len(names) == 1 and len(names[0]) <= 255 and names[0].startswith("r" * 150)
        assert len(temporary(target, suffix=".mp4").name) <= 255
    assert temporary(out / f"{long}.h5").name[:170] == temporary(out / f"{long[:-1]}s.h5").name[:170]
    assert temporary(out / f"{long}.h5", "0" * 32) != temporary(out / f"{long[:-1]}s.h5", "0" * 32)
    too_long = "y" * 256
    recording = str(folder / "short.dat")
    for command in [
        ["partition", recording, "-o", str(tmp_path / f"{too_long}.h5")],
        ["partition", str(folder), "-o", str(tmp_path / too_long)],
        ["render", recording, "-o", str(tmp_path / f"{too_long}.gif")],
        ["render", recording, "-o", str(tmp_path / too_long) + "/"],
        ["evaluate", recording, "-o", str(tmp_path / too_long), "--no-synthetic"],
    ]:
        stdout, stderr = (run := cli(*command, "--quiet")).communicate(timeout=300)
        assert run.returncode == 2 and "a file name may have; give a shorter one" in stderr, stderr
        assert "Traceback" not in stderr and stderr.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "out"]


def test_file_names_that_are_not_utf8_are_partitioned_evaluated_and_shown(tmp_path: Path) -> None:
    """A recording named in Latin-1 (``caf\\xe9.dat``, bytes that are not UTF-8) failed the
    folder run's output (its HDF5 ``source`` attribute), the evaluation report and, where
    standard output is strict UTF-8, ``astw info``: all three now show the name escaped."""
    h5py = pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    try:
        latin = dat_file(folder / os.fsdecode(b"caf\xe9.dat"), 20_000)
    except (OSError, UnicodeEncodeError):
        pytest.skip("this file system takes UTF-8 names only")
    dat_file(folder / "ok.dat", 20_000, seed=1)
    strict = {**ENV, "PYTHONIOENCODING": "utf-8:strict"}
    run = cli("partition", str(folder), "-o", str(out), "--quiet", env=strict)
    stdout, stderr = run.communicate(timeout=300)
    assert run.returncode == 0 and "2 recordings partitioned" in stdout, stderr
    with h5py.File(out / os.fsdecode(b"caf\xe9.h5")) as written:
        assert written.attrs["source"] == str(folder / "caf\\xe9.dat")
    report = tmp_path / "report"
    command = ["evaluate", str(latin), "-o", str(report), "--no-synthetic", "--quiet"]
    stdout, stderr = (run := cli(*command, env=strict)).communicate(timeout=300)
    assert run.returncode == 0, stderr
    assert "## caf\\xe9.dat" in (report / "report.md").read_text()
    stdout, stderr = (run := cli("info", str(latin), env=strict)).communicate(timeout=60)
    assert run.returncode == 0 and "caf\\udce9.dat" in stdout and "20,000 events" in stdout, stderr


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes are POSIX's")
def test_an_output_that_is_a_pipe_is_refused_not_waited_on(tmp_path: Path) -> None:
    """An existing output that is a named pipe hung ``partition`` (opened to see whether astw
    wrote it, it waited for a writer for ever); it is now refused, as a folder is."""
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    out.mkdir()
    recording = dat_file(folder / "r.dat", 1_000)
    os.mkfifo(out / "r.h5")
    (out / "s.h5").mkdir()
    dat_file(folder / "s.dat", 1_000)
    for arguments, refused in [
        ([str(recording), "-o", str(out / "r.h5")], "r.h5: it is a pipe, a device or a socket, not a file"),
        ([str(folder), "-o", str(out)], "r.h5: it is a pipe, a device or a socket, not a file"),
    ]:
        stdout, stderr = (run := cli("partition", *arguments, "--quiet")).communicate(timeout=60)
        assert run.returncode == 2 and refused in stderr and "give another output name" in stderr, stderr
    (out / "r.h5").unlink()
    stdout, stderr = (run := cli("partition", str(folder), "-o", str(out), "--quiet")).communicate(timeout=60)
    assert run.returncode == 2 and "s.h5: it is a folder, not a file" in stderr, stderr


def test_a_reader_that_stops_early_ends_the_command_quietly(tmp_path: Path) -> None:
    """``astw info FILE | head`` where head has gone: exit 141 (SIGPIPE's), nothing on
    standard error; it was reported as an error, "[Errno 32] Broken pipe", exit 2."""
    recording = dat_file(tmp_path / "r.dat", 1_000)
    read, write = os.pipe()
    os.close(read)
    try:
        run = subprocess.run(
            [sys.executable, "-m", "astw", "info", str(recording)],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
            timeout=60,
        )
    finally:
        os.close(write)
    assert (run.returncode, run.stderr) == (141, "")


class Stop(Exception):
    """What the tests' SIGINT handler raises: a KeyboardInterrupt would stop pytest itself."""


def stopped_inside_the_engine(
    call: Callable[[], object],
    caller: str,
    handler_calls: Callable[[], object] = lambda: None,
    expected: type[BaseException] = Stop,
    match: str | None = None,
    where: str = "astw",
) -> None:
    """Runs ``call()`` on the main thread, sends SIGINT once the main thread has stayed inside
    an engine call for 20 ms (its innermost frame ``caller`` of a file whose path holds
    ``where``, astw's by default, which calls nothing else that long), not after a fixed time
    a faster engine finishes within, and checks that the handler's exception (``Stop``, or
    what ``handler_calls`` raises first) came out of the call."""
    main, done = threading.main_thread().ident, threading.Event()

    def inside() -> bool:
        frame = sys._current_frames().get(main or 0)
        return frame is not None and frame.f_code.co_name == caller and where in frame.f_code.co_filename

    def interrupt() -> None:
        while not done.is_set():
            if inside():
                time.sleep(0.02)
                if inside():
                    os.kill(os.getpid(), signal.SIGINT)
                    return
            time.sleep(0.002)

    def handler(signum: int, frame: Any) -> None:
        if not done.is_set():
            handler_calls()
            raise Stop

    previous = signal.signal(signal.SIGINT, handler)
    helper = threading.Thread(target=interrupt)
    helper.start()
    try:
        with pytest.raises(expected, match=match):
            call()
    finally:
        done.set()
        helper.join()
        signal.signal(signal.SIGINT, previous)


def test_a_far_off_timestamp_after_the_label_times_costs_nothing(tmp_path: Path) -> None:
    """One event stamped 2^62 µs (a corrupt timestamp) after a recording: frames at label
    times ticked through the windows of 146,000 years and never returned, in ``frames``, in a
    ``FrameStream`` with ``at`` and in ``astw partition --at``. Past the last requested time no
    window answers any, so the clock stops there; the frames are the clean recording's."""
    code = """
import numpy as np, astw, sys
config = astw.Config(width=64, height=48)
clean = astw.synthetic.bars(64, 48, duration=100_000).events
far = np.concatenate([clean, np.array([(1, 1, 2**62, 1)], astw.EVENT_DTYPE)])
labels = np.array([20_000, 50_000, 95_000])
for threads in (1, 2):
    for events in (far, clean):
        t_end, frames = astw.frames(events, config, "count", at=labels, threads=threads)
        print(t_end.tolist(), int(frames.sum()))
stream = astw.FrameStream(config, "count", at=labels)
first, last = stream.push(far), stream.flush()
print(first[0].tolist() + last[0].tolist(), int(first[1].sum() + last[1].sum()), stream.pushed)
batched = astw.FrameStream(config, "count", at=labels)
print(sum(len(t) for t, _ in batched.batches(far)), batched.pushed)
np.save(sys.argv[1] + "/far.npy", far)
np.save(sys.argv[1] + "/labels.npy", labels)
"""
    made = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, timeout=120, env=ENV
    )
    assert made.returncode == 0, made.stderr[-3000:]
    lines = made.stdout.splitlines()
    assert lines[0] == lines[1] == lines[2] == lines[3], lines  # far == clean, on 1 and 2 threads
    t_end, total = lines[0].rsplit(" ", 1)
    assert lines[4] == f"{t_end} {total} {len(astw.synthetic.bars(64, 48, duration=100_000).events) + 1}"
    assert lines[5].split()[0] == "3"
    command = [sys.executable, "-m", "astw.cli", "partition", str(tmp_path / "far.npy"), "--width", "64"]
    command += [
        "--height",
        "48",
        "--at",
        str(tmp_path / "labels.npy"),
        "-o",
        str(tmp_path / "far.h5"),
        "--quiet",
    ]
    cli = subprocess.run(command, capture_output=True, text=True, timeout=120, env=ENV)
    assert cli.returncode == 0 and "3 frames of count written" in cli.stdout, cli.stderr[-3000:]


BUSY = astw.Config(width=1280, height=720)


@pytest.fixture(scope="module")
def busy() -> np.ndarray:
    """20 million events on a 1280 x 720 sensor over one second: seconds of work in one call."""
    rng, n = np.random.default_rng(7), 20_000_000
    events = np.zeros(n, astw.EVENT_DTYPE)
    events["x"], events["y"] = rng.integers(0, 1280, n), rng.integers(0, 720, n)
    events["t"], events["p"] = np.arange(n) // 20, rng.integers(0, 2, n)
    return events


@pytest.mark.parametrize("threads", [1, 2])
def test_ctrl_c_stops_a_long_push_and_the_stopped_stream_refuses_to_go_on(
    busy: np.ndarray, threads: int
) -> None:
    """The engine works with the GIL released, where Python's handler for Ctrl-C cannot run:
    it runs between the engine's steps, and its exception ends the call. The windows that call
    had completed were never returned, so the stream refuses to go on."""
    partitioner = astw.Partitioner(BUSY, threads=threads)
    stopped_inside_the_engine(lambda: partitioner.push(busy), "push")
    later: list[Callable[[], object]] = [
        lambda: partitioner.push(busy[:0]),
        lambda: partitioner.advance(10**7),
        partitioner.flush,
    ]
    for call in later:
        with pytest.raises(RuntimeError, match="interrupted part-way through a call"):
            call()
    stream = astw.FrameStream(BUSY, "count", dtype="uint8", ring=2, threads=threads)
    stopped_inside_the_engine(lambda: stream.push(busy), "push")
    with pytest.raises(RuntimeError, match="start another stream with a new Partitioner or FrameStream"):
        stream.flush()


def test_a_signal_handler_that_calls_the_stream_it_interrupted_is_refused_not_left_waiting(
    busy: np.ndarray,
) -> None:
    """A handler runs inside the call it interrupts, which holds the stream's lock: calling the
    same stream there would wait for its own thread forever. It is refused, the refusal ends
    the interrupted call, and other objects stay usable from the handler."""
    reentered = "called from a signal handler while one of its own calls was running"
    partitioner, other = astw.Partitioner(BUSY), astw.Partitioner(BUSY)

    def flush_both() -> None:
        assert other.pushed == 0 and other.flush() == []  # another object: free
        partitioner.flush()

    stopped_inside_the_engine(lambda: partitioner.push(busy), "push", flush_both, RuntimeError, reentered)
    with pytest.raises(RuntimeError, match="interrupted part-way through a call"):
        partitioner.flush()
    stream = astw.FrameStream(BUSY, "count", dtype="uint8")
    stopped_inside_the_engine(
        lambda: stream.push(busy), "push", lambda: stream.pushed, RuntimeError, reentered
    )
    assert astw.FrameStream(BUSY, "count").pushed == 0


def in_a_fork(job: Callable[[], object], timeout: float = 120) -> object:
    """``job()`` in a forked child (as a DataLoader worker runs on Linux); its result, or a
    failure if it had not answered within ``timeout`` seconds."""
    context = multiprocessing.get_context("fork")
    reader, writer = context.Pipe(duplex=False)
    child = context.Process(target=lambda: writer.send(job()))
    child.start()
    answered = reader.poll(timeout)
    if not answered:
        child.kill()
    child.join()
    assert answered, "the forked child never answered: it waited on threads it does not have"
    return reader.recv()


def test_a_forked_child_does_not_wait_on_its_parents_threads(busy: np.ndarray) -> None:
    """A fork's child has only the thread that forked. Pools the parent started (shared by
    every partitioner of one thread count) were reused there, and a stream on two threads in
    the child waited forever; a stream started before the fork goes on, on the calling thread."""
    events = busy[:600_000]
    expected = [w.indices for w in astw.partition(events, BUSY, threads=1)]
    half = len(events) // 2
    before = astw.Partitioner(BUSY, threads=2)  # the parent's pool is started and live
    head = before.push(events[:half])

    def in_the_child() -> list[list[int]]:
        new = astw.Partitioner(BUSY, threads=2)
        fresh = new.push(events) + new.flush()
        inherited = head + before.push(events[half:]) + before.flush()
        _, frames = astw.frames(events, BUSY, "count", dtype="uint8", threads=2)
        return [[len(w) for w in fresh], [len(w) for w in inherited], [int(frames.sum())]]

    answer = in_a_fork(in_the_child)
    assert isinstance(answer, list)
    fresh, inherited, (total,) = answer
    assert fresh == inherited == [len(indices) for indices in expected]
    _, frames = astw.frames(events, BUSY, "count", dtype="uint8", threads=1)
    assert total == int(frames.sum())
    later = before.push(events[half:]) + before.flush()  # the parent's stream is untouched
    assert [len(w) for w in head + later] == [len(indices) for indices in expected]


def test_ctrl_c_stops_a_long_batch_and_the_stopped_stream_refuses_to_go_on(busy: np.ndarray) -> None:
    """2 s windows over a second of events: the chunk's one batch iteration completes no frame
    and takes all of it in one step of the iterator. That step heard no Ctrl-C: the handler
    ran once it was over, and the stream went on as if nothing had happened."""
    stream = astw.FrameStream(astw.Config.fixed(1280, 720, 2_000_000), "count", dtype="uint8")
    batches = stream.batches(busy)

    def drain() -> list[Any]:
        return list(batches)  # the innermost Python frame while the engine works

    stopped_inside_the_engine(drain, "drain", where=Path(__file__).name)
    with pytest.raises(RuntimeError, match="start another stream with a new Partitioner or FrameStream"):
        stream.flush()


@pytest.mark.parametrize("threads", [1, 2])
def test_ctrl_c_stops_the_frames_of_a_whole_recording(busy: np.ndarray, threads: int) -> None:
    """On one thread the frames render as the clock runs; on two the recording is grouped by
    patch beside the clock and the frames render on a pool while the caller waits: each part
    stops when asked, and the next call runs whole."""
    stopped_inside_the_engine(
        lambda: astw.frames(busy, BUSY, "count", dtype="uint8", threads=threads), "frames"
    )
    head = busy[:200_000]
    expected = astw.frames(head, BUSY, "count", dtype="uint8", threads=1)
    t_end, frames = astw.frames(head, BUSY, "count", dtype="uint8", threads=threads)
    assert np.array_equal(t_end, expected[0]) and np.array_equal(frames, expected[1])


# --- decoders and readers ---------------------------------------------------------------------


def mutations(data: bytes, count: int, seed: int) -> list[bytes]:
    """Seeded truncations and byte flips of ``data``."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        mutated = bytearray(data[: int(rng.integers(1, len(data) + 1))])
        for _ in range(int(rng.integers(1, 6))):
            mutated[int(rng.integers(0, len(mutated)))] = int(rng.integers(0, 256))
        out.append(bytes(mutated))
    return out


def refused_or_read(path: Path, **options: Any) -> str:
    """Reads ``path``; only ValueError or OSError naming the path may come out."""
    try:
        astw.read(path, **options)
        return "read"
    except (ValueError, OSError) as error:
        assert str(path) in str(error), error
        return "refused"


def aedat4_bytes(tmp_path: Path) -> bytes:
    pytest.importorskip("aedat")
    dv = pytest.importorskip("dv_processing")
    path = tmp_path / "source.aedat4"
    writer = dv.io.MonoCameraWriter(str(path), dv.io.MonoCameraWriter.EventOnlyConfig("test", (64, 48)))
    store = dv.EventStore()
    for i in range(20_000):  # two packets
        store.push_back(1_000 + i * 7, i % 64, (i // 64) % 48, bool(i % 2))
    writer.writeEvents(store)
    del writer
    return path.read_bytes()


def hdf5_bytes(tmp_path: Path) -> bytes:
    h5py = pytest.importorskip("h5py")
    path = tmp_path / "source.h5"
    with h5py.File(path, "w") as file:
        for name, values in (
            ("x", np.arange(500) % 64),
            ("y", np.arange(500) % 48),
            ("p", np.arange(500) % 2),
        ):
            file.create_dataset(f"events/{name}", data=values.astype("u2"))
        file.create_dataset("events/t", data=np.arange(500, dtype="u4") * 3)
        file.create_dataset("t_offset", data=np.int64(10))
        file.create_dataset(
            "ms_to_idx", data=np.searchsorted(np.arange(500) * 3, np.arange(3) * 1000).astype("u8")
        )
    return path.read_bytes()


def prophesee_hdf5_bytes(tmp_path: Path) -> bytes:
    h5py = pytest.importorskip("h5py")
    rows = np.zeros(500, [("x", "<u2"), ("y", "<u2"), ("p", "<i2"), ("t", "<i8")])
    rows["x"], rows["y"], rows["p"], rows["t"] = (
        np.arange(500) % 64,
        np.arange(500) % 48,
        1,
        np.arange(500) * 3,
    )
    path = tmp_path / "source.hdf5"
    with h5py.File(path, "w") as file:
        file.attrs["geometry"] = b"64x48"
        file.create_dataset("CD/events", data=rows, chunks=(64,), compression="gzip")
    return path.read_bytes()


def npy_bytes(tmp_path: Path) -> bytes:
    events = np.zeros(400, dtype=astw.EVENT_DTYPE)
    events["x"], events["y"], events["t"], events["p"] = np.arange(400) % 64, 3, np.arange(400) * 5, 1
    np.save(tmp_path / "source.npy", events)
    return (tmp_path / "source.npy").read_bytes()


@pytest.mark.parametrize(
    ("suffix", "make"),
    [(".aedat4", aedat4_bytes), (".h5", hdf5_bytes), (".hdf5", prophesee_hdf5_bytes), (".npy", npy_bytes)],
)
def test_mutated_files_of_every_python_backend_raise_only_value_or_os_errors(
    tmp_path: Path, suffix: str, make: Any
) -> None:
    """Seeded mutations (a corrupt AEDAT4 byte used to raise pyo3's PanicException, a
    BaseException that escapes ``except Exception``)."""
    data = make(tmp_path)
    outcomes = {"read": 0, "refused": 0}
    for trial, mutated in enumerate(mutations(data, 150, seed=len(suffix))):
        path = tmp_path / f"m{trial}{suffix}"
        path.write_bytes(mutated)
        outcomes[refused_or_read(path, width=64, height=48, t_start=None if trial % 2 else 5)] += 1
    assert outcomes["refused"] > 10, outcomes


def test_corrupt_aedat4_is_a_value_error_naming_the_file(tmp_path: Path) -> None:
    data = bytearray(aedat4_bytes(tmp_path))
    data[14] = 0x08  # the mutation that panicked inside the aedat decoder
    path = tmp_path / "corrupt.aedat4"
    path.write_bytes(bytes(data))
    assert refused_or_read(path) in ("read", "refused")
    clean = aedat4_bytes(tmp_path)
    second = 18 + int.from_bytes(clean[14:18], "little")
    second += 8 + int.from_bytes(clean[second + 4 : second + 8], "little")
    path.write_bytes(clean[: second + 100])  # cut inside the second packet
    with pytest.raises(ValueError, match=rf"{path}: corrupt AEDAT4 data at byte {second} "):
        astw.read(path)


def bad_hdf5(tmp_path: Path, name: str, change: Any) -> Path:
    h5py = pytest.importorskip("h5py")
    path = tmp_path / f"{name}.h5"
    columns: dict[str, Any] = {
        "x": np.arange(50, dtype="u2") % 64,
        "y": np.zeros(50, "u2"),
        "t": np.arange(50, dtype="i8") * 10,
        "p": np.ones(50, "u1"),
    }
    extra: dict[str, Any] = {"t_offset": np.int64(0), "ms_to_idx": np.array([0], "u8")}
    attrs: dict[str, Any] = {}
    change(columns, extra, attrs)
    with h5py.File(path, "w") as file:
        for key, values in columns.items():
            file.create_dataset(f"events/{key}", data=values)
        for key, values in extra.items():
            file.create_dataset(key, data=values)
        file.attrs.update(attrs)
    return path


HDF5_FAULTS: dict[str, tuple[Any, str]] = {
    "float t": (lambda c, e, a: c.update(t=c["t"] / 1e6), "t must be a 1-D integer column"),
    "float x with NaN": (lambda c, e, a: c.update(x=np.full(50, np.nan)), "x must be a 1-D integer column"),
    "string t": (lambda c, e, a: c.update(t=c["t"].astype("S8")), "t must be a 1-D integer column"),
    "bool y": (lambda c, e, a: c.update(y=c["y"] > 3), "y must be a 1-D integer column, got bool"),
    "negative ms_to_idx": (
        lambda c, e, a: e.update(ms_to_idx=np.array([-3, 5], "i8")),
        "ms_to_idx points at",
    ),
    "t_offset near 2^63": (
        lambda c, e, a: e.update(t_offset=np.int64(2**63 - 5)),
        "t_offset must be an integer",
    ),
    "huge width attribute": (lambda c, e, a: a.update(width=100_000, height=48), "outside 1..65535"),
    "t longer than x": (lambda c, e, a: c.update(t=np.arange(60, dtype="i8")), "of one length"),
    "2-D t": (lambda c, e, a: c.update(t=np.zeros((50, 2), "i8")), "of one length"),
}


@pytest.mark.parametrize(("change", "message"), HDF5_FAULTS.values(), ids=HDF5_FAULTS.keys())
def test_hdf5_files_with_wrong_data_are_refused_naming_the_file(
    tmp_path: Path, change: Any, message: str
) -> None:
    path = bad_hdf5(tmp_path, "bad", change)
    with pytest.raises(ValueError, match=message) as refused:
        astw.read(path, width=64, height=48, t_start=0)
    assert str(path) in str(refused.value)


def test_empty_ms_to_idx_zero_length_and_npy_without_polarity(tmp_path: Path) -> None:
    path = bad_hdf5(tmp_path, "empty_table", lambda c, e, a: e.update(ms_to_idx=np.zeros(0, "u8")))
    assert len(astw.read(path, width=64, height=48, t_start=100)) == 40
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match=rf"{empty}: not a readable HDF5 file"):
        astw.read(empty, width=64, height=48)
    events = np.zeros(3, dtype=[("x", "<u2"), ("y", "<u2"), ("t", "<i8")])
    np.save(tmp_path / "nop.npy", events)
    with pytest.raises(ValueError, match="no polarity field p"):
        astw.read(tmp_path / "nop.npy", width=64, height=48)


def test_npy_files_that_are_not_arrays_are_never_unpickled(tmp_path: Path) -> None:
    """NumPy takes a file without its header for a pickle, and its error advises unpickling
    it: an event file, a dataset's labels and the CLI's label times all say what the file is
    instead, and none is unpickled."""
    objects = tmp_path / "objects.npy"
    np.save(objects, np.array([{"t": 1}], dtype=object), allow_pickle=True)
    garbage = tmp_path / "garbage.npy"
    garbage.write_bytes(b"not a numpy file at all")
    for path, reason in ((objects, "it holds Python objects"), (garbage, "it has no NumPy header")):
        advice = rf"{path}: not a readable .npy array of events \({reason}, and astw never unpickles files\)"
        with pytest.raises(ValueError, match=advice):
            astw.read(path, width=64, height=48)
    root = astw.synthetic.detection_dataset(tmp_path / "dataset", "gen1", duration=200_000)
    labels = root / "train" / "train_0_bbox.npy"
    labels.write_bytes(objects.read_bytes())
    report = astw.preprocess(root, tmp_path / "out", dataset="gen1", representation="fixed")
    assert [
        f"{labels}: not a readable .npy array of labels (it holds Python objects" in failure
        for failure in report.failures
    ] == [True]
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "astw",
            "partition",
            str(labels.with_name("train_0_td.dat")),
            "-o",
            str(tmp_path / "o.h5"),
            "--at",
            str(garbage),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "it has no NumPy header, and astw never unpickles" in result.stderr


def test_header_faults_are_named(tmp_path: Path) -> None:
    long_line = tmp_path / "long.raw"
    long_line.write_bytes(b"% evt 3.0\n% " + b"a" * (2 << 20))
    with pytest.raises(ValueError, match="header line without an end in the first 1048576 bytes"):
        astw.read(long_line, width=64, height=48)
    wide = tmp_path / "wide.dat"
    wide.write_bytes(b"% Width 99999999999\n% Height 48\n\x00\x08")
    with pytest.raises(ValueError, match="the header's width 99999999999 is outside 1..65535"):
        astw.read(wide)


# --- the engine ---------------------------------------------------------------------------------


@pytest.mark.parametrize("span", [2**63 - 1, 2**62, 2**61 + 1])
def test_windows_that_could_overflow_a_tick_are_refused(span: int) -> None:
    with pytest.raises(ValueError, match=r"^dt_min must be <= 2\^61 time units"):
        astw.Config(width=8, height=8, dt_min=span, dt_max=span)
    with pytest.raises(ValueError, match=r"^t_ref must be <= 2\^61"):
        astw.Config(width=8, height=8, t_ref=span)


def test_the_longest_windows_at_the_latest_times_finish_at_once() -> None:
    """dt = 2^61 at t = 2^62 used to wrap (or, at 2^62, never return)."""
    code = (
        "import numpy as np, astw\n"
        "c = astw.Config(width=8, height=8, dt_min=2**61, dt_max=2**61)\n"
        "p = astw.Partitioner(c)\n"
        "e = np.array([(1, 1, 2**62 - 5, 1), (2, 2, 2**62, 0)], astw.EVENT_DTYPE)\n"
        "w = p.push(e) + p.flush()\n"
        "assert [x.t_end for x in w] == [2**62 - 5 + 2**61]\n"
        "print('ok')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=ENV)
    assert result.stdout.strip() == "ok", result.stderr


def test_frames_at_times_of_an_empty_stream_have_no_window() -> None:
    config = astw.Config(width=32, height=24)
    with pytest.raises(
        ValueError, match=r"requested time 5000 \(at\[0\]\) has no window: the stream is empty"
    ):
        astw.frames(np.zeros(0, astw.EVENT_DTYPE), config, t0=0, at=[5000])


def test_a_long_pause_is_crossed_in_steps_by_advance() -> None:
    """One push across a minute's pause at 1 ms windows returns 60,000 windows at
    once; the documented way, advance() in steps, returns them a few at a time and the same
    windows as astw.partition."""
    config = astw.Config.fixed(64, 48, 1_000)
    events = np.zeros(4, astw.EVENT_DTYPE)
    events["t"] = [0, 10, 60_000_000, 60_000_005]
    stepped = astw.Partitioner(config)
    got = [w.t_end for w in stepped.push(events[:2])]
    while (tick := stepped.next_tick) is not None and tick < events["t"][2] - 64_000:
        batch = stepped.advance(tick + 64_000)
        assert len(batch) <= 65
        got += [w.t_end for w in batch]
    got += [w.t_end for w in stepped.push(events[2:]) + stepped.flush()]
    assert got == [w.t_end for w in astw.partition(events, config)]


# --- memory under adversarial input -----------------------------------------------------------


HOT_SPOT = """
import numpy as np, astw
rng = np.random.default_rng(0)
def hot_stream():
    # 1280 x 720 for 150 ms: a hot 4 x 4 spot of 300,000 events (its patch's windows are
    # dt_min, 1 ms: 150 frames of 7.4 MB in one chunk) over 150,000 background events.
    n_hot, n_bg, span = 300_000, 150_000, 150_000
    hot = np.zeros(n_hot, astw.EVENT_DTYPE)
    hot["x"], hot["y"] = 600 + rng.integers(0, 4, n_hot), 300 + rng.integers(0, 4, n_hot)
    hot["t"], hot["p"] = rng.integers(0, span, n_hot), 1
    background = np.zeros(n_bg, astw.EVENT_DTYPE)
    background["x"], background["y"] = rng.integers(0, 1280, n_bg), rng.integers(0, 720, n_bg)
    background["t"] = rng.integers(0, span, n_bg)
    events = np.concatenate([hot, background])
    return events[np.argsort(events["t"], kind="stable")]
"""


def limited(code: str, megabytes: int) -> subprocess.CompletedProcess[str]:
    """``code`` in a fresh interpreter under an address-space limit, which must exit cleanly
    (an abort on a failed allocation, or an exception, fails the test with its stderr)."""
    prefix = (
        f"import resource\nresource.setrlimit(resource.RLIMIT_AS, ({megabytes} << 20, {megabytes} << 20))\n"
    )
    command = [sys.executable, "-c", prefix + HOT_SPOT + code]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=ENV)
    assert result.returncode == 0, result.stderr[-3000:]
    return result


def test_a_hot_pixel_chunk_is_refused_cleanly_or_taken_in_batches_under_a_memory_limit() -> None:
    """One push of a chunk whose frames cannot all be held used to abort the process
    (SIGABRT from a failed allocation while the output grew); now it raises MemoryError with
    the stream unchanged, and ``batches`` takes the same chunk a bounded batch at a time."""
    code = (
        "stream = astw.FrameStream(astw.Config(width=1280, height=720), 'count')\n"
        "events = hot_stream()\n"
        "try:\n"
        "    stream.push(events)\n"
        "    print('pushed')\n"
        "except MemoryError as error:\n"
        "    assert 'batches' in str(error) or 'allocate' in str(error), error\n"
        "    assert stream.pushed == 0\n"
        "    print('refused')\n"
        "count = 0\n"
        "fresh = astw.FrameStream(astw.Config(width=1280, height=720), 'count')\n"
        "for t_end, frames in fresh.batches(events):\n"
        "    assert frames.nbytes <= 1 << 28\n"
        "    count += len(t_end)\n"
        "print(count)\n"
    )
    result = limited(code, 1_200)
    assert result.stdout.split() == ["refused", "149"], result.stdout


def test_narrow_frames_are_refused_only_where_they_do_not_fit() -> None:
    """400 ms of fixed 1 ms windows on 1280 x 720 at once: 400 uint8 frames (737 MB) fit under
    a 1.6 GB limit where float32 ones (2.9 GB) do not; so does one 512-bin voxel frame (472 MB
    in uint8, 1.9 GB in float32), from a stream and from a window. The room was checked in
    float32 whatever the dtype, so the uint8 ones were refused too."""
    code = (
        "config = astw.Config.fixed(1280, 720, 1_000)\n"
        "two = np.array([(5, 5, 0, 1), (6, 6, 400_000, 1)], astw.EVENT_DTYPE)\n"
        "def attempt(call):\n"
        "    try:\n"
        "        t_end, frames = call()\n"
        "        return f'{len(t_end)} {frames.dtype}'\n"
        "    except MemoryError:\n"
        "        return 'refused'\n"
        "for dtype in ('float32', 'uint8'):\n"
        "    stream = astw.FrameStream(config, 'count', dtype=dtype)\n"
        "    stream.push(two[:1])\n"
        "    print(dtype, attempt(lambda: stream.advance(400_000)), stream.pushed)\n"
        "    print(attempt(lambda: astw.frames(two, config, 'count', dtype=dtype, threads=1)))\n"
        "    window = next(iter(astw.partition(two, config)))\n"
        "    def voxel():\n"
        "        stream = astw.FrameStream(config, 'voxel', bins=512, dtype=dtype)\n"
        "        stream.push(two[:1])\n"
        "        return stream.flush()\n"
        "    print(attempt(voxel), attempt(lambda: ([0], window.to_frame('voxel', bins=512, dtype=dtype))))\n"
    )
    result = limited(code, 1_600)
    printed = ["float32", "refused", "1", "refused", "refused", "refused"]
    printed += ["uint8", "400", "uint8", "1", "401", "uint8", "1", "uint8", "1", "uint8"]
    assert result.stdout.split() == printed, result.stdout


def test_a_ring_buffer_is_made_without_room_to_spare_where_only_that_fits() -> None:
    """A ring's buffer is made with room for twice the frames a call may complete; where that
    does not fit (two 872 MB voxel frames under 1.6 GB) it is made for the frames alone, as a
    stream without a ring makes them (the push was refused). Where even those do not fit, the
    refusal names the ring and the bounded way, and ``batches``, whose step there completes
    two frames, raises MemoryError (the process aborted on the batch's growth); the stream is
    unchanged and goes on a frame at a time."""
    code = (
        "config = astw.Config.fixed(4096, 4096, 1_000, patch_size=16)\n"
        "two = np.array([(1, 1, 0, 1), (2, 2, 1_000, 1)], astw.EVENT_DTYPE)\n"
        "stream = astw.FrameStream(config, 'voxel', bins=13, ring=1)\n"
        "print(len(stream.push(two)[0]), len(stream.flush()[0]))\n"
        "del stream  # its ring's buffer with it\n"
        "stream = astw.FrameStream(config, 'voxel', bins=13, ring=1)\n"
        "stream.push(two[:1])\n"
        "late = np.array([(2, 2, 3_000, 1)], astw.EVENT_DTYPE)\n"
        "try:\n"
        "    stream.push(late)\n"
        "except MemoryError as error:\n"
        "    assert 'ring' in str(error) and 'FrameStream.batches' in str(error), error\n"
        "    print('refused', stream.pushed)\n"
        "try:\n"
        "    list(stream.batches(late))\n"
        "except MemoryError as error:\n"
        "    print('refused', stream.pushed)\n"
        "print(len(stream.advance(1_000)[0]), len(stream.advance(2_000)[0]), len(stream.push(late)[0]))\n"
    )
    result = limited(code, 1_600)
    assert result.stdout.split() == ["1", "1", "refused", "1", "refused", "1", "1", "1", "1"], result.stdout


#: A window per event on 1280 x 720 (0.9 MB of grids each), and ``n`` events along a row.
ONE_EVENT_WINDOWS = (
    "counted = astw.Config(width=1280, height=720, controller='events', events=1, dt_min=1, dt_max=999)\n"
    "def many(n):\n"
    "    events = np.zeros(n, astw.EVENT_DTYPE)\n"
    "    events['x'], events['t'] = np.arange(n) % 1280, np.arange(n) * 10\n"
    "    return events\n"
)


def test_a_recording_of_large_windows_is_partitioned_a_few_at_a_time() -> None:
    """``astw.partition`` took a recording in steps of up to 129 windows, held at once: on a
    2^24-patch grid (268 MB of grids a window) 12 windows of 1 ms, and with a count of one
    event per window on 1280 x 720 (0.9 MB each) 6,000 of them, each aborted the process under
    the limit. Its steps now hold at most 256 MiB of windows (three at the least)."""
    code = (
        "fine = astw.Config.fixed(16384, 16384, 1_000, patch_size=4)\n"
        "twelve = np.zeros(12, astw.EVENT_DTYPE)\n"
        "twelve['x'], twelve['t'] = np.arange(12), np.arange(12) * 1_000\n"
        "print(sum(1 for _ in astw.partition(twelve, fine)))\n"
        "del fine\n" + ONE_EVENT_WINDOWS + "print(sum(1 for _ in astw.partition(many(6_000), counted)))\n"
    )
    result = limited(code, 4_500)
    assert result.stdout.split() == ["12", "6000"], result.stdout


def test_tonic_metadata_beyond_memory_is_a_memory_error() -> None:
    """``SliceByASTW`` metadata is a row of 3 + patches int64 per window: 20,000 windows on
    1280 x 720 (9.2 GB) under 4 GB. Built row by row, the rows filled memory until one of the
    engine's small allocations failed and the process aborted; grown by doubling, the large
    allocation raises MemoryError, and a sample that fits still slices."""
    code = (
        "from astw.tonic import SliceByASTW\n" + ONE_EVENT_WINDOWS + "try:\n"
        "    SliceByASTW(counted).get_slice_metadata(many(20_000), 0)\n"
        "except MemoryError:\n"
        "    print('refused')\n"
        "print(len(SliceByASTW(counted).get_slice_metadata(many(300), 0)))\n"
    )
    result = limited(code, 4_000)
    assert result.stdout.split() == ["refused", "300"], result.stdout


def evt3_file(path: Path, events: int) -> Path:
    """An EVT 3.0 file of ``events`` events at one time and row, one 2-byte word each: 13 bytes
    decoded for every 2 read."""
    words = np.empty(events + 3, "<u2")
    words[:3] = [0x8 << 12, 0x6 << 12 | 5, 10]  # time high, time low, row 10
    words[3:] = 0x2 << 12 | 1 << 11 | (np.arange(events) % 1280)  # one event a word: x, ON
    path.write_bytes(b"% evt 3.0\n% geometry 1280x720\n% end\n" + words.tobytes())
    return path


def test_a_file_read_beyond_memory_is_a_memory_error_and_one_that_fits_is_read(tmp_path: Path) -> None:
    """Read whole, 60 million events (780 MB decoded) do not fit under 700 MB: the growing output
    used to abort the process, and now raises MemoryError; the stream read then refuses every
    later chunk, where it would have ended as if the file had. 25 million (325 MB) under 1.5 GB
    were refused, since their worst-case output (3.6 GB: an EVT 3.0 word may hold 12 events) was
    asked for at once; now the output grows as it fills."""
    big, fits = evt3_file(tmp_path / "big.raw", 60_000_000), evt3_file(tmp_path / "fits.raw", 25_000_000)
    code = (
        f"try:\n    astw.read({str(big)!r})\nexcept MemoryError as error:\n"
        "    assert 'astw.stream(path, chunk_events=' in str(error), error\n    print('refused')\n"
        f"events = astw.stream({str(big)!r}, chunk_events=80_000_000)\n"
        "try:\n    next(events)\nexcept MemoryError:\n    print('refused')\n"
        "try:\n    next(events)\nexcept RuntimeError as error:\n"
        "    assert 'this stream stopped at MemoryError' in str(error), error\n    print('stopped')\n"
        f"print(sum(len(chunk) for chunk in astw.stream({str(big)!r}, chunk_events=5_000_000)))\n"
    )
    assert limited(code, 700).stdout.split() == ["refused", "refused", "stopped", "60000000"]
    assert limited(f"print(len(astw.read({str(fits)!r}).events))\n", 1_500).stdout.split() == ["25000000"]


def test_a_live_stream_takes_a_push_after_a_minute_without_events_under_a_memory_limit() -> None:
    """1280 x 720 in 1 ms chunks of 20,000 events, then a minute without any: the bound of a
    window per dt_min (60,000 windows, 55 GB of grids) cannot be reserved, so each push is run
    first on a clock-only copy and counted (64 windows: an empty stretch's windows grow to
    dt_max); both the push into a 128-frame out= and the Partitioner's push are taken under a
    1.6 GB address-space limit, and the next most_frames is counted too."""
    code = (
        "rng = np.random.default_rng(3)\n"
        "config = astw.Config(width=1280, height=720, dt_max=1_000_000)\n"
        "def chunk(t0, n):\n"
        "    e = np.zeros(n, astw.EVENT_DTYPE)\n"
        "    e['x'], e['y'] = rng.integers(0, 1280, n), rng.integers(0, 720, n)\n"
        "    e['t'], e['p'] = t0 + np.sort(rng.integers(0, 1_000, n)), 1\n"
        "    return e\n"
        "stream = astw.FrameStream(config, 'count', dtype='int16')\n"
        "partitioner = astw.Partitioner(config)\n"
        "out = np.zeros((128, 2, 720, 1280), np.int16)\n"
        "for k in range(100):\n"
        "    part = chunk(k * 1_000, 20_000)\n"
        "    stream.push(part, out=out)\n"
        "    partitioner.push(part)\n"
        "late = chunk(60_100_000, 20_000)\n"
        "t_end, frames = stream.push(late, out=out)\n"
        "assert frames.base is out\n"
        "windows = partitioner.push(late)\n"
        "assert [w.t_end for w in windows] == t_end.tolist()\n"
        "print(len(t_end), stream.most_frames(chunk(160_000_000, 10)))\n"
    )
    result = limited(code, 1_600)
    frames, after = map(int, result.stdout.split())
    assert 40 < frames < 128 and 50 < after < 1_000, result.stdout


BURST = """
def burst(n=30_000_000):
    # 1280 x 720: 30 M events in 100 ms (300 Mev/s), all within one t_ref: the buffer must
    # hold every one of them at once, about 2.5 GB.
    e = np.zeros(n, astw.EVENT_DTYPE)
    e["x"], e["y"] = rng.integers(0, 1280, n), rng.integers(0, 720, n)
    e["t"], e["p"] = np.sort(rng.integers(0, 100_000, n)), 1
    return e
events = burst()
config = astw.Config(width=1280, height=720)
"""


def test_a_burst_the_buffer_cannot_hold_is_refused_with_memory_error_under_a_memory_limit() -> None:
    """A burst whose buffer cannot fit under the limit used to abort the process in the
    buffer's growth (SIGABRT: "memory allocation of ... bytes failed"); each way in now raises
    MemoryError naming the buffer, and a refused push, or batch, leaves the stream as it was."""
    code = (
        BURST + "def refused(job):\n"
        "    try:\n"
        "        job()\n"
        "    except MemoryError as error:\n"
        "        assert 'event buffer' in str(error), error\n"
        "        return 'refused'\n"
        "    return 'taken'\n"
        "p = astw.Partitioner(config)\n"
        "p.push(events[:1000])\n"
        "print(refused(lambda: p.push(events[1000:])), p.pushed)\n"
        "stream = astw.FrameStream(config, 'count', dtype='int16')\n"
        "print(refused(lambda: stream.push(events)), stream.pushed)\n"
        "print(refused(lambda: sum(len(w.indices) for w in astw.partition(events, config))))\n"
        "batched = astw.FrameStream(config, 'count')\n"
        "batches = batched.batches(events)\n"
        "print(refused(lambda: sum(len(t) for t, _ in batches)))\n"
        "pushed = batched.pushed\n"
        "print(refused(lambda: next(batches)), 0 < batched.pushed == pushed)\n"
        "print(refused(lambda: astw.frames(events, config, 'count', dtype='int16')))\n"
        "print(len(p.push(events[1000:1100])), p.pushed)\n"
    )
    result = limited(code, 2_000)
    expected = ["refused", "1000", "refused", "0", "refused", "refused", "refused", "True", "refused"]
    assert result.stdout.split() == expected + ["0", "1100"]


def test_a_live_stream_near_a_memory_limit_is_refused_not_aborted() -> None:
    """1280 x 720 at 20 Mev/s in 1 ms chunks, every window's indices read, on two threads,
    under an address-space limit below what its buffer grows to: a push is refused with
    MemoryError (the stream unchanged by it) before any of the buffer's growth fails, where
    the process used to abort in a bucket's growth."""
    code = (
        "config = astw.Config(width=1280, height=720)\n"
        "p = astw.Partitioner(config, threads=2)\n"
        "def chunk(t0, n=20_000):\n"
        "    e = np.zeros(n, astw.EVENT_DTYPE)\n"
        "    e['x'], e['y'] = rng.integers(0, 1280, n), rng.integers(0, 720, n)\n"
        "    e['t'], e['p'] = t0 + np.sort(rng.integers(0, 1_000, n)), 1\n"
        "    return e\n"
        "for k in range(3_000):\n"
        "    pushed = p.pushed\n"
        "    try:\n"
        "        for w in p.push(chunk(k * 1_000)):\n"
        "            w.indices\n"
        "    except MemoryError as error:\n"
        "        assert 'event buffer' in str(error) or 'indices' in str(error), error\n"
        "        assert 'event buffer' not in str(error) or p.pushed == pushed\n"
        "        print('refused', k)\n"
        "        break\n"
    )
    result = limited(code, 800)
    words = result.stdout.split()
    assert words[0] == "refused" and 100 < int(words[1]) < 3_000, result.stdout


def test_the_cli_partitions_a_hot_pixel_recording_under_a_memory_limit(tmp_path: Path) -> None:
    pytest.importorskip("h5py")
    pytest.importorskip("tqdm")
    source, out = tmp_path / "hot.npy", tmp_path / "hot.h5"
    code = (
        f"np.save({str(source)!r}, hot_stream())\n"
        "from astw.cli import main\n"
        f"raise SystemExit(main(['partition', {str(source)!r}, '-o', {str(out)!r}, "
        "'--width', '1280', '--height', '720', '--quiet']))\n"
    )
    limited(code, 1_500)
    assert readable(out) == 150  # with the window the flush completes


@pytest.mark.parametrize("events_per_window", [None, 1, 50])
def test_batches_equal_one_push_however_bounded(events_per_window: int | None) -> None:
    rng = np.random.default_rng(11)
    events = np.zeros(4_000, astw.EVENT_DTYPE)
    events["x"], events["y"] = rng.integers(0, 32, 4_000), rng.integers(0, 24, 4_000)
    events["t"] = np.sort(
        np.concatenate([rng.integers(0, 20_000, 3_000), rng.integers(500_000, 520_000, 1_000)])
    )
    config = astw.Config(width=32, height=24, dt_min=100, dt_max=5_000, t_ref=5_000)
    if events_per_window is not None:
        config = astw.Config.mixed(32, 24, events_per_window, 5_000)
    whole = astw.FrameStream(config, "count")
    expected_t, expected = whole.push(events)
    frame_bytes = 2 * 24 * 32 * 4
    for budget in (1, 3 * frame_bytes, 40 * frame_bytes):
        stream = astw.FrameStream(config, "count")
        batches = list(stream.batches(events, max_bytes=budget))
        # Below one frame a batch holds one window, or two with a count of events (a tick
        # there is emitted with its successor's time known, which may close a second).
        least = 1 if events_per_window is None else 2
        assert all(len(t) <= max(least, 2 * ((budget // frame_bytes - 1) // 2) + 1) for t, _ in batches)
        assert all(len(t) == len(f) > 0 for t, f in batches), "no batch is empty"
        assert np.array_equal(np.concatenate([t for t, _ in batches]), expected_t)
        assert np.array_equal(np.concatenate([f for _, f in batches]), expected)
        assert stream.pushed == len(events)
    refused = astw.FrameStream(config, "count")
    with pytest.raises(ValueError, match="outside the sensor"):
        bad = events.copy()
        bad["x"][-1] = 99
        refused.batches(bad)
    assert refused.pushed == 0
    quiet = astw.FrameStream(config, "count")
    assert list(quiet.batches(events[:1])) == [] and quiet.pushed == 1, (
        "a chunk completing no frame has no batch"
    )


def test_a_time_range_ending_at_the_last_int64_leaves_that_time_out(tmp_path: Path) -> None:
    """``t_end`` is exclusive at every value: an end of 2^63 - 1 was read as "no end" by the
    policy every reader shares (found by fuzzing it)."""
    events = np.zeros(3, astw.EVENT_DTYPE)
    events["t"] = [0, 2**63 - 2, 2**63 - 1]
    np.save(tmp_path / "edge.npy", events)
    kept = astw.read(tmp_path / "edge.npy", width=8, height=8, t_end=2**63 - 1).events
    assert kept["t"].tolist() == [0, 2**63 - 2]


def test_a_partitioner_push_that_could_not_hold_its_windows_is_refused_unchanged() -> None:
    """A push completes every window it reaches at once; a hot patch at dt_min makes them
    thousands, and under a memory limit growing them aborted the process. Now the push is
    refused with MemoryError and nothing changed, and astw.partition, which takes the same
    events a few windows at a time, runs."""
    code = (
        "config = astw.Config(width=1280, height=720, patch_size=2)\n"
        "events = hot_stream()\n"
        "events['t'] = events['t'] * 20  # 3 s: 3,000 windows of 1.8 MB of grids\n"
        "partitioner = astw.Partitioner(config)\n"
        "try:\n"
        "    partitioner.push(events)\n"
        "    print('pushed')\n"
        "except MemoryError as error:\n"
        "    assert 'astw.partition' in str(error) and partitioner.pushed == 0, error\n"
        "    print('refused')\n"
        "print(sum(1 for _ in astw.partition(events, config)))\n"
    )
    result = limited(code, 2_000)
    assert result.stdout.split()[0] == "refused" and int(result.stdout.split()[1]) > 1_000, result.stdout


def test_an_aedat4_file_that_aborts_the_aedat_decoder_is_a_value_error() -> None:
    """The aedat package aborts its process on this file (a panic in a destructor, found by
    fuzzing ``astw.read``, ``fuzz/python/aedat4.py``); astw runs that decoder in a process of
    its own, so the file is refused like any corrupt one and this process goes on."""
    pytest.importorskip("aedat")
    seed = Path(__file__).resolve().parents[1] / "fuzz" / "seeds" / "aedat4" / "aborts-in-the-header"
    with pytest.raises(
        ValueError, match=rf"{seed}: corrupt AEDAT4 data at byte 14 \(the aedat decoder aborted"
    ):
        astw.read(seed, format="aedat4")


def test_batches_interrupted_by_another_call_refuse_to_go_on() -> None:
    """A chunk's batches were checked against the stream as it was; a push between them would
    let unchecked events in, so the iterator refuses to go on, and the stream stays whole."""
    rng = np.random.default_rng(4)
    events = np.zeros(2_000, astw.EVENT_DTYPE)
    events["x"], events["y"] = rng.integers(0, 16, 2_000), rng.integers(0, 16, 2_000)
    events["t"] = np.sort(rng.integers(0, 200_000, 2_000))
    config = astw.Config(width=16, height=16, dt_min=100, dt_max=2_000, t_ref=2_000)
    stream = astw.FrameStream(config, "count")
    batches = stream.batches(events[:1_000], max_bytes=4 * 2 * 16 * 16 * 4)
    first = next(batches)
    stream.push(events[1_000:])  # goes on from where the batches stopped
    with pytest.raises(RuntimeError, match="while these batches were taken"):
        next(batches)
    assert first[1].shape[1:] == (2, 16, 16)
    later = stream.batches(np.zeros(0, astw.EVENT_DTYPE))
    stream.flush()
    with pytest.raises(RuntimeError, match="while these batches were taken"):
        next(later)


def test_the_new_controllers_stay_bounded_on_bursts_pauses_and_hot_pixels() -> None:
    """The closed loop and the event count on 1280 x 720, streamed in 1 ms chunks with every
    window's indices read: a hot spot, a burst, a 60 s pause, then more; under a 1 GiB address
    limit, and the buffer never holds more than twice the densest 0.5 s of events (the last
    max(t_ref, dt_max) plus a step, trimmed at half dead)."""
    code = """
span = 2_000_000
for config in (astw.Config(width=1280, height=720, controller="occupancy"),
               astw.Config.mixed(1280, 720, 50_000, 10_000)):
    partitioner, peak, windows, pushed, densest = astw.Partitioner(config), 0, 0, 0, 0
    for part, offset in ((0, 0), (1, 60_000_000 + span)):
        events = hot_stream()
        events["t"] = events["t"] * (span // 150_000) + offset
        burst = np.zeros(100_000, astw.EVENT_DTYPE)
        burst["x"], burst["y"] = rng.integers(0, 1280, 100_000), rng.integers(0, 720, 100_000)
        burst["t"] = offset + span // 2 + np.sort(rng.integers(0, 1_000, 100_000))
        events = np.concatenate([events, burst])
        events = events[np.argsort(events["t"], kind="stable")]
        t = events["t"]
        densest = max(densest, int((np.searchsorted(t, t + 500_000) - np.arange(len(t))).max()))
        edges = np.searchsorted(t, np.arange(offset, offset + span + 1_000, 1_000))
        for lo, hi in zip(edges[:-1], edges[1:]):
            for window in partitioner.push(events[lo:hi]):
                windows += len(window.indices) > -1
            peak = max(peak, partitioner.buffered)
            pushed += hi - lo
        if part == 0:
            for t in range(offset + span, offset + span + 60_000_000, 100_000):
                windows += len(partitioner.advance(t))
                peak = max(peak, partitioner.buffered)
    windows += len(partitioner.flush())
    print(config.controller, windows > 100, peak <= 2 * densest, peak, densest)
"""
    result = limited(code, 1_024)
    lines = result.stdout.split("\n")
    assert lines[0].startswith("occupancy True True") and lines[1].startswith("events True True"), (
        result.stdout
    )


def test_a_sensor_whose_lists_cannot_be_allocated_is_refused_not_aborted() -> None:
    # 16384 x 16384 at patch_size 4: 2^24 patches, 2.5 GB of closed-loop lists, under 1 GiB.
    code = """
config = astw.Config(width=16384, height=16384, controller="occupancy")
try:
    astw.Partitioner(config)
except (ValueError, MemoryError) as error:
    print(type(error).__name__, "occupancy" in str(error))
"""
    result = limited(code, 1_024)
    assert result.stdout.split() in (["ValueError", "True"], ["MemoryError", "True"]), result.stdout


def test_a_grid_whose_state_cannot_be_allocated_is_refused_not_aborted() -> None:
    """16384 x 16384 at patch_size 4: 2^24 patches, 2.9-3.2 GB of per-patch state, under 1.5
    GB: every partitioner refuses it naming patch_size (it aborted on an allocation); the
    frames' clock-only partitioner (1.1 GB) is made, and their 2 GB float32 frame refused. A
    uint8 frame (512 MB) fits, as does a float32 one of 8192 x 8192 at patch_size 2, and the
    state rendering them needs is refused the same way: the rendering threads' per-patch
    cursors aborted the process. A 1280 x 720 grid still runs there."""
    code = """
fine = astw.Config(width=16384, height=16384, patch_size=4)
xy = np.array([1, 2], np.uint16)
events = (xy, xy, np.array([0, 5_000]), np.array([1, 0], np.uint8))
for make in (
    lambda: astw.Partitioner(fine, threads=2),
    lambda: astw.Partitioner(fine, threads=1),
    lambda: next(iter(astw.partition(events, fine))),
    lambda: astw.frames(events, fine, "count"),
    lambda: astw.FrameStream(fine, "count"),
    lambda: astw.frames(events, fine, "count", dtype="uint8"),
    lambda: astw.FrameStream(fine, "count", dtype="uint8"),
    lambda: astw.frames(events, astw.Config(width=8192, height=8192, patch_size=2), "count"),
):
    try:
        make()
        print("made")
    except ValueError as error:
        print("state" if "patch_size must leave room for the partitioner's state" in str(error) else error)
    except MemoryError as error:
        print("frame" if "rendering one frame would take" in str(error) else error)
coarse = astw.Config(width=1280, height=720)
print(len(list(astw.partition(events, coarse))))
"""
    result = limited(code, 1_500)
    assert result.stdout.split() == ["state"] * 3 + ["frame"] * 2 + ["state"] * 3 + ["2"], result.stdout


def test_a_filter_whose_per_pixel_state_cannot_be_allocated_is_refused_not_aborted() -> None:
    """A 65535 x 65535 sensor's filters need 4-34 GB of per-pixel state; under 1.5 GB each is
    refused naming the sensor (Refractory aborted on its allocation), and a 1280 x 720 one
    filters there."""
    code = """
import astw.filters as filters
huge = (65535, 65535)
for make in (
    lambda size: filters.Refractory(*size, period=1_000),
    lambda size: filters.BackgroundActivity(*size, window=1_000),
    lambda size: filters.HotPixels(*size),
):
    try:
        make(huge)
        print("made")
    except MemoryError as error:
        print("per-pixel state, more than this process can allocate now: crop" in str(error))
    xy = np.array([1, 1], np.uint16)
    kept = make((1280, 720)).kept((xy, xy, np.array([0, 5_000]), np.array([1, 0], np.uint8)))
    print(len(kept))
"""
    result = limited(code, 1_500)
    assert result.stdout.split() == ["True", "2", "True", "0", "True", "2"], result.stdout


def test_a_filter_of_a_large_sensor_costs_the_memory_its_events_touch() -> None:
    """A filter's per-pixel state is zeroed by the kernel page by page as events first touch
    it: three filters of a 16384 x 16384 sensor (3.5 GB of state together) over events in one
    corner stay well under 200 MB resident, and judge as filters of a 64 x 64 sensor do. They
    were written whole when made (HotPixels of 65535 x 65535 filled 25 GB, and the kernel
    killed the process)."""
    code = """
import astw.filters as filters
def made(side):
    return [filters.Refractory(side, side, period=1_000),
            filters.BackgroundActivity(side, side, window=1_000),
            filters.HotPixels(side, side, period=10_000, min_events=5)]
t = np.arange(0, 40_000, 100)
x = np.where(np.arange(len(t)) % 2 == 0, 3, 2 + np.arange(len(t)) % 5).astype(np.uint16)
events = (x, np.full(len(t), 7, np.uint16), t, np.ones(len(t), np.uint8))
large, small = made(16_384), made(64)
for big, reference in zip(large, small):
    kept = big.kept(events)
    print(len(kept), np.array_equal(kept, reference.kept(events)))
# VmHWM, this process's peak: ru_maxrss starts at the parent's size, which a child has at exec
peak = int(next(line for line in open("/proc/self/status") if line.startswith("VmHWM")).split()[1])
print(large[2].dropped_pixels.tolist(), peak < 200 << 10)
"""
    result = limited(code, 8_000)
    assert result.stdout.split("\n")[:4] == ["5 True", "395 True", "220 True", "[[3, 7]] True"], result.stdout
