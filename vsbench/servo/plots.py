"""PNG figures of servo runs: per episode, after the paper's servo figure, the error image
|I − I*| at the start and at the end and the curves of photometric error and velocity norm;
per run (or per board, one line per method), the convergence domain: the converged share by
start translation and start rotation error."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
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


# The convergence domain: the share of episodes that converged, by how far they started.

DOMAIN_FILE = "convergence-domain.png"
DOMAIN_BINS = 6  # at most; a run of few episodes gets fewer (see ``default_edges``)

# One method's episodes: ``Episode`` objects, the per-episode dicts of ``ServoRun.to_dict``
# (``start_pe``, ``start_re``, ``converged``), or the columns a servo cell stores
# (``{"start_pe": [...], "start_re": [...], "converged": [...]}``).
EpisodeRecords = Sequence[Episode | Mapping[str, Any]] | Mapping[str, Sequence[Any]]


def domain_samples(episodes: EpisodeRecords) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(start_pe, start_re, converged)`` of one method's episodes: metres, radians, bool.

    A ValueError (or TypeError) names what is malformed: columns of unequal length, a
    converged flag that is not a boolean, a start error that is not a number."""
    if isinstance(episodes, Mapping):
        columns = [episodes["start_pe"], episodes["start_re"], episodes["converged"]]
    else:
        columns = [[], [], []]
        for episode in episodes:
            if isinstance(episode, Episode):
                values = (episode.start_pe, episode.start_re, episode.converged)
            else:
                values = (episode["start_pe"], episode["start_re"], episode["converged"])
            for column, value in zip(columns, values, strict=True):
                column.append(value)
    pe, re, flags = (list(column) for column in columns)
    if not len(pe) == len(re) == len(flags):
        raise ValueError(
            f"start_pe, start_re and converged differ in length ({len(pe)}, {len(re)}, "
            f"{len(flags)})"
        )
    # bool("false") is True: only real booleans (or 0 / 1) say whether an episode converged.
    if not all(isinstance(flag, bool | np.bool_) or flag in (0, 1) for flag in flags):
        raise ValueError("converged holds a value that is not a boolean")
    return (
        np.asarray(pe, dtype=np.float64),
        np.asarray(re, dtype=np.float64),
        np.asarray(flags, dtype=bool),
    )


def default_edges(samples: Sequence[np.ndarray], bins: int | None = None) -> np.ndarray:
    """Evenly spaced bin edges over the range of the finite values of every method's
    ``samples`` (one array each), so that all methods share the bins and a bin means the same
    start distance for each. ``bins`` defaults to √n of the largest method's n, at most
    ``DOMAIN_BINS``: a handful of episodes is not cut into bins of one."""
    finite = [values[np.isfinite(values)] for values in samples]
    pooled = np.concatenate([*finite, np.empty(0)])
    if pooled.size == 0:
        raise ValueError("no episode with a finite start error")
    if bins is None:
        most = max(len(values) for values in finite)
        bins = min(DOMAIN_BINS, max(1, int(np.sqrt(most))))
    elif isinstance(bins, bool) or not isinstance(bins, int) or bins < 1:
        raise ValueError(f"bins must be a positive integer, got {bins!r}")
    low, high = float(pooled.min()), float(pooled.max())
    if high <= low:
        # Every start at one distance (a fixed custom offset, or zero rotation): one bin
        # around it, kept at errors ≥ 0.
        pad = 0.05 * abs(low) if low else 1e-3
        return np.array([max(low - pad, 0.0), low + pad])
    return np.linspace(low, high, int(bins) + 1)


def bin_shares(
    values: np.ndarray, converged: np.ndarray, edges: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(share, count)`` per bin of ``edges``: the share of the episodes whose value lies in
    the bin that converged, and how many lie there. Bins are ``[e_i, e_i+1)``, the last one
    closed; values outside the edges (or not finite) fall in none. A bin with no episode has
    share NaN: no episodes is no evidence, which 0 % would claim."""
    values = np.asarray(values, dtype=np.float64)
    converged = np.asarray(converged, dtype=bool)
    edges = np.asarray(edges, dtype=np.float64)
    n_bins = len(edges) - 1
    index = np.searchsorted(edges, values, side="right") - 1
    index[values == edges[-1]] = n_bins - 1
    inside = np.isfinite(values) & (index >= 0) & (index < n_bins)
    counts = np.bincount(index[inside], minlength=n_bins)[:n_bins]
    hits = np.bincount(index[inside], weights=converged[inside], minlength=n_bins)[:n_bins]
    shares = np.full(n_bins, np.nan)
    shares[counts > 0] = hits[counts > 0] / counts[counts > 0]
    return shares, counts.astype(np.int64)


@dataclass(frozen=True)
class DomainAxis:
    """One start error's bins: the shared ``edges`` and, per method, ``counts`` (episodes per
    bin) and ``shares`` (converged share per bin, NaN where the bin is empty)."""

    edges: np.ndarray
    counts: dict[str, np.ndarray]
    shares: dict[str, np.ndarray]


@dataclass(frozen=True)
class ConvergenceDomain:
    """Converged share by start translation error (m) and start rotation error (rad), per
    method; ``totals`` holds each method's ``(episodes, converged)``."""

    translation: DomainAxis
    rotation: DomainAxis
    totals: dict[str, tuple[int, int]]


