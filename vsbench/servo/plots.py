"""PNG figures of servo episodes, after the paper's servo figure: the error image |I − I*| at
the start and at the end, and the curves of photometric error and velocity norm."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vsbench.atomic import atomic_write
from vsbench.servo.metrics import Episode


def error_image(current: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``|I − I*|`` of two uint8 images, averaged over channels, in [0, 1]."""
    difference = np.abs(current.astype(np.float32) - reference.astype(np.float32)) / 255.0
    return difference.mean(axis=-1)


def _save(figure: Any, path: Path) -> Path:
    return atomic_write(path, lambda temp: figure.savefig(temp, dpi=110))


def plot_episode(episode: Episode, path: str | Path, title: str = "") -> Path:
    """Write one episode's figure to ``path`` (PNG) and return the path."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    reference = episode.images["reference"]
    figure, axes = plt.subplots(1, 4, figsize=(14, 3.4))
    errors = {key: error_image(episode.images[key], reference) for key in ("start", "final")}
    # One shared scale, from the start image, so the two panels compare directly.
    top = max(float(errors["start"].max()), 1e-6)
    for axis, key, label in ((axes[0], "start", "start"), (axes[1], "final", "end")):
        axis.imshow(errors[key], cmap="gray", vmin=0, vmax=top)
        axis.set_title(f"|I − I*| at the {label}")
        axis.set_xticks([])
        axis.set_yticks([])
    steps = np.arange(len(episode.photometric))
    axes[2].plot(steps, episode.photometric, color="tab:blue")
    axes[2].set_title("photometric error")
    axes[2].set_xlabel("step")
    if episode.switch_step is not None:
        for axis in axes[2:]:
            axis.axvline(episode.switch_step, color="tab:red", linestyle="--", label="switch")
        axes[2].legend(loc="upper right")
    axes[3].plot(steps, episode.velocity, color="tab:green")
    axes[3].set_title("velocity norm ‖[v, ω]‖")
    axes[3].set_xlabel("step")
    outcome = (
        "converged"
        if episode.converged
        else "diverged"
        if episode.diverged
        else "blocked"
        if episode.blocked
        else "open"
    )
    figure.suptitle(
        f"{title} episode {episode.index}: PE {episode.start_pe:.3g} → {episode.final_pe:.3g} m, "
        f"RE {episode.start_re:.3g} → {episode.final_re:.3g} rad ({outcome})".strip()
    )
    figure.tight_layout()
    try:
        return _save(figure, Path(path))
    finally:
        plt.close(figure)


def plot_run(
    episodes: list[Episode], folder: str | Path, title: str = "", limit: int = 4
) -> list[Path]:
    """Figures of the first ``limit`` episodes as ``folder/episode-NNN.png``."""
    return [
        plot_episode(e, Path(folder) / f"episode-{e.index:03d}.png", title)
        for e in episodes[:limit]
    ]
