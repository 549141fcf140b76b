"""The convergence-domain figure: binning, the PNG, and ``vsbench servo --plots``."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from vsbench.servo.metrics import Episode
from vsbench.servo.plots import (
    DOMAIN_BINS,
    DOMAIN_FILE,
    bin_shares,
    convergence_domain,
    default_edges,
    domain_samples,
    plot_convergence_domain,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk, after checking the signature."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def episode(index: int, pe: float, re: float, converged: bool) -> Episode:
    """An episode that started at ``pe`` m and ``re`` rad and ended ``converged``."""
    made = Episode(index, 0, [pe, 0, 0, re, 0, 0], pe=[pe, pe / 2], re=[re, re / 2])
    made.converged = converged
    return made


# Starts and outcomes with a known converged share per bin of EDGES: [0, 0.1) holds one
# converged; [0.1, 0.2) one of two; [0.2, 0.3) none at all; [0.3, 0.4] two of three (0.4, on
# the last edge, is in the last bin).
PE = [0.05, 0.12, 0.18, 0.31, 0.35, 0.40]
CONVERGED = [True, False, True, True, True, False]
EDGES = [0.0, 0.1, 0.2, 0.3, 0.4]


def test_shares_per_bin_and_an_empty_bin_is_missing_not_zero() -> None:
    shares, counts = bin_shares(np.array(PE), np.array(CONVERGED), np.array(EDGES))
    assert counts.tolist() == [1, 2, 0, 3]
    assert shares[0] == 1.0 and shares[1] == 0.5 and shares[3] == pytest.approx(2 / 3)
    assert math.isnan(shares[2])  # no episodes: no share, not 0 %


def test_a_bin_where_nothing_converged_is_zero() -> None:
    shares, counts = bin_shares(np.array([0.15, 0.16]), np.array([False, False]), np.array(EDGES))
    assert counts.tolist() == [0, 2, 0, 0]
    assert shares[1] == 0.0
    assert np.isnan(shares[[0, 2, 3]]).all()


def test_values_outside_the_edges_or_not_finite_fall_in_no_bin() -> None:
    values = np.array([-0.01, 0.05, 0.41, np.nan, np.inf])
    shares, counts = bin_shares(values, np.ones(5, dtype=bool), np.array(EDGES))
    assert counts.tolist() == [1, 0, 0, 0]


def test_episodes_dicts_and_stored_columns_bin_alike() -> None:
    episodes = [
        episode(i, pe, pe / 2, c) for i, (pe, c) in enumerate(zip(PE, CONVERGED, strict=True))
    ]
    dicts = [e.to_dict(traces=False) for e in episodes]
    columns = {
        "start_pe": PE,
        "start_re": [pe / 2 for pe in PE],
        "converged": CONVERGED,
    }
    domains = [
        convergence_domain(
            {"m": given}, translation_edges=EDGES, rotation_edges=[e / 2 for e in EDGES]
        )
        for given in (episodes, dicts, columns)
    ]
    for domain in domains:
        assert domain.totals == {"m": (6, 4)}
        for axis in (domain.translation, domain.rotation):
            assert axis.counts["m"].tolist() == [1, 2, 0, 3]
            np.testing.assert_array_equal(axis.shares["m"], [1.0, 0.5, np.nan, 2 / 3])


def test_methods_share_default_edges_over_all_their_episodes() -> None:
    near = {"start_pe": [0.01, 0.02, 0.03, 0.04], "start_re": [0.1] * 4, "converged": [True] * 4}
    far = {"start_pe": [0.2, 0.3, 0.4, 0.5], "start_re": [0.2] * 4, "converged": [False] * 4}
    domain = convergence_domain({"near": near, "far": far})
    edges = domain.translation.edges
    # √4 = 2 bins, evenly spaced from the nearest start of either method to the farthest.
    np.testing.assert_allclose(edges, [0.01, 0.255, 0.5])
    assert domain.translation.counts["near"].tolist() == [4, 0]
    assert domain.translation.counts["far"].tolist() == [1, 3]
    assert domain.translation.shares["near"][0] == 1.0
    assert math.isnan(domain.translation.shares["near"][1])
    assert domain.translation.shares["far"].tolist() == [0.0, 0.0]
    np.testing.assert_allclose(domain.rotation.edges, [0.1, 0.15, 0.2])


def test_default_bins_grow_with_the_episodes_up_to_the_cap() -> None:
    assert len(default_edges([np.linspace(0, 1, 4)])) - 1 == 2
    assert len(default_edges([np.linspace(0, 1, 25)])) - 1 == 5
    assert len(default_edges([np.linspace(0, 1, 1000)])) - 1 == DOMAIN_BINS
    # One start distance for every episode (a fixed offset, no rotation): one bin around it.
    edges = default_edges([np.zeros(9)])
    assert len(edges) == 2 and edges[0] == 0.0 < edges[1]
    shares, counts = bin_shares(np.zeros(9), np.ones(9, dtype=bool), edges)
    assert counts.tolist() == [9] and shares.tolist() == [1.0]


def test_malformed_records_are_refused() -> None:
    with pytest.raises(ValueError, match="not a boolean"):
        domain_samples({"start_pe": [0.1], "start_re": [0.1], "converged": ["false"]})
    with pytest.raises(ValueError, match="differ in length"):
        domain_samples({"start_pe": [0.1, 0.2], "start_re": [0.1], "converged": [True]})
    with pytest.raises(ValueError, match="increasing"):
        convergence_domain(
            {"m": {"start_pe": [0.1], "start_re": [0.1], "converged": [True]}},
            translation_edges=[0.2, 0.1],
        )


def test_the_figure_is_a_png_of_some_size(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    methods = {}
    for name, reach in (("oracle", 0.3), ("lsd_only", 0.12)):
        pe = rng.uniform(0, 0.2, 40)
        methods[name] = {
            "start_pe": pe.tolist(),
            "start_re": rng.uniform(0, 0.4, 40).tolist(),
            "converged": (pe < reach).tolist(),
        }
    # A method with a gap in its starts: its empty bins are drawn as missing.
    methods["short"] = {"start_pe": [0.01, 0.19], "start_re": [0.0, 0.4], "converged": [1, 0]}
    path = plot_convergence_domain(methods, tmp_path / "figs" / DOMAIN_FILE, "proximal", "toy")
    assert path == tmp_path / "figs" / DOMAIN_FILE
    width, height = png_size(path)
    assert width > 800 and height > 300
    assert path.stat().st_size > 20_000
    assert sorted(p.name for p in path.parent.iterdir()) == [DOMAIN_FILE]  # no temporary left


def test_servo_plots_writes_the_convergence_domain(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench.cli import main

    plots = tmp_path / "plots"
    argv = ["servo", "--method", "oracle", "--episodes", "4", "--steps", "3", "--size", "32"]
    assert main([*argv, "--workers", "1", "--plots", str(plots)]) == 0
    assert "method oracle, scenario proximal" in capsys.readouterr().out
    names = sorted(p.name for p in plots.iterdir())
    assert names == [DOMAIN_FILE, *(f"episode-{i:03d}.png" for i in range(4))]
    width, height = png_size(plots / DOMAIN_FILE)
    assert width > 800 and (plots / DOMAIN_FILE).stat().st_size > 20_000


def test_servo_plots_in_a_folder_it_cannot_write_stops_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vsbench.cli import main

    blocker = tmp_path / "file"
    blocker.write_text("")
    argv = ["servo", "--method", "oracle", "--episodes", "1", "--steps", "1", "--size", "32"]
    assert main([*argv, "--plots", str(blocker / "plots")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # no summary: nothing ran
    assert captured.err.startswith("vsbench: error: cannot write the --plots folder")
    assert len(captured.err.strip().splitlines()) == 1