def convergence_domain(
    methods: Mapping[str, EpisodeRecords],
    bins: int | None = None,
    translation_edges: Sequence[float] | None = None,
    rotation_edges: Sequence[float] | None = None,
) -> ConvergenceDomain:
    """Bin every method's episodes by start PE and by start RE (edges in m and rad; default
    ``default_edges`` over all methods' episodes) and take the converged share per bin."""
    if not methods:
        raise ValueError("no method's episodes to bin")
    samples = {name: domain_samples(episodes) for name, episodes in methods.items()}
    axes = []
    for column, given in ((0, translation_edges), (1, rotation_edges)):
        if given is None:
            edges = default_edges([s[column] for s in samples.values()], bins)
        else:
            edges = np.asarray(given, dtype=np.float64)
            if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
                raise ValueError("bin edges must be at least two increasing values")
        binned = {name: bin_shares(s[column], s[2], edges) for name, s in samples.items()}
        axes.append(
            DomainAxis(
                edges=edges,
                counts={name: counts for name, (_, counts) in binned.items()},
                shares={name: shares for name, (shares, _) in binned.items()},
            )
        )
    totals = {name: (len(s[2]), int(s[2].sum())) for name, s in samples.items()}
    return ConvergenceDomain(translation=axes[0], rotation=axes[1], totals=totals)


def _edge_labels(edges: np.ndarray) -> list[str]:
    """Edges with the decimals their spacing needs (0.033, 0.067, ...; 4.9, 9.7, ...), all
    alike, rather than the ragged ``6.01e-05`` of ``:g``."""
    step = float(np.min(np.diff(edges)))
    decimals = max(0, 1 - int(np.floor(np.log10(step)))) if step > 0 else 3
    return [f"{edge:.{decimals}f}" for edge in edges]


def plot_convergence_domain(
    methods: Mapping[str, EpisodeRecords],
    path: str | Path,
    scenario: str,
    title: str = "",
    bins: int | None = None,
) -> Path:
    """Bin the episodes of every method (``convergence_domain``) and draw the figure to
    ``path`` (PNG, written atomically); return the path."""
    return draw_convergence_domain(convergence_domain(methods, bins), path, scenario, title)


def draw_convergence_domain(
    domain: ConvergenceDomain, path: str | Path, scenario: str, title: str = ""
) -> Path:
    """Two panels, start translation error (m) and start rotation error (°): per method a
    line of the converged share per bin (left axis, %), and faint bars of the episodes per
    bin (right axis). An empty bin has no point, and its line breaks there."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.ticker import MaxNLocator

    names = list(domain.totals)
    palette = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    colours = {name: palette(i % palette.N) for i, name in enumerate(names)}
    figure, panels = plt.subplots(1, 2, figsize=(12.5, 4.4), layout="constrained")
    panels_spec = (
        (panels[0], domain.translation, 1.0, "start translation error ‖c*t_c‖ (m)"),
        (panels[1], domain.rotation, 180.0 / np.pi, "start rotation error ‖θu‖ (°)"),
    )
    for axis, binned, scale, label in panels_spec:
        edges = binned.edges * scale
        centres, widths = (edges[:-1] + edges[1:]) / 2, np.diff(edges)
        counts = axis.twinx()
        # The share lines in front of the count bars: the twin is drawn above by default.
        axis.set_zorder(counts.get_zorder() + 1)
        axis.patch.set_visible(False)
        same = all(np.array_equal(binned.counts[names[0]], binned.counts[n]) for n in names)
        if same:
            bars = counts.bar(
                centres, binned.counts[names[0]], width=widths * 0.92, color="0.85", zorder=1
            )
            counts.bar_label(bars, fontsize=8, color="0.45", padding=1)
        else:
            # Methods with different episodes: each its own faint bars, side by side.
            share = widths * 0.92 / len(names)
            for i, name in enumerate(names):
                offset = edges[:-1] + widths * 0.04 + share * (i + 0.5)
                counts.bar(offset, binned.counts[name], width=share, color=colours[name], alpha=0.2)
        most = max(int(c.max()) for c in binned.counts.values())
        counts.set_ylim(0, max(most, 1) * 1.9)  # bars in the lower half, under the lines
        counts.yaxis.set_major_locator(MaxNLocator(integer=True))
        counts.set_ylabel("episodes per bin", color="0.45")
        counts.tick_params(axis="y", colors="0.45")
        for name in names:
            axis.plot(
                centres,
                binned.shares[name] * 100.0,
                marker="o",
                color=colours[name],
                label=f"{name} ({domain.totals[name][1]}/{domain.totals[name][0]} converged)",
            )
        axis.set_xlim(edges[0], edges[-1])
        axis.set_xticks(edges, _edge_labels(edges))
        axis.set_ylim(-4, 104)
        axis.set_ylabel("converged (%)")
        axis.set_xlabel(label)
        axis.grid(axis="y", alpha=0.3)
    handles, labels = panels[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncols=min(len(names), 4), fontsize=9)
    lead = f"{title}: " if title else ""
    figure.suptitle(f"{lead}convergence domain, {scenario} scenario")
    try:
        return _save(figure, Path(path))
    finally:
        plt.close(figure)
