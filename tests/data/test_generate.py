"""Dataset generation: format, labels, determinism across workers, cache and resume."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from vsbench_mujoco.tabletop import GOAL_CAMERA_RANGES

from vsbench.data import format as fmt
from vsbench.data import generate as gen
from vsbench.data.generate import generate_dataset, make_spec
from vsbench.errors import UsageError
from vsbench.geometry import relative_pose_label
from vsbench.offsets import PRESETS

SIZE = 32


def _arrays(folder: Path, shard: str) -> dict[str, np.ndarray]:
    return {name: np.load(folder / shard / f"{name}.npy") for name in fmt.ARRAYS}


def _tree_bytes(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != fmt.LOCK
    }


def test_format_shapes_dtypes_and_manifest(datasets: dict[str, Path]) -> None:
    folder = datasets["lsd"]
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["format"] == "vsbench-pairs" and manifest["complete"]
    assert [s["name"] for s in manifest["shards"]] == ["shard-00000", "shard-00001", "shard-00002"]
    assert [s["n"] for s in manifest["shards"]] == [4, 4, 2]
    assert manifest["n"] == 10 and manifest["size"] == SIZE and manifest["seed"] == 0
    assert manifest["counts"] == {"pairs": 10, "lsd": 10, "ssd": 0}
    assert manifest["ranges"] == PRESETS["lsd"].to_dict()
    assert manifest["scene"]["name"] == "tabletop"
    assert manifest["randomization"]["texture"] and not manifest["randomization"]["shadows"]
    assert set(manifest["versions"]) >= {"vsbench", "mujoco", "numpy", "python"}
    arrays = _arrays(folder, "shard-00000")
    assert arrays["images"].dtype == np.uint8 and arrays["images"].shape == (4, 2, SIZE, SIZE, 3)
    assert arrays["labels"].dtype == np.float32 and arrays["labels"].shape == (4, 6)
    assert arrays["domains"].dtype == np.uint8 and np.all(arrays["domains"] == 0)
    assert arrays["poses"].dtype == np.float64 and arrays["poses"].shape == (4, 2, 4, 4)
    ssd = _arrays(datasets["ssd"], "shard-00000")
    assert np.all(ssd["domains"] == 1)
    assert np.all(np.abs(ssd["labels"]) <= PRESETS["ssd"].array[:, 1] + 1e-6)


def test_labels_are_the_relative_pose_of_the_stored_poses(datasets: dict[str, Path]) -> None:
    folder = datasets["lsd"]
    nominal = np.array(json.loads((folder / "manifest.json").read_text())["scene"]["nominal_pose"])
    for shard in ("shard-00000", "shard-00001", "shard-00002"):
        arrays = _arrays(folder, shard)
        current, reference = arrays["poses"][:, 0], arrays["poses"][:, 1]
        np.testing.assert_array_equal(arrays["labels"], relative_pose_label(reference, current))
        # The goal varies: each pair's reference camera is its own, within the scene's goal
        # limits around the nominal pose.
        goal = relative_pose_label(np.broadcast_to(nominal, reference.shape), reference)
        limits = np.array(GOAL_CAMERA_RANGES)
        assert np.all((goal >= limits[:, 0] - 1e-9) & (goal <= limits[:, 1] + 1e-9))
        assert len({tuple(g.round(6)) for g in goal}) == len(goal)
        # Both images of a pair share the scene but not the view.
        assert all(not np.array_equal(i[0], i[1]) for i in arrays["images"])


def test_same_seed_same_bytes_whatever_the_worker_count(
    datasets: dict[str, Path], tmp_path: Path
) -> None:
    spec = make_spec(preset="lsd", n=10, size=SIZE, seed=0, shard_size=4)
    two = generate_dataset(spec, tmp_path / "two", workers=2, progress=False)
    assert _tree_bytes(two) == _tree_bytes(datasets["lsd"])
    other_seed = make_spec(preset="lsd", n=10, size=SIZE, seed=1, shard_size=4)
    assert other_seed.key != spec.key


def test_workers_from_a_script_without_a_main_guard_fail_instead_of_hanging(
    tmp_path: Path,
) -> None:
    script = tmp_path / "unguarded.py"
    script.write_text(
        "from vsbench.data.generate import generate_dataset, make_spec\n"
        f"spec = make_spec(preset='lsd', n=4, size={SIZE}, seed=0, shard_size=2)\n"
        f"generate_dataset(spec, {str(tmp_path / 'out')!r}, workers=2, progress=False)\n"
    )
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=240
    )
    assert done.returncode != 0
    assert "__main__" in done.stderr.splitlines()[-1]


def test_cache_generates_once(monkeypatch: pytest.MonkeyPatch, private_home: Path) -> None:
    spec = make_spec(preset="ssd", n=3, size=SIZE, seed=5, shard_size=2)
    first = generate_dataset(spec, progress=False)
    assert first == private_home / "datasets" / spec.key

    def no_render(*args: object, **kwargs: object) -> None:
        raise AssertionError("rendered although the cache holds the dataset")

    monkeypatch.setattr(gen, "render_pairs", no_render)
    assert generate_dataset(spec, progress=False) == first
    copy = generate_dataset(spec, private_home.parent / "copy", progress=False)
    assert _tree_bytes(copy) == _tree_bytes(first)


def test_killed_generation_resumes_and_keeps_finished_shards(
    datasets: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = make_spec(preset="lsd", n=10, size=SIZE, seed=0, shard_size=4)
    out = tmp_path / "resumed"
    real = gen._make_shard

    def dies_on_shard_2(spec_, index, *args, **kwargs):  # type: ignore[no-untyped-def]
        if index == 2:
            (out / ".tmp-shard-00002-left-over").mkdir()  # what a kill mid-write leaves
            raise KeyboardInterrupt
        return real(spec_, index, *args, **kwargs)

    monkeypatch.setattr(gen, "_make_shard", dies_on_shard_2)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset(spec, out, progress=False)
    manifest = fmt.read_manifest(out)
    assert not manifest["complete"]
    assert sorted(p.name for p in out.glob("shard-*")) == ["shard-00000", "shard-00001"]
    with pytest.raises(UsageError, match="incomplete"):
        from vsbench.data.dataset import load_dataset

        load_dataset(out)
    kept = (out / "shard-00000" / "images.npy").stat().st_ino

    made: list[int] = []

    def counting(spec_, index, *args, **kwargs):  # type: ignore[no-untyped-def]
        made.append(index)
        return real(spec_, index, *args, **kwargs)

    monkeypatch.setattr(gen, "_make_shard", counting)
    generate_dataset(spec, out, progress=False)
    assert made == [2]
    assert (out / "shard-00000" / "images.npy").stat().st_ino == kept
    assert _tree_bytes(out) == _tree_bytes(datasets["lsd"])


def test_out_holding_a_different_dataset_is_left_alone(
    datasets: dict[str, Path], tmp_path: Path
) -> None:
    before = _tree_bytes(datasets["ssd"])
    spec = make_spec(preset="ssd", n=4, size=SIZE, seed=2, shard_size=4)
    with pytest.raises(UsageError, match="holds a different dataset"):
        generate_dataset(spec, datasets["ssd"], progress=False)
    assert _tree_bytes(datasets["ssd"]) == before
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="not a vsbench dataset"):
        generate_dataset(spec, stranger, progress=False)
    assert [p.name for p in stranger.iterdir()] == ["notes.txt"]


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"n": 0}, "n must be a positive integer, got 0"),
        ({"size": -3}, "size must be a positive integer, got -3"),
        ({"size": 32.5}, "size must be a positive integer, got 32.5"),
        (
            {"scene": "tabletops"},
            "unknown scene 'tabletops'; did you mean tabletop, tabletop_perturbed?",
        ),
        ({"preset": "big"}, "unknown offset preset 'big'"),
        ({"randomization": "no_colour"}, "unknown randomization factor 'no_colour'"),
        ({"ranges": {"tx": (0.1, -0.1)}}, "min 0.1 is above max -0.1"),
        ({"domain": "mid"}, "unknown domain 'mid'"),
    ],
)
def test_bad_settings(settings: dict[str, object], message: str) -> None:
    arguments: dict[str, object] = {"n": 4, "size": SIZE, **settings}
    with pytest.raises(UsageError) as info:
        make_spec(**arguments)  # type: ignore[arg-type]
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_a_shard_finished_by_another_writer_is_kept(tmp_path: Path) -> None:
    arrays = {
        "images": np.zeros((1, 2, 4, 4, 3), np.uint8),
        "labels": np.zeros((1, 6), np.float32),
        "domains": np.zeros(1, np.uint8),
        "poses": np.tile(np.eye(4), (1, 2, 1, 1)),
    }
    first = fmt.write_shard(tmp_path / "shard-00000", **arrays)
    again = fmt.write_shard(tmp_path / "shard-00000", **arrays)
    assert first == again
    assert [p.name for p in tmp_path.iterdir()] == ["shard-00000"]


def test_a_pool_whose_worker_dies_starts_again_for_the_shards_left(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """As when a worker dies of a native crash: the shards the pool finished are kept, new
    workers render the rest, and the dataset is the one a single process makes."""
    spec = make_spec(preset="lsd", n=12, size=16, seed=4, shard_size=3)
    single = generate_dataset(spec, tmp_path / "single", progress=False)
    real_pool = gen._run_pool
    calls: list[list[int]] = []

    def dying_pool(spec, todo, offsets, folder, workers, advance):  # noqa: ANN001, ANN202
        calls.append(list(todo))
        if len(calls) == 1:  # the first pool renders one shard, then a worker dies
            real_pool(spec, todo[:1], offsets, folder, 1, advance)
            raise gen.WorkerDied("a generation worker died (killed)")
        return real_pool(spec, todo, offsets, folder, workers, advance)

    monkeypatch.setattr(gen, "_run_pool", dying_pool)
    pooled = generate_dataset(spec, tmp_path / "pooled", workers=2, progress=False)
    assert calls == [[0, 1, 2, 3], [1, 2, 3]]
    assert "starting new workers for the 3 shards left" in capsys.readouterr().err
    assert _tree_bytes(pooled) == _tree_bytes(single)
    assert fmt.verify(pooled) == []


def test_a_pool_that_keeps_dying_stops_with_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = make_spec(preset="lsd", n=6, size=16, seed=4, shard_size=3)

    def always_dying(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise gen.WorkerDied("a generation worker died (killed)")

    monkeypatch.setattr(gen, "_run_pool", always_dying)
    with pytest.raises(gen.WorkerDied, match="a generation worker died"):
        generate_dataset(spec, tmp_path / "out", workers=2, progress=False)
