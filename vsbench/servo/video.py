"""Videos of servo episodes: one file per episode, one frame per state of the camera.

Each frame shows the current image, the error image ``|I − I*|`` and the PE / RE curves up to
that state. An episode with ``steps_run`` steps has ``steps_run + 1`` frames: the image before
every step, then the final one. The file is an MP4 when ``ffmpeg`` is on the PATH (Pillow
cannot encode video) and an animated GIF, written with Pillow, otherwise.

The runner does not keep per-step images; a :class:`FrameRecorder` passed as its ``on_step``
hook keeps those of the first episodes only.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from vsbench.atomic import atomic_write
from vsbench.errors import UsageError, VsbenchError
from vsbench.servo.metrics import Episode
from vsbench.servo.plots import error_image

FPS = 10


class FrameRecorder:
    """Keeps the current image of every step of episodes ``0 .. limit - 1``.

    Call it as the runner's ``on_step(step, active, images)`` hook, where ``images[i]`` is the
    current image of episode ``active[i]``.
    """

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.images: dict[int, list[np.ndarray]] = {}

    def __call__(self, step: int, active: np.ndarray, images: np.ndarray) -> None:
        for i, e in enumerate(active):
            if e < self.limit:
                # A copy: the runner may reuse its image buffer for the next step.
                self.images.setdefault(int(e), []).append(np.array(images[i], copy=True))


def check_writable(folder: str | Path) -> Path:
    """Create ``folder`` if needed and check that a file can be written there."""
    path = Path(folder)
    try:
        path.mkdir(parents=True, exist_ok=True)
        handle, probe = tempfile.mkstemp(dir=path, prefix=".write-check.")
        os.close(handle)
        os.unlink(probe)
    except OSError as exc:
        raise UsageError(f"--video {folder}: cannot write there ({exc.strerror or exc})") from exc
    return path


def video_format() -> str:
    """``"mp4"`` when ``ffmpeg`` is on the PATH, else ``"gif"``."""
    return "mp4" if shutil.which("ffmpeg") else "gif"


def episode_images(episode: Episode, recorded: list[np.ndarray]) -> list[np.ndarray]:
    """The images of an episode's states: the recorded ones before each step, then the final.

    There are ``len(episode.pe)`` of them, one per PE / RE value; an episode stopped by a
    non-finite estimate did not move on its last step, so that step's image is the final one.
    """
    return [*recorded[: len(episode.pe) - 1], episode.images["final"]]


def episode_frames(
    episode: Episode, images: list[np.ndarray], title: str = ""
) -> Iterator[np.ndarray]:
    """``(H, W, 3)`` uint8 frames of an episode, one per image in ``images``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    reference = episode.images["reference"]
    errors = [error_image(image, reference) for image in images]
    # One error scale for the whole episode, from its start, so the panel fades as it converges.
    top = max(float(errors[0].max()), 1e-6)
    pe, re = np.asarray(episode.pe), np.asarray(episode.re)

    figure = Figure(figsize=(9.6, 3.2), dpi=80)
    canvas = FigureCanvasAgg(figure)
    shown, error, curves = figure.subplots(1, 3, gridspec_kw={"width_ratios": [1, 1, 1.6]})
    current = shown.imshow(images[0], interpolation="nearest")
    shown.set_title("current image I")
    difference = error.imshow(errors[0], cmap="gray", vmin=0, vmax=top, interpolation="nearest")
    error.set_title("|I − I*|")
    for axis in (shown, error):
        axis.set_xticks([])
        axis.set_yticks([])
    twin = curves.twinx()
    (pe_line,) = curves.plot([], [], color="tab:blue", label="PE (m)")
    # Dashed: on its own scale RE often traces the same curve as PE (the oracle's do).
    (re_line,) = twin.plot([], [], color="tab:orange", linestyle="--", label="RE (rad)")
    # Fixed limits, so the curves grow into a still frame.
    curves.set_xlim(0, max(len(pe) - 1, 1))
    curves.set_ylim(0, max(float(np.nanmax(pe)), 1e-6) * 1.05)
    twin.set_ylim(0, max(float(np.nanmax(re)), 1e-6) * 1.05)
    curves.set_xlabel("step")
    curves.set_ylabel("PE (m)", color="tab:blue")
    twin.set_ylabel("RE (rad)", color="tab:orange")
    figure.suptitle(f"{title} episode {episode.index}".strip())
    figure.tight_layout()

    for k, (image, err) in enumerate(zip(images, errors, strict=True)):
        current.set_data(image)
        difference.set_data(err)
        n = min(k + 1, len(pe))
        pe_line.set_data(np.arange(n), pe[:n])
        re_line.set_data(np.arange(n), re[:n])
        curves.set_title(f"step {k}: PE {pe[n - 1]:.3g} m, RE {re[n - 1]:.3g} rad")
        canvas.draw()
        frame = np.asarray(canvas.buffer_rgba())[..., :3]
        height, width = frame.shape[0] // 2 * 2, frame.shape[1] // 2 * 2  # even, for H.264
        yield np.ascontiguousarray(frame[:height, :width])


def _write_gif(frames: list[np.ndarray], temp: Path, fps: int) -> None:
    from PIL import Image

    first, *rest = [Image.fromarray(frame) for frame in frames]
    first.save(
        temp,
        format="GIF",
        save_all=True,
        append_images=rest,
        duration=round(1000 / fps),
        loop=0,
    )


def _write_mp4(frames: list[np.ndarray], temp: Path, fps: int) -> None:
    height, width = frames[0].shape[:2]
    command = [
        "ffmpeg", "-loglevel", "error", "-y",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", str(fps),
        "-i", "-",
        "-an", "-pix_fmt", "yuv420p", "-f", "mp4", str(temp),
    ]  # fmt: skip
    done = subprocess.run(
        command, input=b"".join(frame.tobytes() for frame in frames), capture_output=True
    )
    if done.returncode != 0:
        reason = done.stderr.decode(errors="replace").strip().splitlines()
        raise VsbenchError(f"ffmpeg could not write {temp.name}: {reason[-1] if reason else ''}")


def write_episode_video(
    episode: Episode,
    recorded: list[np.ndarray],
    path: str | Path,
    *,
    title: str = "",
    fps: int = FPS,
    format: str = "gif",
) -> Path:
    """Write one episode's video to ``path`` atomically, as ``format`` (mp4 or gif)."""
    frames = list(episode_frames(episode, episode_images(episode, recorded), title))
    write = _write_mp4 if format == "mp4" else _write_gif
    return atomic_write(Path(path), lambda temp: write(frames, temp, fps))


def write_videos(
    episodes: list[Episode],
    recorder: FrameRecorder,
    folder: str | Path,
    *,
    title: str = "",
    fps: int = FPS,
) -> tuple[list[Path], str]:
    """Videos of the episodes ``recorder`` kept, as ``folder/episode-NNN.mp4`` (or ``.gif``);
    returns the paths and the format."""
    format = video_format()
    paths = [
        write_episode_video(
            e,
            recorder.images.get(e.index, []),
            Path(folder) / f"episode-{e.index:03d}.{format}",
            title=title,
            fps=fps,
            format=format,
        )
        for e in episodes
        if e.index < recorder.limit
    ]
    return paths, format
