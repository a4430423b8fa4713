"""Pictures of ASTW windows: each window's frame with the per-patch lookback as a colour
overlay and a colour bar in milliseconds, written as MP4, GIF or PNG files.

Needs the ``viz`` extra (matplotlib, imageio, imageio-ffmpeg for MP4).

>>> render_scene("astw-demo.gif")
'astw-demo.gif'
"""

from __future__ import annotations

import errno
import itertools
import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ._astw import Config
from ._frames import FrameStream
from ._io import stream
from ._outputs import file_to_write, name_fits, refused_write, temporary, whole, writing
from .synthetic import bars


def _imports() -> tuple[Any, Any]:
    try:
        import imageio.v2 as imageio
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError('rendering needs matplotlib and imageio: pip install "astw[viz]"') from None
    return plt, imageio


class Painter:
    """Draws frames on one reused matplotlib figure (so a long video costs no new figures)."""

    def __init__(self, config: Config, title: str):
        plt, _ = _imports()
        self.config = config
        height, width = config.height, config.width
        scale = 6.0 / max(width, height)
        self.figure, self.axes = plt.subplots(figsize=(width * scale + 1.6, height * scale + 0.6), dpi=100)
        self.events = self.axes.imshow(
            np.zeros((height, width)), cmap="gray", vmin=0, vmax=1, interpolation="nearest"
        )
        low, high = config.dt_min / 1000, config.dt_max / 1000
        self.overlay = self.axes.imshow(
            np.zeros((height, width)), cmap="turbo", vmin=low, vmax=high, alpha=0.35, interpolation="nearest"
        )
        bar = self.figure.colorbar(self.overlay, ax=self.axes, fraction=0.046, pad=0.03)
        bar.set_label("lookback (ms)")
        self.axes.set_axis_off()
        self.title = title
        self.figure.tight_layout()

    def paint(self, frame: np.ndarray, lookback: np.ndarray, t_end: int) -> np.ndarray:
        s = self.config.patch_size
        activity = np.abs(frame).sum(axis=0)
        # Scaled to the 95th percentile of active pixels, so a few hot pixels do not dim the rest.
        active = activity[activity > 0]
        scale = float(np.percentile(active, 95)) if active.size else 1.0
        self.events.set_data(np.clip(activity / max(scale, 1e-9), 0, 1))
        pixels = np.kron(lookback, np.ones((s, s)))[: self.config.height, : self.config.width]
        self.overlay.set_data(pixels / 1000)
        self.axes.set_title(f"{self.title}   t_end = {t_end / 1000:.1f} ms", fontsize=9)
        self.figure.canvas.draw()
        image: np.ndarray = np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()
        return image


#: GIF delays are whole hundredths of a second, and players show delays under two as ten.
GIF_MOST_FPS = 50


def output_kind(output: str, fps: float) -> str:
    """What ``output`` asks for, ``"png"`` (a folder), ``"gif"`` or ``"mp4"``, refused before any
    work when it cannot be written, or played at ``fps`` frames per second.

    >>> output_kind("windows.mp4", 10), output_kind("pngs/", 10)
    ('mp4', 'png')
    """
    if not 0 < fps < float("inf"):
        raise ValueError(f"--fps must be a positive number of frames per second, got {fps}")
    name_fits(Path(output))
    if output.endswith(("/", os.sep)) or Path(output).is_dir():
        return "png"
    suffix = Path(output).suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"{output}: render writes .mp4, .gif or a folder/ of PNG files")
    if suffix == ".gif" and fps > GIF_MOST_FPS:
        raise ValueError(
            f"{output}: a GIF plays at most {GIF_MOST_FPS} frames per second (its delays are whole "
            f"hundredths of a second, and players slow shorter ones to a tenth), got --fps {fps:g}; "
            "write .mp4 for more"
        )
    file_to_write(Path(output))
    return suffix[1:]


def write_images(images: Iterable[np.ndarray], output: str, fps: float) -> int:
    """Writes RGB images to ``output``: a .mp4, a .gif, or a folder of PNG files. No images is
    an error, and nothing is written."""
    _, imageio = _imports()
    kind = output_kind(output, fps)
    images = iter(images)
    first = next(images, None)
    if first is None:
        raise ValueError(f"{output}: no windows to render (no events in the recording, or in the times kept)")
    images = itertools.chain([first], images)
    count = 0
    if kind == "png":
        folder = Path(output)
        folder.mkdir(parents=True, exist_ok=True)
        for image in images:
            with whole(folder / f"window_{count:05d}.png") as file:
                imageio.imwrite(file, image, format="png")
            count += 1
        # An earlier, longer render's windows past these would read as this one's.
        for stale in folder.glob("window_*.png"):
            number = stale.stem.removeprefix("window_")
            if number.isdigit() and int(number) >= count:
                stale.unlink()
        return count
    # Written beside the output, read back and renamed when whole: a failure part-way leaves
    # no video that looks complete.
    target = Path(output)
    partial = temporary(target, suffix=f".{kind}")
    try:
        with writing(target):
            gif = kind == "gif"
            count = _gif(images, partial, fps) if gif else _mp4(imageio, images, partial, fps, target)
        _read_back(partial, count, target)
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)
    return count


