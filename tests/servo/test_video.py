"""``vsbench servo --video``: one video per filmed episode, frames that show the images."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vsbench.cli import Parser
from vsbench.errors import VsbenchError
from vsbench.servo import video
from vsbench.servo.metrics import Episode

STEPS = 5
BASE = ["servo", "--method", "oracle", "--episodes", "3", "--steps", str(STEPS), "--size", "32"]


def servo_main(argv: list[str]) -> int:
    """Parse and run like ``vsbench.cli.main`` does, with the servo command added."""
    from vsbench.commands.servo import add_commands

    parser = Parser(prog="vsbench")
    add_commands(parser.add_subparsers(dest="command", required=True))
    try:
        args = parser.parse_args(argv)
        return args.handler(args)
    except VsbenchError as exc:
        print(f"vsbench: error: {exc}")
        return exc.exit_code


@pytest.fixture
def gif_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """Write GIFs whether or not ffmpeg is installed, so the frames can be read back."""
    monkeypatch.setattr(video, "video_format", lambda: "gif")


def gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        frames = []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB"), dtype=np.int16))
    return frames


def test_video_limit_films_the_first_episodes(
    tmp_path: Path, gif_only: None, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "videos"
    assert servo_main([*BASE, "--video", str(folder), "--video-limit", "2"]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["episode-000.gif", "episode-001.gif"]
    assert "wrote 2 episode videos" in capsys.readouterr().err
    frames = gif_frames(folder / "episode-000.gif")
    assert len(frames) == STEPS + 1  # the oracle runs every step: one frame per state
    first, last = frames[0], frames[-1]
    width = first.shape[1]
    # The left third holds the current image under a fixed title; the camera moved, so it
    # differs between the start and the end. So does the error image in the middle third.
    assert np.abs(first[:, : width // 3] - last[:, : width // 3]).max() > 50
    assert (
        np.abs(first[:, width // 3 : 2 * width // 3] - last[:, width // 3 : 2 * width // 3]).max()
        > 50
    )


def test_frames_show_the_current_image() -> None:
    reference = np.zeros((16, 16, 3), dtype=np.uint8)
    red = np.zeros_like(reference)
    red[..., 0] = 255
    episode = Episode(0, 0, [0.0] * 6, pe=[0.1, 0.05], re=[0.2, 0.1])
    episode.images.update(reference=reference, final=reference)
    dark, bright = video.episode_frames(episode, [reference, red])
    assert dark.dtype == np.uint8 and dark.shape[2] == 3 and dark.shape[0] % 2 == 0
    pure_red = (bright[..., 0] > 240) & (bright[..., 1] < 15) & (bright[..., 2] < 15)
    assert pure_red.sum() > 1000  # the 16² image, scaled up into its panel
    assert not ((dark[..., 0] > 240) & (dark[..., 1] < 15) & (dark[..., 2] < 15)).any()


def test_recorder_keeps_only_the_first_episodes() -> None:
    recorder = video.FrameRecorder(2)
    images = np.arange(3 * 2 * 2 * 3, dtype=np.uint8).reshape(3, 2, 2, 3)
    recorder(0, np.array([0, 1, 2]), images)
    recorder(1, np.array([1, 2]), images[1:])
    assert sorted(recorder.images) == [0, 1]
    assert len(recorder.images[0]) == 1 and len(recorder.images[1]) == 2
    np.testing.assert_array_equal(recorder.images[1][1], images[1])
    images[:] = 0  # the runner may reuse its buffer
    assert recorder.images[1][1].any()


def test_unwritable_folder_is_one_line_before_any_episode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def no_episodes(**_: object) -> None:
        raise AssertionError("episodes ran before the folder was checked")

    monkeypatch.setattr("vsbench.servo.runner.servo", no_episodes)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert servo_main([*BASE, "--video", str(blocker / "videos")]) == 2
    shown = capsys.readouterr().out.strip()
    assert f"--video {blocker / 'videos'}: cannot write there" in shown and "\n" not in shown


def test_a_failed_write_leaves_no_file(
    tmp_path: Path, gif_only: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    def killed(frames: list[np.ndarray], temp: Path, fps: int) -> None:
        temp.write_bytes(b"GIF89a half")
        raise KeyboardInterrupt

    monkeypatch.setattr(video, "_write_gif", killed)
    with pytest.raises(KeyboardInterrupt):
        servo_main([*BASE, "--video", str(tmp_path), "--video-limit", "1"])
    assert not [p for p in tmp_path.rglob("*") if "episode" in p.name]


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="no ffmpeg to write MP4")
def test_mp4_with_ffmpeg(tmp_path: Path) -> None:
    assert servo_main([*BASE, "--video", str(tmp_path / "v"), "--video-limit", "1"]) == 0
    data = (tmp_path / "v" / "episode-000.mp4").read_bytes()
    assert data[4:8] == b"ftyp" and len(data) > 1000


def test_mp4_when_ffmpeg_is_on_the_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # A stand-in ffmpeg: an MP4 header, then the raw frames it was sent, to count them.
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "ffmpeg"
    fake.write_text(
        "#!/bin/sh\n"
        'for arg; do [ "$previous" = -s ] && echo "$arg" > "$0.size"; previous=$arg; done\n'
        "{ printf '\\000\\000\\000\\030ftypisom'; cat; } > \"$previous\"\n"
    )
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:/usr/bin:/bin")
    folder = tmp_path / "v"
    assert servo_main([*BASE, "--video", str(folder), "--video-limit", "1"]) == 0
    assert "as MP4" in capsys.readouterr().err
    data = (folder / "episode-000.mp4").read_bytes()
    assert data[4:8] == b"ftyp"
    width, height = map(int, (bin_dir / "ffmpeg.size").read_text().split("x"))
    assert width % 2 == 0 and height % 2 == 0  # H.264 in yuv420p wants even sides
    assert len(data) - 12 == (STEPS + 1) * width * height * 3  # one frame per state
    assert [p.name for p in folder.iterdir()] == ["episode-000.mp4"]
