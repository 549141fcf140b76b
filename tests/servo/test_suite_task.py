"""The servo suite task and the switching suite spec."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

SUITE = Path(__file__).parents[2] / "suites" / "switching.yaml"


def prepared_cell(cell, folder: Path, datasets: dict[str, Path], profile: str = "smoke"):  # noqa: ANN001, ANN201
    from vsbench.profiles import get_profile
    from vsbench.suites.runner import PreparedCell

    return PreparedCell("switching", 1, get_profile(profile), cell, "key", folder, datasets, {})


def test_switching_spec_has_the_paper_rows_and_columns() -> None:
    from vsbench.suites.servo_task import check_servo
    from vsbench.suites.spec import load_spec

    spec = load_spec(SUITE)
    ids = [cell.id for cell in spec.all_cells()]
    assert ids == [
        "oracle",
        "lsd_only",
        "comb",
        "vanilla_switch",
        "cnn_switch",
        "implicit_switch",
        "meta_switch",
        "dvs",
        "pbvs_features",
        "pbvs_features_224",
        "cnn_dvs",
        "cnn_dvs_128",
    ]
    assert spec.all_cells()[ids.index("pbvs_features_224")].params["size"] == 224
    assert spec.all_cells()[ids.index("cnn_dvs_128")].params["options"] == {"render_size": 128}
    # The paper's 100 episodes per scenario on the quick profile as on the paper one.
    assert all(cell.params_for("quick")["episodes"] == 100 for cell in spec.all_cells())
    assert all("episodes" not in cell.params_for("smoke") for cell in spec.all_cells())
    assert all(cell.task == "servo" for cell in spec.all_cells())
    assert spec.paper["cnn_switch"] == {
        "size_mb": 177.46,
        "proximal_pe": 0.023,
        "proximal_re": 0.039,
        "distal_pe": 0.031,
        "distal_re": 0.053,
    }
    # Both scenarios get the same columns: PE, RE, converged, median PE, ended closer; the
    # perturbed one, beside them, its PE, converged share and median PE.
    for scenario in ("proximal", "distal"):
        shown = [key.removeprefix(f"{scenario}_") for key in spec.columns if scenario in key]
        assert shown == ["pe", "re", "converged", "pe_median", "closer"], scenario
    shown = [key.removeprefix("perturbed_") for key in spec.columns if "perturbed" in key]
    assert shown == ["pe", "converged", "pe_median"]
    every = ["proximal", "distal", "perturbed"]
    assert all(cell.params["scenarios"] == every for cell in spec.all_cells())
    assert {"proximal_lost", "proximal_failed", "distal_lost"} <= set(spec.metrics)
    assert spec.columns[0] == "size_mb"
    assert all(check_servo(cell) == [] for cell in spec.all_cells())
    comb = spec.all_cells()[2]
    assert comb.params["data"]["ssd"]["preset"] == "ssd" and comb.params["method"] == "comb"


def episode_values(folder: Path, scenario: str, key: str) -> np.ndarray:
    run = json.loads((folder / f"servo-{scenario}.json").read_text())
    return np.array([episode[key] for episode in run["episodes"]])


def test_oracle_cell_runs_and_scores_every_scenario(tmp_path: Path) -> None:
    from vsbench.suites.servo_task import run_servo
    from vsbench.suites.spec import load_spec

    cell = load_spec(SUITE).all_cells()[0]
    stages: list[str] = []
    metrics, provenance = run_servo(prepared_cell(cell, tmp_path, {}), stages.append)
    assert stages == ["train", "servo proximal", "servo distal", "servo perturbed"]
    assert metrics["size_mb"].value == 0.0
    for scenario in ("proximal", "distal", "perturbed"):
        run = json.loads((tmp_path / f"servo-{scenario}.json").read_text())
        assert run["settings"]["steps"] == 10 and len(run["episodes"]) == 2
        assert [e["steps_run"] for e in run["episodes"]] == [10, 10]
        start_pe = episode_values(tmp_path, scenario, "start_pe")
        final_pe = episode_values(tmp_path, scenario, "final_pe")
        start_re = episode_values(tmp_path, scenario, "start_re")
        final_re = episode_values(tmp_path, scenario, "final_re")
        # The oracle's exact pose with the default λ·dt = 0.1: ten steps leave 0.9¹⁰ of the
        # start rotation (exactly, up to the float32 labels) and very nearly of the distance.
        np.testing.assert_allclose(final_re, 0.9**10 * start_re, rtol=1e-6)
        np.testing.assert_allclose(final_pe, 0.9**10 * start_pe, rtol=1e-4)
        # The metrics are the mean and the population std of the episodes' final errors
        # (for two values: half their difference), over both episodes.
        for name, finals in (("pe", final_pe), ("re", final_re)):
            metric = metrics[f"{scenario}_{name}"]
            assert metric.n == 2
            assert metric.value == pytest.approx((finals[0] + finals[1]) / 2, rel=1e-12)
            assert metric.spread == pytest.approx(abs(finals[0] - finals[1]) / 2, rel=1e-12)
            assert metric.spread > 0
        # Two values: the median is their mean.
        assert metrics[f"{scenario}_pe_median"].value == pytest.approx(final_pe.mean(), rel=1e-12)
        # 35 % of a start at several cm is still above 1 cm: ten steps do not converge.
        assert np.all(final_pe > 0.01)
        assert metrics[f"{scenario}_converged"].value == 0.0
        assert metrics[f"{scenario}_closer"].value == 1.0
        assert (tmp_path / "plots" / scenario / "episode-000.png").is_file()
    # Each scenario draws its own episodes: the distal ones are not the proximal ones at
    # twice the distance (the translation limits' ratio), and they are in other scenes.
    distal_start = episode_values(tmp_path, "distal", "start_pe")
    proximal_start = episode_values(tmp_path, "proximal", "start_pe")
    assert not np.allclose(distal_start, 2 * proximal_start, rtol=1e-2)
    seeds = [set(episode_values(tmp_path, s, "scene_seed")) for s in ("proximal", "distal")]
    assert not seeds[0] & seeds[1]
    # The perturbed scenario replays the proximal episodes (their offsets and scenes) in the
    # perturbed scene: the oracle, which looks at no image, ends exactly where it did there.
    perturbed = json.loads((tmp_path / "servo-perturbed.json").read_text())
    plain = json.loads((tmp_path / "servo-proximal.json").read_text())
    assert perturbed["perturbed"] is True and plain["perturbed"] is False
    assert "perturbation" in perturbed["scene"] and "perturbation" not in plain["scene"]
    assert len(perturbed["perturbation"]) == 2
    for key in ("scene_seed", "start_pe", "final_pe"):
        np.testing.assert_array_equal(
            episode_values(tmp_path, "perturbed", key), episode_values(tmp_path, "proximal", key)
        )
    assert "perturbation" in provenance["runs"]["perturbed"]["scene"]
    assert provenance["method"] == "oracle" and provenance["servo"]["steps"] == 10
    assert provenance["starts"] == "uniform"


def test_servo_metrics_carry_bootstrap_intervals_of_the_mean_pe_and_the_rate(
    tmp_path: Path,
) -> None:
    from vsbench.suites.servo_task import run_servo
    from vsbench.suites.spec import CellSpec

    cell = CellSpec(
        id="oracle",
        task="servo",
        params={"method": "oracle", "scenarios": ["proximal"], "episodes": 6},
    )
    metrics, _ = run_servo(prepared_cell(cell, tmp_path / "a", {}), lambda stage: None)
    final_pe = episode_values(tmp_path / "a", "proximal", "final_pe")
    pe = metrics["proximal_pe"]
    # An interval of the mean of these episodes' final PEs: around it, inside their range,
    # narrower than the range, and the same on a rerun (seeded).
    assert final_pe.min() <= pe.ci_low < pe.value < pe.ci_high <= final_pe.max()
    assert pe.ci_high - pe.ci_low < final_pe.max() - final_pe.min()
    again, _ = run_servo(prepared_cell(cell, tmp_path / "b", {}), lambda stage: None)
    assert (again["proximal_pe"].ci_low, again["proximal_pe"].ci_high) == (pe.ci_low, pe.ci_high)
    rate = metrics["proximal_converged"]
    assert rate.value == 0.0 and (rate.ci_low, rate.ci_high) == (0.0, 0.0)
    # The interval reaches the results file (and so the board), the other columns have none.
    dumped = metrics["proximal_pe"].model_dump()
    assert dumped["ci_low"] == pe.ci_low and "ci_low" not in metrics["proximal_re"].model_dump()


def test_the_cells_servo_settings_decide_convergence(tmp_path: Path) -> None:
    from vsbench.suites.servo_task import run_servo
    from vsbench.suites.spec import CellSpec

    # λ·dt = 0.5: ten steps leave 0.5¹⁰ ≈ 1e-3 of the start, far inside 1 cm and 1°.
    cell = CellSpec(
        id="oracle",
        task="servo",
        params={"method": "oracle", "scenarios": ["proximal"], "servo": {"gain": 5.0}},
    )
    metrics, provenance = run_servo(prepared_cell(cell, tmp_path, {}), lambda stage: None)
    start_re = episode_values(tmp_path, "proximal", "start_re")
    final_re = episode_values(tmp_path, "proximal", "final_re")
    np.testing.assert_allclose(final_re, 0.5**10 * start_re, rtol=1e-5)
    assert metrics["proximal_converged"].value == 1.0
    assert provenance["servo"]["gain"] == 5.0 and provenance["servo"]["steps"] == 10
    # The errors only shrink, so an episode converged at the first step inside 1 cm and 1°.
    run = json.loads((tmp_path / "servo-proximal.json").read_text())
    for episode in run["episodes"]:
        traces = episode["traces"]
        pairs = zip(traces["pe"], traces["re"], strict=True)
        inside = [pe < 0.01 and re < np.radians(1.0) for pe, re in pairs]
        assert 0 < episode["steps_to_converge"] == inside.index(True) < 10


def test_bad_servo_cells_are_named() -> None:
    from vsbench.suites.servo_task import check_servo
    from vsbench.suites.spec import CellSpec

    def problems(**params: object) -> list[str]:
        return check_servo(CellSpec(id="x", task="servo", params=params))

    assert "needs params.method" in problems()[0]
    assert "unknown servo param 'scenario'" in problems(method="oracle", scenario="x")[0]
    assert "unknown offset preset 'near'" in problems(method="oracle", scenarios=["near"])[0]
    assert "gain (λ) must be a positive number" in problems(method="oracle", servo={"gain": 0})[0]
    assert problems(method="oracle", starts="normal") == [
        "unknown start distribution 'normal' (allowed: uniform, mixture)"
    ]
    assert problems(method="oracle", starts="mixture") == []
    assert (
        "does not train on 'ssd'" in problems(method="oracle", data={"ssd": {"preset": "ssd"}})[0]
    )
    assert problems(method="vanilla_switch", options={"treshold": 0.1}) == [
        "method vanilla_switch has no option 'treshold'; did you mean threshold? (allowed: "
        "threshold, latch, calibrate_bias, symmetric, precision, fast)"
    ]
    assert problems(method="oracle", options={"noise_t": 0.01}) == []
    assert problems(method="oracle", scenarios=["proximal", "perturbed"]) == []
    arm = {"scene": "ur10e"}
    assert problems(method="oracle", scenarios=["perturbed"], transfer=arm) == [
        "scenario perturbed: scene ur10e has no perturbed variant (no registered scene "
        "ur10e_perturbed with a perturb(moment) method; tabletop has one)"
    ]
    assert problems(method="lsd_only", transfer={**arm, "warmup_steps": -1}) == [
        "cell x: params.transfer.warmup_steps must be an integer >= 0, got -1"
    ]
    assert check_servo(CellSpec(id="x", task="servo", params={"method": "oracle"})) == []
    per_profile = CellSpec(
        id="x", task="servo", params={"method": "oracle"}, profile_params={"quick": {"fits": {}}}
    )
    assert "unknown servo param 'fits'" in check_servo(per_profile)[0]


def test_profile_params_reach_the_servo_cell(tmp_path: Path) -> None:
    from vsbench.suites.servo_task import run_servo
    from vsbench.suites.spec import CellSpec

    cell = CellSpec(
        id="oracle",
        task="servo",
        params={"method": "oracle", "scenarios": ["proximal", "distal"]},
        profile_params={"smoke": {"scenarios": ["proximal"]}},
    )
    stages: list[str] = []
    run_servo(prepared_cell(cell, tmp_path, {}), stages.append)
    assert stages == ["train", "servo proximal"]


def test_paper_table_covers_the_learned_rows_with_consistent_sizes() -> None:
    from vsbench.suites.spec import load_spec

    spec = load_spec(SUITE)
    # Every learned row and no oracle row (the paper has none); the columns of its table.
    assert list(spec.paper) == [
        "lsd_only",
        "comb",
        "vanilla_switch",
        "cnn_switch",
        "implicit_switch",
        "meta_switch",
    ]
    for row in spec.paper.values():
        assert set(row) == {"size_mb", "proximal_pe", "proximal_re", "distal_pe", "distal_re"}
    # The sizes follow the networks each method holds: comb is one network like lsd_only, the
    # vanilla switch two of them, and the CNN switch adds a classifier to those two.
    size = {name: row["size_mb"] for name, row in spec.paper.items()}
    assert size["comb"] == size["lsd_only"]
    assert size["vanilla_switch"] == pytest.approx(2 * size["lsd_only"])
    assert size["cnn_switch"] > size["vanilla_switch"]


def test_a_training_seed_reseeds_the_fit_and_keeps_the_episodes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import functools

    from vsbench import plugins
    from vsbench.suites.servo_task import run_servo
    from vsbench.suites.spec import load_spec

    oracle = plugins.get("method", "oracle").obj
    fit_seeds: list[int] = []

    @functools.wraps(oracle.fit)
    def recording_fit(self, data, out, *, seed, **settings):  # noqa: ANN001, ANN202
        fit_seeds.append(seed)
        return original(self, data, out, seed=seed, **settings)

    original = oracle.fit
    monkeypatch.setattr(oracle, "fit", recording_fit)
    cell = load_spec(SUITE).all_cells()[0]
    provenance = {}
    for name, seeded in (
        ("base", cell),
        ("retrained", cell.model_copy(update={"training_seed": 4})),
    ):
        folder = tmp_path / name
        _, provenance[name] = run_servo(prepared_cell(seeded, folder, {}), lambda _: None)
        for scenario in ("proximal", "distal"):
            outcomes = provenance[name]["episodes"][scenario]
            for column in ("start_pe", "final_pe", "final_re", "failed"):
                assert outcomes[column] == list(episode_values(folder, scenario, column))
    assert fit_seeds == [0, 4]
    for scenario in ("proximal", "distal"):
        starts = [episode_values(tmp_path / n, scenario, "start_offset") for n in provenance]
        scenes = [episode_values(tmp_path / n, scenario, "scene_seed") for n in provenance]
        np.testing.assert_array_equal(starts[0], starts[1])
        np.testing.assert_array_equal(scenes[0], scenes[1])
        assert provenance["base"]["runs"][scenario]["scene"]["camera_height"] > 0


def test_a_transfer_takes_its_fine_tuning_settings_from_the_cell() -> None:
    from vsbench.profiles import get_profile
    from vsbench.suites.servo_task import transfer_plan
    from vsbench.suites.spec import CellSpec
    from vsbench.training.transfer import TransferSettings

    def settings(**given: object) -> TransferSettings:
        params = {"method": "lsd_only", "transfer": {"scene": "ur10e", **given}}
        cell = CellSpec(id="arm", task="servo", params=params)
        plan = transfer_plan(cell, params, get_profile("smoke"))
        assert plan is not None
        return plan[1]

    assert settings() == TransferSettings()
    tuned = settings(warmup_steps=0, lr=1e-4, epochs=3)
    assert (tuned.warmup_steps, tuned.lr, tuned.epochs) == (0, 1e-4, 3)
    assert tuned.batch_size == TransferSettings().batch_size