def _gif(images: Iterable[np.ndarray], partial: Path, fps: float) -> int:
    """Pillow's GIF of ``images`` (as imageio writes one, whose writer after a failed write
    retries it as it is freed)."""
    from PIL import Image

    frames = [Image.fromarray(image) for image in images]
    gif: dict[str, Any] = {"save_all": True, "append_images": frames[1:], "duration": 1000 / fps, "loop": 0}
    frames[0].save(partial, "GIF", **gif)
    return len(frames)


def _mp4(imageio: Any, images: Iterable[np.ndarray], partial: Path, fps: float, target: Path) -> int:
    count = 0
    with imageio.get_writer(partial, fps=fps, macro_block_size=1) as writer:
        for image in images:
            # H.264 in yuv420p needs even sides; a figure for 1280 x 720 or 304 x 240 may not have them.
            try:
                writer.append_data(image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2])
            except OSError:  # ffmpeg has gone: its pipe is closed
                why = f"ffmpeg stopped after {count} frames (is the device full?)"
                raise refused_write(OSError(errno.EIO, why), target) from None
            count += 1
    return count


def _read_back(partial: Path, count: int, output: Path) -> None:
    """Refuses a video that does not read back with its ``count`` frames: ffmpeg reports a
    write it could not make (a full disk) only on its own stderr, and exits as if it had."""
    import imageio.v3 as iio

    try:
        read = sum(1 for _ in iio.imiter(partial))
    except (OSError, ValueError):
        read = 0
    if read != count:
        why = f"it reads back with {read} of its {count} frames (is the device full?)"
        raise refused_write(OSError(errno.EIO, why), output)


def _windows(
    frames: FrameStream, chunks: Iterator[np.ndarray], limit: int
) -> Iterator[tuple[np.ndarray, np.ndarray, int]]:
    """(frame, lookback, t_end) of the first ``limit`` windows, read lazily."""

    def batches() -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        for chunk in chunks:
            for t_end, data in frames.batches(chunk):  # bounded, however many windows it completes
                yield t_end, data, frames.lookback
        t_end, data = frames.flush()
        yield t_end, data, frames.lookback

    produced = 0
    for t_end, data, lookback in batches():
        for index in range(len(t_end)):
            if produced == limit:
                return
            yield data[index], lookback[index], int(t_end[index])
            produced += 1


def render_file(
    source: str,
    output: str,
    args: Any,
    make_config: Callable[[Any, int, int], Config],
    options: dict[str, Any],
    clean: Callable[[Any, int, int], Any] | None = None,
) -> int:
    """Renders the first ``args.max_frames`` windows of an event file; returns how many."""
    events = stream(source, args.chunk_events, **options)
    config = make_config(args, events.width, events.height)
    frames = FrameStream(config, args.kind, **args.representation)
    painter = Painter(config, Path(source).name)
    chunks: Any = iter(events)
    if clean is not None:
        filtering = clean(args, config.width, config.height)
        chunks = chunks if filtering is None else (filtering(chunk) for chunk in chunks)
    images = (painter.paint(*window) for window in _windows(frames, chunks, args.max_frames))
    if not getattr(args, "quiet", True):
        from tqdm import tqdm

        images = tqdm(images, total=args.max_frames, unit="frame", desc="rendering")
    return write_images(images, output, args.fps)


def render_scene(output: str, frames: int = 40) -> str:
    """The demo: the quickstart's two-speed scene rendered window by window to ``output``."""
    scene = bars(128, 96, speeds=(4000, 200), duration=200_000, noise_rate=1.0, seed=7)
    config = Config(width=128, height=96, dt_min=1_000, dt_max=100_000, t_ref=50_000)
    stream_ = FrameStream(config, "count")
    painter = Painter(config, "fast bar 4000 px/s above, slow bar 200 px/s below")
    chunks = iter(np.array_split(scene.events, 20))
    images = (painter.paint(*window) for window in _windows(stream_, chunks, frames))
    write_images(images, output, fps=8.0)
    return output
